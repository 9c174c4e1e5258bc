"""The evaluate command end to end on a tiny synthetic set: a tiny untrained checkpoint
through the CLI, an oracle detector with known noise through collect/build_report,
the cache round trip and --redraw without the detector."""

import json

import numpy as np
import pytest
from test_report_support import OracleDetector, tiny_checkpoint, tiny_kitti  # noqa: F401

from detector.report.cache import ModelCache, collect, load_cache, save_cache
from detector.report.cli import build_report
from uncertain_objects import Calibrator
from uncertain_objects.cli import main

MODEL_KEYS = {"display_name", "config", "mode", "T", "n_frames", "n_detections", "n_matched",
              "calibration", "ap", "ap_full", "timing", "rates", "uncertainty", "convergence",
              "coverage", "coverage_headline", "figures"}


def _check_report(out, n_models=1):
    assert (out / "report.md").is_file()
    rep = json.loads((out / "report.json").read_text())
    assert rep["format"] == "uncertain-objects-report" and rep["version"] == 1
    assert set(rep) >= {"settings", "warnings", "figures", "models"}
    assert len(rep["models"]) == n_models
    for m in rep["models"].values():
        assert set(m) >= MODEL_KEYS
        assert set(m["figures"]) == {"iou", "distance", "base_angle", "coverage", "scenes"}
        for f in m["figures"].values():
            assert (out / f).is_file() and (out / f).stat().st_size > 1000
        assert set(m["ap"]) == {"Car", "Pedestrian", "Cyclist"}
        assert set(m["coverage"]["table"]) >= {"median", "paper", "joint", "sampled"}
        assert set(m["uncertainty"]) == {"by_iou", "by_distance", "by_base_angle"}
    return rep


def test_evaluate_command_tiny_model_then_redraw(tiny_kitti, tiny_checkpoint, tmp_path,  # noqa: F811
                                                 monkeypatch):
    out = tmp_path / "rep"
    args = ["evaluate", "--data", str(tiny_kitti), "--model", str(tiny_checkpoint), "--split",
            "val", "--frames", "2", "--T", "2", "--out", str(out), "--convergence-frames", "1",
            "--convergence-T", "1", "2", "--convergence-repeats", "2", "--timing-frames", "2",
            "--max-mc", "5", "--device", "cpu", "--no-progress"]
    assert main(args) == 0
    rep = _check_report(out)
    m = rep["models"][str(tiny_checkpoint)]
    assert m["n_frames"] == 2 and m["T"] == 2 and m["mode"] == "batched_head"
    assert m["timing"]["T"]["n"] == 2 and m["timing"]["deterministic"]["median_ms"] > 0
    assert m["convergence"]["T"] == [1, 2]
    cache_dir = out / "cache"
    assert any(cache_dir.rglob("det.npz"))
    before = (out / "report.json").read_text()

    import detector.api

    def boom(*a, **k):
        raise AssertionError("--redraw must not load the detector")

    monkeypatch.setattr(detector.api, "load_detector", boom)
    (out / "report.md").unlink()
    assert main(["evaluate", "--model", str(tiny_checkpoint), "--out", str(out), "--redraw",
                 "--max-mc", "5", "--no-progress"]) == 0
    after = json.loads((out / "report.json").read_text())
    assert after["settings"]["redraw"] is True
    old = json.loads(before)["models"][str(tiny_checkpoint)]
    assert after["models"][str(tiny_checkpoint)]["ap"] == old["ap"]
    assert (out / "report.md").is_file()
    # --resume reuses the cache collected with the same data, split, T and frames ...
    assert main(args + ["--resume"]) == 0
    assert json.loads((out / "report.json").read_text())["models"][str(tiny_checkpoint)][
        "ap"] == old["ap"]
    # ... and collects afresh (here: loads the detector) when they differ
    with pytest.raises(AssertionError, match="must not load"):
        main([a if a != "2" or i != args.index("--frames") + 1 else "1"
              for i, a in enumerate(args)] + ["--resume"])
    # ... or in the mirror augmentation; none asked for explicitly is what a checkpoint
    # file is deployed with, so the cache serves
    assert main(args + ["--resume", "--flip-tta", "none"]) == 0
    with pytest.raises(AssertionError, match="must not load"):
        main(args + ["--resume", "--flip-tta", "Pedestrian"])


def test_redraw_without_cache_is_a_clear_error(tmp_path, capsys):
    assert main(["evaluate", "--model", "baseline", "--out", str(tmp_path), "--redraw"]) == 2
    assert "no detection cache" in capsys.readouterr().err


def test_oracle_report_with_calibration(tiny_kitti, tmp_path):  # noqa: F811
    from detector.dataset import KittiDataset

    ds = KittiDataset(tiny_kitti, "val")
    det = OracleDetector(ds, miscal=0.25, fp=1, seed=1)
    cache = collect(det, ds, model="oracle", T=3, convergence_frames=0, progress=False)
    assert len(cache.det["scores"]) == len(cache.gt["labels"]) + len(ds)
    save_cache(cache, tmp_path / "c")
    back = load_cache(tmp_path / "c")
    for k in cache.det:
        np.testing.assert_array_equal(back.det[k], cache.det[k])
    for k in cache.gt:
        np.testing.assert_array_equal(back.gt[k], cache.gt[k])
    assert back.meta == json.loads(json.dumps(cache.meta)) and set(back.scenes) == set(
        cache.scenes)
    # a calibration fitted on other oracle detections of the same noise
    cal_det = OracleDetector(ds, miscal=0.25, fp=0, seed=2)
    from detector.calibrate_cli import collect_matches

    data = collect_matches(cal_det, ds, progress=False)
    cal = Calibrator.fit(data["boxes"], data["corners"])
    rep = build_report({"oracle": back}, {"oracle": cal}, tmp_path / "rep",
                       {"data": str(tiny_kitti), "split": "val", "frames": len(ds), "T": 3},
                       {"oracle": "cal.json"}, max_mc=10)
    _check_report(tmp_path / "rep")
    m = rep["models"]["oracle"]
    assert m["rates"]["all"]["missed"]["k"] <= 0.1 * m["rates"]["all"]["missed"]["n"]
    assert m["rates"]["all"]["false_positive"]["k"] >= len(ds)
    t = m["coverage"]["table"]
    n = t["joint"]["0.9"]["all"]["n"]
    se = np.sqrt(0.09 / n)
    assert t["joint"]["0.9"]["all"]["coverage"] < 0.9 - 3 * se  # std reported half the truth
    assert abs(t["calibrated"]["0.9"]["all"]["coverage"] - 0.9) <= 3 * np.sqrt(2) * se + 0.02
    assert "calibrated" in (tmp_path / "rep" / "report.md").read_text()

    # a report that fails half-way (in its scenes figure, after the coverage figure,
    # which differs without a calibration) leaves the finished one as it was
    from detector.report import figures

    rep_dir = tmp_path / "rep"
    before = {p: p.read_bytes() for p in rep_dir.rglob("*") if p.is_file()}

    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    old_scenes = figures.plot_scenes
    figures.plot_scenes = broken
    try:
        with pytest.raises(RuntimeError, match="figure failed"):
            build_report({"oracle": back}, {"oracle": None}, tmp_path / "rep",
                         {"data": "x", "split": "val", "frames": 1, "T": 3}, max_mc=10)
    finally:
        figures.plot_scenes = old_scenes
    after = {p: p.read_bytes() for p in rep_dir.rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]


def test_from_frames_validates():
    from uncertain_objects import UncertainBoxes

    with pytest.raises(ValueError, match="one entry per frame"):
        ModelCache.from_frames({}, [UncertainBoxes(np.zeros((0, 6)))], [])
    with pytest.raises(ValueError, match="label"):
        ModelCache.from_frames({}, [UncertainBoxes(np.zeros((0, 6)))],
                               [(np.zeros((1, 5)) + 1, ["Truck"], None)])

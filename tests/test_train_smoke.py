"""Training pipeline on a tiny synthetic dataset: checkpoints, log, resume, fine-tuning,
augmentation, the train and detect commands."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from detector.train import TrainSettings, augment, train

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    from detector.synth import generate_dataset

    root = tmp_path_factory.mktemp("synth")
    return generate_dataset(root, frames=6, seed=0, profile="mixed", fast=True, progress=False)


def _settings(data, out, **kw):
    base = dict(data=str(data), out=str(out), epochs=1, batch_size=2, crop=64, val_every=2,
                val_frames=1, width=16, progress=False, checkpoint_every=1e9)
    base.update(kw)
    return TrainSettings(**base)


def test_augment_rotates_and_mirrors_about_the_sensor():
    pts = np.array([[1.0, 0.0, 0.5, 0.2]])
    boxes = np.array([[2.0, 1.0, 4.0, 2.0, 0.3]])
    p, b = augment(pts, boxes, math.pi / 2, flip=False)
    np.testing.assert_allclose(p, [[0.0, 1.0, 0.5, 0.2]], atol=1e-12)
    np.testing.assert_allclose(b, [[-1.0, 2.0, 4.0, 2.0, 0.3 + math.pi / 2]], atol=1e-12)
    p, b = augment(pts, boxes, 0.0, flip=True)
    np.testing.assert_allclose(b, [[2.0, -1.0, 4.0, 2.0, -0.3]], atol=1e-12)
    assert pts[0, 1] == 0.0 and boxes[0, 4] == 0.3  # inputs untouched


def test_settings_validate():
    with pytest.raises(ValueError, match="crop"):
        TrainSettings(data="d", out="o", crop=100)
    with pytest.raises(ValueError, match="config"):
        TrainSettings(data="d", out="o", config="nope")


def test_train_checkpoint_resume_and_finetune(tiny_data, tmp_path):
    from detector.api import load_detector

    out = tmp_path / "run"
    s1 = train(_settings(tiny_data, out))
    steps1 = s1["step"]
    assert steps1 >= 2
    for name in ("last.pt", "best.pt", "log.json", "curves.png"):
        assert (out / name).is_file()
    log = json.loads((out / "log.json").read_text())
    assert any(r["kind"] == "val" and "mAP" in r for r in log["log"])
    det = load_detector(out / "best.pt", device="cpu")
    assert det.config.key == "baseline"
    assert det.spec.shape == (320, 320)
    # the default recipe: fine branch, per-class regression, fitted ground plane
    assert det.model.fine > 0 and det.model.per_class_reg and det.spec.ground == "plane"
    assert det.calibrator is None  # no calibration file beside the checkpoint
    from detector.checkpoint import read_checkpoint

    for name in ("last.pt", "best.pt"):  # calibrate refuses the frames the weights saw
        rec = read_checkpoint(out / name)["training_data"]
        assert rec == {"data": str(Path(tiny_data).resolve()), "split": "train"}

    s2 = train(_settings(tiny_data, out, epochs=2), resume=True)
    assert s2["step"] == 2 * steps1
    log = json.loads((out / "log.json").read_text())
    assert [r["kind"] for r in log["log"]].count("resume") == 1

    with pytest.raises(ValueError, match="holds configuration"):
        train(_settings(tiny_data, out, config="aleatoric_l1"), resume=True)

    ft = tmp_path / "ft"
    train(_settings(tiny_data, ft, config="l1_dropout", init=str(out / "last.pt")))
    init = [r for r in json.loads((ft / "log.json").read_text())["log"] if r["kind"] == "init"]
    assert init and all("reg_logvar" in k for k in init[0]["not_loaded"])
    assert load_detector("l1_dropout", checkpoint=ft / "last.pt").config.key == "l1_dropout"


def test_train_and_detect_commands(tiny_data, tmp_path):
    from uncertain_objects.cli import main

    out = tmp_path / "cmd"
    assert main(["train", "--data", str(tiny_data), "--config", "dropout_head", "--out",
                 str(out), "--epochs", "1", "--crop", "64", "--val-every", "100",
                 "--val-frames", "1", "--no-progress", "--device", "cpu"]) == 0
    pred = tmp_path / "pred"
    assert main(["detect", "--data", str(tiny_data), "--split", "val", "--model",
                 str(out / "last.pt"), "--out", str(pred), "--T", "3", "--no-progress",
                 "--device", "cpu"]) == 0
    ids = (tiny_data / "ImageSets" / "val.txt").read_text().split()
    for fid in ids:
        side = json.loads((pred / f"{fid}.json").read_text())
        assert side["format"] == "uncertain-objects-detections" and side["version"] == 1
        assert side["mode"] == "batched_head" and side["T"] == 3
        lines = (pred / f"{fid}.txt").read_text().splitlines()
        assert len(lines) == len(side["objects"])
        for line, obj in zip(lines, side["objects"]):
            fields = line.split()
            assert len(fields) == 16 and float(fields[15]) == pytest.approx(obj["score"],
                                                                            abs=1e-3)
            assert np.asarray(obj["cov"]).shape == (6, 6)


def test_the_first_recipe_still_trains_its_network(tiny_data, tmp_path):
    from detector.checkpoint import read_checkpoint

    out = tmp_path / "first"
    train(_settings(tiny_data, out, recipe="first", val_every=100, epochs=1))
    ck = read_checkpoint(out / "last.pt")
    assert ck["hparams"]["fine"] == 0 and not ck["hparams"]["per_class_reg"]
    assert ck["gridspec"]["ground"] == "flat"


def test_the_nested_recipe_trains_from_a_default_checkpoint(tiny_data, tmp_path, monkeypatch):
    """``small_objects_nested``: the default network (so it fine-tunes the shipped
    baseline, every tensor loaded), crops centred on clutter, nested RoIs labelled."""
    import detector.hard_negatives as hn
    import detector.model.objective as objective
    from detector.checkpoint import read_checkpoint

    base = tmp_path / "base"
    train(_settings(tiny_data, base, val_every=100, epochs=1))
    calls = {"clutter": 0, "rule": []}
    find = hn.compact_obstacles

    def counted(*a, **k):
        calls["clutter"] += 1
        return find(*a, **k)

    assign = objective.assign_rois

    def recorded(rois, boxes, labels, rule=None, ignored=None):
        calls["rule"].append(rule)
        return assign(rois, boxes, labels, rule, ignored)

    monkeypatch.setattr(hn, "compact_obstacles", counted)
    monkeypatch.setattr(objective, "assign_rois", recorded)
    out = tmp_path / "nested"
    train(_settings(tiny_data, out, recipe="small_objects_nested", val_every=100, epochs=2,
                    init=str(base / "last.pt"), log_every=1))
    log = json.loads((out / "log.json").read_text())
    init = [r for r in log["log"] if r["kind"] == "init"]
    assert init and init[0]["not_loaded"] == []  # the same network as the default's
    assert calls["clutter"] >= 1  # a share of the crops looked for clutter
    assert calls["rule"] and all(r.nested_ioa == 0.8 for r in calls["rule"])
    ck = read_checkpoint(out / "last.pt")
    assert ck["hparams"]["fine"] > 0 and ck["gridspec"]["ground"] == "plane"
    losses = [r["loss"] for r in log["log"] if r["kind"] == "train"]
    assert len(losses) >= 2 and np.isfinite(losses).all()


def test_average_weights_of_one_run(tmp_path):
    import torch

    from detector.checkpoint import average_checkpoints, read_checkpoint, save_checkpoint
    from detector.model.detector import TwoStageDetector
    from uncertain_objects.cli import main

    torch.manual_seed(0)
    a, b = TwoStageDetector("baseline", 5, width=16), TwoStageDetector("baseline", 5, width=16)
    grid = {"cell": 0.1}
    pa = save_checkpoint(tmp_path / "a.pt", a, grid, train={"step": 1})
    pb = save_checkpoint(tmp_path / "b.pt", b, grid)
    out = average_checkpoints([pa, pb], tmp_path / "mean.pt")
    got = read_checkpoint(out)
    sa, sb = a.state_dict(), b.state_dict()
    for k, v in got["model"].items():
        if torch.is_floating_point(v):
            torch.testing.assert_close(v, (sa[k] + sb[k]) / 2)
        else:
            assert torch.equal(v, sb[k])
    assert "train" not in got and got["averaged_from"] == [str(pa), str(pb)]
    # other networks, one checkpoint, or the output among the inputs are refused
    other = save_checkpoint(tmp_path / "c.pt", TwoStageDetector("l1_dropout", 5, width=16), grid)
    with pytest.raises(ValueError, match="differs"):
        average_checkpoints([pa, other], tmp_path / "x.pt")
    with pytest.raises(ValueError, match="at least two"):
        average_checkpoints([pa], tmp_path / "x.pt")
    assert main(["average-weights", str(pa), str(pb), "--out", str(pa)]) == 2
    assert main(["average-weights", str(pa), str(pb), "--out", str(tmp_path / "m2.pt")]) == 0

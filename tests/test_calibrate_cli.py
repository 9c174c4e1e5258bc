"""The calibrate command and calibration files next to weights."""

import json

import numpy as np
import pytest
from test_report_support import OracleDetector, synthetic_boxes, tiny_checkpoint, tiny_kitti  # noqa: F401

from detector.calibrate_cli import check_not_training_split, training_data_of
from detector.calibration_io import (
    calibration_path_for,
    load_calibration_for,
    save_calibration_for,
)
from uncertain_objects import Calibrator
from uncertain_objects.cli import CommandError, main


def test_calibration_io_round_trip(tmp_path):
    weights = tmp_path / "l1_dropout.pt"
    assert calibration_path_for(weights) == tmp_path / "l1_dropout.calib.json"
    assert load_calibration_for(weights) is None
    boxes, corners = synthetic_boxes(120, seed=0, miscal=0.5)
    cal = Calibrator.fit(boxes, corners)
    path = save_calibration_for(weights, cal)
    back = load_calibration_for(weights)
    assert back == cal and back.to_json() == cal.to_json()
    assert back.level(0.9) == cal.level(0.9)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="l1_dropout.calib.json"):
        load_calibration_for(weights)
    with pytest.raises(ValueError, match="weights_path"):
        calibration_path_for("")
    with pytest.raises(ValueError, match="calibrator"):
        save_calibration_for(weights, "not a calibrator")


def test_training_data_record(tmp_path):
    assert training_data_of({}) is None
    assert training_data_of({"train": {"state": {"settings": {"data": "/d"}}}}) == ("/d", "train")
    assert training_data_of({"training_data": {"data": "/e", "split": "trainval"}}) == (
        "/e", "trainval")
    ck = {"train": {"state": {"settings": {"data": str(tmp_path)}}}}
    with pytest.raises(CommandError, match="trained on"):
        check_not_training_split(ck, tmp_path, "train")
    assert check_not_training_split(ck, tmp_path, "val") is True
    assert check_not_training_split({}, tmp_path, "train") is False


def _args(data, model, out, split="val"):
    return ["calibrate", "--data", str(data), "--split", split, "--model", str(model),
            "--out", str(out), "--T", "2", "--device", "cpu", "--no-progress"]


def test_calibrate_too_few_matches_is_a_clear_error(tiny_kitti, tiny_checkpoint, tmp_path,  # noqa: F811
                                                    capsys):
    out = tmp_path / "c.json"
    assert main(_args(tiny_kitti, tiny_checkpoint, out) + ["--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert "matched detections" in err and "needs n >=" in err
    assert not out.exists()


def test_calibrate_refuses_the_recorded_training_split(tiny_kitti, tmp_path, capsys):  # noqa: F811
    import torch

    from detector.checkpoint import save_checkpoint
    from detector.gridmap import GridSpec
    from detector.model import TwoStageDetector

    torch.manual_seed(0)
    model = TwoStageDetector("l1_dropout", 5, width=16, num_rois=20)
    spec = GridSpec(x_range=(0.0, 10.24), y_range=(-5.12, 5.12))
    ck = save_checkpoint(tmp_path / "last.pt", model, spec.to_dict(),
                         {"state": {"settings": {"data": str(tiny_kitti)}}})
    assert main(_args(tiny_kitti, ck, tmp_path / "c.json", split="train")) == 2
    assert "trained on" in capsys.readouterr().err


def test_calibrate_end_to_end_recovers_known_miscalibration(tiny_kitti, tiny_checkpoint,  # noqa: F811
                                                            tmp_path, monkeypatch, capsys):
    import detector.api
    from detector.dataset import KittiDataset

    ds = KittiDataset(tiny_kitti, "val")
    oracle = OracleDetector(ds, miscal=0.25, fp=1, seed=4)  # reports a quarter of the variance
    monkeypatch.setattr(detector.api, "load_detector", lambda *a, **k: oracle)
    out = tmp_path / "cal" / "c.json"
    assert main(_args(tiny_kitti, tiny_checkpoint, out)) == 0
    text = capsys.readouterr().out
    assert "scales" in text and "missed" in text and "levels" in text
    doc = json.loads(out.read_text())
    assert doc["provenance"]["split"] == "val" and doc["provenance"]["frames"] == len(ds)
    cal = Calibrator.load(out)
    n = cal.pooled.n
    assert n >= 99 and oracle.calls == len(ds)
    # ML scale of a known factor 4: relative standard error sqrt(2 / (2 n))
    se = np.sqrt(2.0 / (2 * n))
    for s in cal.pooled.scales[:2]:
        assert abs(np.log(s / 4.0)) <= 3 * se + 0.05, cal.pooled.scales

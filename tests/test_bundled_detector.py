"""The bundled default detector on the real KITTI fixture frames, with its calibration."""

from pathlib import Path

import numpy as np
import pytest
import torch

from detector.kitti import objects_to_velo_boxes, read_calib, read_labels, read_velodyne

torch.set_num_threads(1)
ROOT = Path(__file__).parent / "data" / "kitti" / "training"


@pytest.fixture(scope="module")
def det():
    from detector import load_detector

    return load_detector(device="cpu")


def _frame(fid):
    objs = [o for o in read_labels(ROOT / "label_2" / f"{fid}.txt") if o.type != "DontCare"]
    boxes = objects_to_velo_boxes(objs, read_calib(ROOT / "calib" / f"{fid}.txt"))
    return read_velodyne(ROOT / "velodyne" / f"{fid}.bin"), objs, boxes


def test_default_detector_ships_its_calibration(det):
    assert det.config.key == "l1_dropout"
    assert det.calibrator is not None
    assert set(det.calibrator.summary()["classes"]) >= {"Car", "Pedestrian"}


def test_finds_the_real_pedestrian_and_cyclist_without_real_training_data(det):
    # Trained on synthetic scans only: the pedestrian at 8.7 m (frame 000000) and the
    # cyclist at 46 m (frame 000001) are found with their class, centre within 0.5 m.
    for fid, cls in (("000000", "Pedestrian"), ("000001", "Cyclist")):
        points, objs, gt = _frame(fid)
        (i,) = [k for k, o in enumerate(objs) if o.type == cls]
        torch.manual_seed(0)  # the MC-dropout passes
        boxes = det.detect(points, T=15)
        same = np.flatnonzero(np.asarray(boxes.labels) == cls)
        assert len(same), f"no {cls} detected in {fid}"
        d = np.hypot(boxes.mean[same, 0] - gt[i, 0], boxes.mean[same, 1] - gt[i, 1])
        assert d.min() < 0.5, (fid, cls, d.min())


def test_calibrated_hull_of_a_raw_detection(det):
    points, _, _ = _frame("000000")
    boxes = det.detect(points, T=15)
    box = boxes[int(np.argmax(boxes.scores))]
    hull = det.calibrator.hull(box, 0.9)
    assert hull.p == 0.9
    assert 0.0 < hull.level < 1.0 and hull.level != 0.9
    assert np.isfinite(hull.vertices).all()
    # Calibrated levels are non-decreasing in p, so calibrated hulls still nest.
    wider = det.calibrator.hull(box, 0.95)
    assert wider.level >= hull.level
    assert wider.polygon.buffer(1e-9).contains(hull.polygon)


def test_every_shipped_weights_file_loads_and_runs():
    """Each bundled configuration loads under its registry key and detects on a real scan,
    so shipped weights and the code's configurations cannot drift apart."""
    import json

    from detector import load_detector
    from detector.api import WEIGHTS_DIR
    from detector.model.configs import REGISTRY

    shipped = sorted(p.stem for p in WEIGHTS_DIR.glob("*.pt"))
    assert "l1_dropout" in shipped and "baseline" in shipped
    provenance = json.loads((WEIGHTS_DIR / "weights.json").read_text())
    points, _, _ = _frame("000000")
    for key in shipped:
        assert key in REGISTRY and key in provenance, key
        det = load_detector(key, device="cpu")
        assert det.config.key == key
        boxes = det.detect(points, T=2)
        assert len(boxes) > 0 and np.isfinite(boxes.mean).all(), key
    # Anch. Dropout is an inference mode of Dropout Head's weights.
    if "dropout_head" in shipped:
        assert load_detector("anch_dropout", device="cpu").config.key == "anch_dropout"

"""The fully convolutional detector, trained on the front view, runs on the 360-degree
grid map and finds objects behind the sensor (needs bundled weights)."""

import math

import numpy as np
import pytest
import torch

from detector.api import WEIGHTS_DIR

torch.set_num_threads(1)
pytestmark = pytest.mark.skipif(not (WEIGHTS_DIR / "baseline.pt").is_file(),
                                reason="bundled baseline weights not present")


def _found(det, cars, radius=2.0):
    if len(cars) == 0 or len(det) == 0:
        return np.zeros(len(cars), bool)
    c = det.mean[(det.labels == 0) & (det.scores >= 0.3), :2]
    if len(c) == 0:
        return np.zeros(len(cars), bool)
    d = np.hypot(cars[:, None, 0] - c[None, :, 0], cars[:, None, 1] - c[None, :, 1])
    return d.min(1) <= radius


def test_finds_cars_behind_the_sensor(tmp_path):
    from detector.api import load_detector
    from detector.dataset import KittiDataset
    from detector.gridmap import GridSpec
    from detector.synth import generate_dataset
    from detector.train import augment, frame_targets

    root = generate_dataset(tmp_path / "s", frames=4, seed=12345, profile="urban",
                            split_fractions=(0.0, 1.0, 0.0), progress=False)
    det = load_detector("baseline", device="cpu")
    surround = GridSpec.surround()
    front_hits = back_hits = n = 0
    for frame in KittiDataset(root, "val"):
        boxes, labels = frame_targets(frame)
        near = (labels == 0) & (boxes[:, 0] > 3) & (boxes[:, 0] < 35) & (np.abs(boxes[:, 1]) < 15)
        if not near.any():
            continue
        front = det.detect_detections(frame.points, mode="deterministic")
        pts, back = augment(frame.points, boxes[near], math.pi, flip=False)
        behind = det.detect_detections(pts, mode="deterministic", spec=surround)
        front_hits += int(_found(front, boxes[near]).sum())
        back_hits += int(_found(behind, back).sum())
        n += int(near.sum())
    assert n > 0
    assert front_hits >= 0.5 * n
    assert back_hits >= 0.8 * front_hits

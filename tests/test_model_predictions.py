"""Detections to KITTI boxes and the JSON sidecar, on hand examples."""

import json
import math

import numpy as np

from detector.inference import Detections
from detector.predictions import (
    CLASS_HEIGHTS,
    detections_to_velo_boxes,
    sidecar_dict,
    write_sidecar,
)


def _dets():
    mean = np.array([[10.0, -2.0, math.log(4.0), math.log(2.0), 1.0, 0.0],
                     [5.0, 1.0, math.log(0.8), math.log(0.6), 0.0, 1.0]])
    epi = np.stack([np.eye(6) * 0.01, np.eye(6) * 0.02])
    ale = np.stack([np.eye(6) * 0.03, np.zeros((6, 6))])
    probs = np.array([[0.7, 0.1, 0.1, 0.1], [0.1, 0.8, 0.05, 0.05]])
    return Detections(mean, epi, ale, probs[:, :3].max(1), np.array([0, 1]), probs)


def test_velo_boxes_hand_example():
    b = detections_to_velo_boxes(_dets(), ground_z=-1.73)
    # sin 2phi = 1, cos 2phi = 0 -> phi = pi/4; the car stands on the ground
    np.testing.assert_allclose(b[0], [10, -2, -1.73 + CLASS_HEIGHTS[0] / 2, 4, 2,
                                      CLASS_HEIGHTS[0], math.pi / 4], atol=1e-12)
    np.testing.assert_allclose(b[1, [3, 4, 6]], [0.8, 0.6, 0.0], atol=1e-12)
    assert detections_to_velo_boxes(Detections.empty()).shape == (0, 7)


def test_sidecar_roundtrip(tmp_path):
    d = _dets()
    side = sidecar_dict(d, "000007", "l1_dropout", "batched_head", 15)
    path = write_sidecar(tmp_path / "000007.json", side)
    back = json.loads(path.read_text())
    assert back["version"] == 1 and back["frame_id"] == "000007"
    assert [o["type"] for o in back["objects"]] == ["Car", "Pedestrian"]
    np.testing.assert_allclose(back["objects"][0]["cov"], np.eye(6) * 0.04)
    p = np.array([0.7, 0.1, 0.1, 0.1])
    assert abs(back["objects"][0]["entropy"] - float(-(p * np.log(p)).sum())) < 1e-12

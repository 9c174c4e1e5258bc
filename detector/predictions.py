"""Detections to KITTI label files and the per-frame JSON sidecar.

KITTI predictions carry only a box and a score; the sidecar ``ID.json`` carries each
object's uncertainty (format ``uncertain-objects-detections``, version 1)::

    {"format": "uncertain-objects-detections", "version": 1, "frame_id": "000123",
     "model": "l1_dropout", "mode": "batched_head", "T": 15,
     "parameters": ["x", "y", "log_l", "log_w", "sin_2phi", "cos_2phi"],
     "frame": "velodyne",
     "classes": ["Car", "Pedestrian", "Cyclist", "Background"],
     "objects": [{"type": "Car", "score": 0.93, "mean": [6 floats],
                  "cov": [[6 x 6]], "cov_epistemic": [[...]], "cov_aleatoric": [[...]],
                  "class_probs": [4 floats], "entropy": 0.31}, ...]}

Objects are in the same order as the lines of ``ID.txt``. Means are sensor-frame
(velodyne) parameter vectors [m]; covariances are the model's own, uncalibrated.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from detector.inference import Detections

__all__ = ["SIDECAR_FORMAT", "SIDECAR_VERSION", "CLASS_HEIGHTS", "detections_to_velo_boxes",
           "detections_to_objects", "sidecar_dict", "write_sidecar"]

SIDECAR_FORMAT = "uncertain-objects-detections"
SIDECAR_VERSION = 1
# Box heights [m] written for each class (the detector works in the ground plane).
CLASS_HEIGHTS = (1.56, 1.73, 1.73)


def detections_to_velo_boxes(det: Detections, ground_z: float = -1.73) -> np.ndarray:
    """(N, 7) velodyne boxes ``[x, y, z, l, w, h, yaw]``: the BEV box of each mean, the
    class height, standing on the ground plane ``z = ground_z`` (centre at h / 2)."""
    b = det.boxes
    h = np.asarray(CLASS_HEIGHTS)[det.labels.astype(int)] if len(det) else np.zeros(0)
    return np.column_stack([b[:, 0], b[:, 1], ground_z + h / 2, b[:, 2], b[:, 3], h, b[:, 4]])


def detections_to_objects(det: Detections, calib, ground_z: float = -1.73) -> list:
    """KITTI :class:`~detector.kitti.Object3D` list (camera frame, score set)."""
    from detector.kitti import velo_boxes_to_objects

    if len(det) == 0:
        return []
    return velo_boxes_to_objects(detections_to_velo_boxes(det, ground_z), calib,
                                 det.label_names, det.scores)


def sidecar_dict(det: Detections, frame_id: str, model: str, mode: str, T: int) -> dict:
    """The sidecar of one frame (see the module docstring)."""
    ent = det.entropy
    objs = [{"type": name, "score": float(det.scores[i]), "mean": det.mean[i].tolist(),
             "cov": det.cov[i].tolist(), "cov_epistemic": det.cov_epistemic[i].tolist(),
             "cov_aleatoric": det.cov_aleatoric[i].tolist(),
             "class_probs": det.class_probs[i].tolist(), "entropy": float(ent[i])}
            for i, name in enumerate(det.label_names)]
    return {"format": SIDECAR_FORMAT, "version": SIDECAR_VERSION, "frame_id": frame_id,
            "model": model, "mode": mode, "T": int(T),
            "parameters": ["x", "y", "log_l", "log_w", "sin_2phi", "cos_2phi"],
            "frame": "velodyne", "classes": ["Car", "Pedestrian", "Cyclist", "Background"],
            "objects": objs}


def write_sidecar(path, data: dict) -> Path:
    """Write a sidecar atomically."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)
    return path

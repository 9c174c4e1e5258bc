"""Confident false positives on labelled scans (``docs/design.md``, evaluation).

The benchmark's AP hides what a planner meets first on real scans: confident
detections of nothing. :func:`confident_false_positives` counts them: a detection is a
confident false positive when its score is at least ``min_score``, it lies in the
camera's field of view within ``max_range`` of the sensor, no labelled object of any
type is near it (centre within the label's half diagonal plus ``margin``) and its
centre does not project into a DontCare region of the image. :func:`found_labels`
says which labels a detection of their class overlaps (rotated BEV IoU) at that score.
"""

from __future__ import annotations

import numpy as np

from detector.kitti_boxes import in_camera_fov, objects_to_velo_boxes

__all__ = ["confident_false_positives", "found_labels"]

_TYPES = ("Car", "Pedestrian", "Cyclist")
_DET_BOTTOM = -1.73  # [m] sensor-frame ground under a detection (KITTI's mounting)
_DET_HEIGHT = 1.5  # [m] the height given a BEV detection to place it in the image


def _det_boxes7(boxes5: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes5, dtype=np.float64).reshape(-1, 5)
    z = np.full(len(b), _DET_BOTTOM + _DET_HEIGHT / 2)
    return np.c_[b[:, :2], z, b[:, 2:4], np.full(len(b), _DET_HEIGHT), b[:, 4]]


def confident_false_positives(boxes, scores, objects, calib, min_score: float = 0.5,
                              max_range: float = 40.0, margin: float = 1.0) -> np.ndarray:
    """(N,) bool: which detections are confident false positives (module docstring).

    Parameters
    ----------
    boxes : (N, 5) ``[x, y, l, w, yaw]`` sensor-frame BEV detections; scores : (N,).
    objects : the frame's labels (``Object3D``, DontCare included); calib : its Calib.
    min_score, max_range [m], margin [m] : see the module docstring.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(b) != len(s):
        raise ValueError(f"boxes and scores differ in length: {len(b)} != {len(s)}")
    if not max_range > 0 or margin < 0:
        raise ValueError(f"need max_range > 0 and margin >= 0, got {max_range}, {margin}")
    if len(b) == 0:
        return np.zeros(0, dtype=bool)
    b7 = _det_boxes7(b)
    fp = (s >= min_score) & (np.hypot(b[:, 0], b[:, 1]) <= max_range)
    fp &= in_camera_fov(b7, calib)
    real = [o for o in objects if o.type != "DontCare"]
    if real:
        lab = objects_to_velo_boxes(real, calib)
        reach = 0.5 * np.hypot(lab[:, 3], lab[:, 4]) + margin
        d = np.hypot(b[:, None, 0] - lab[None, :, 0], b[:, None, 1] - lab[None, :, 1])
        fp &= ~(d <= reach[None, :]).any(1)
    care = [o for o in objects if o.type == "DontCare"]
    if care and fp.any():
        uv = calib.velo_to_image(b7[:, :3])
        front = calib.velo_to_rect(b7[:, :3])[:, 2] > 0
        boxes2d = np.array([o.bbox for o in care])
        inside = ((uv[:, None, 0] >= boxes2d[None, :, 0]) & (uv[:, None, 0] <= boxes2d[None, :, 2])
                  & (uv[:, None, 1] >= boxes2d[None, :, 1])
                  & (uv[:, None, 1] <= boxes2d[None, :, 3])).any(1)
        fp &= ~(front & inside)
    return fp


def found_labels(boxes, scores, labels, objects, calib, min_score: float = 0.5,
                 iou: float = 0.5) -> list[dict]:
    """For each Car / Pedestrian / Cyclist label: the best rotated BEV IoU of a detection
    of its class with score >= ``min_score``, that detection's score, and whether the
    IoU reaches ``iou``. ``labels``: (N,) class names of the detections."""
    from detector.bev_iou import bev_iou

    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    names = np.asarray(labels, dtype=object).reshape(-1)
    out = []
    for o in objects:
        if o.type not in _TYPES:
            continue
        lab = objects_to_velo_boxes([o], calib)[0]
        ok = (names == o.type) & (s >= min_score)
        best, score = 0.0, None
        if ok.any():
            v = bev_iou(lab[None, [0, 1, 3, 4, 6]], b[ok])[0]
            k = int(np.argmax(v))
            best, score = float(v[k]), float(s[ok][k])
        out.append({"type": o.type, "range_m": float(np.hypot(lab[0], lab[1])),
                    "best_iou": best, "score": score, "found": best >= iou})
    return out

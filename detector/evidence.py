"""Point evidence of detections: how many lidar returns off the ground a detection's
footprint holds (``docs/design.md``, post-processing).

A detection with (almost) no returns above the ground is a guess from context, e.g.
an occlusion shadow shaped like a pedestrian: ``InferenceSettings.min_points`` drops
those (:func:`keep_supported`, applied by :meth:`detector.api.Detector.detect_grid`
whenever the scan is at hand: ``detect``, ``detect_detections`` and the closed-loop
harness's detector perception alike).
"""

from __future__ import annotations

import numpy as np

__all__ = ["nonground_point_counts", "keep_supported"]


def nonground_point_counts(points, boxes, spec, clearance: float = 0.2) -> np.ndarray:
    """(N,) returns of ``points`` (M, >=3) inside each BEV box (N, 5) ``[x, y, l, w,
    yaw]`` that lie more than ``clearance`` [m] above the ground of ``spec`` (its flat
    ``ground_z``, or the fitted plane when ``spec.ground == 'plane'``) and no higher
    than ``spec.z_max`` above it."""
    from detector.gridmap import fit_ground_plane

    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    p = np.asarray(points, dtype=np.float64)
    if len(b) == 0 or len(p) == 0:
        return np.zeros(len(b), dtype=np.int64)
    coef = fit_ground_plane(p, spec) if spec.ground == "plane" else None
    a, bb, c = coef if coef is not None else (0.0, 0.0, spec.ground_z)
    h = p[:, 2] - (a * p[:, 0] + bb * p[:, 1] + c)
    p = p[(h > clearance) & (h <= spec.z_max)]
    out = np.zeros(len(b), dtype=np.int64)
    for i, (x, y, length, width, yaw) in enumerate(b):
        r = 0.5 * np.hypot(length, width)
        near = p[(np.abs(p[:, 0] - x) <= r) & (np.abs(p[:, 1] - y) <= r)]
        dx, dy = near[:, 0] - x, near[:, 1] - y
        co, si = np.cos(yaw), np.sin(yaw)
        out[i] = int(np.sum((np.abs(co * dx + si * dy) <= length / 2)
                            & (np.abs(-si * dx + co * dy) <= width / 2)))
    return out


def keep_supported(det, points, spec, min_points: int):
    """The detections of ``det`` (:class:`detector.inference.Detections`) whose
    footprint holds at least ``min_points`` returns of the scan ``points`` (M, >=3)
    off the ground of ``spec`` (:func:`nonground_point_counts`); ``min_points`` 0
    keeps all."""
    if isinstance(min_points, bool) or not isinstance(min_points, (int, np.integer)) \
            or min_points < 0:
        raise ValueError(f"min_points must be an integer >= 0, got {min_points!r}")
    if min_points == 0 or len(det) == 0:
        return det
    return det.select(np.flatnonzero(nonground_point_counts(points, det.boxes, spec)
                                     >= min_points))

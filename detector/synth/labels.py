"""KITTI labels of a simulated scan: truncation, occlusion level and 2-D box.

Occlusion levels follow KITTI's meaning (0 fully visible, 1 partly occluded, 2 largely
occluded, 3 unknown) and are measured from the scan: of the rays whose path meets an
object's shapes (``reach``), the share stopped earlier by another object or by clutter
(``blocked``; the ground does not count) gives level 0 below 15 %, 1 below 50 %, else 2.
An object that no return lands on (no ray reaches it, every ray is blocked, or drop-outs
took them all) is kept with level 3, so an evaluation ignores it rather than counting a
miss. Truncation and the 2-D box come from projecting the 3-D box into the KITTI P2
camera (:func:`detector.kitti.velo_boxes_to_objects`); objects behind the camera get
truncation 1 and an empty 2-D box, and are still labelled so a detector learns 360
degrees (the benchmark filters to the camera's field of view itself).
"""

from __future__ import annotations

import numpy as np

LABEL_RANGE = 75.0
"""Objects whose centre lies within this horizontal distance are labelled [m]. It equals
the scenes' spawn range, so no object in a scan goes unlabelled (the 360-degree grid's
corners reach 72.4 m)."""
OCCLUSION_THRESHOLDS = (0.15, 0.5)


def occlusion_levels(reach, blocked, n_points, thresholds=OCCLUSION_THRESHOLDS) -> np.ndarray:
    """(N,) KITTI occlusion levels 0-3 from per-object ray counts.

    Parameters
    ----------
    reach : (N,) rays meeting the object's shapes.
    blocked : (N,) of those, rays stopped earlier by something else.
    n_points : (N,) returns on the object.
    thresholds : blocked shares separating levels 0/1 and 1/2.

    Examples
    --------
    >>> occlusion_levels([100, 100, 100, 0], [0, 30, 80, 0], [90, 60, 15, 0]).tolist()
    [0, 1, 2, 3]
    """
    reach = np.asarray(reach, dtype=np.float64)
    blocked = np.asarray(blocked, dtype=np.float64)
    n_points = np.asarray(n_points)
    if not (reach.shape == blocked.shape == n_points.shape):
        raise ValueError(f"reach, blocked and n_points must have one shape, got {reach.shape}, "
                         f"{blocked.shape}, {n_points.shape}")
    lo, hi = thresholds
    if not (0 < lo < hi < 1):
        raise ValueError(f"thresholds must satisfy 0 < lo < hi < 1, got {thresholds!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(reach > 0, blocked / reach, 1.0)
    level = np.where(share < lo, 0, np.where(share < hi, 1, 2))
    return np.where((reach == 0) | (n_points == 0), 3, level).astype(np.int64)


def scene_labels(scene, result, calib, label_range: float = LABEL_RANGE):
    """KITTI objects for the scene's objects within ``label_range`` of the sensor.

    Parameters
    ----------
    scene : :class:`detector.synth.scenes.Scene`.
    result : :class:`detector.synth.lidar.ScanResult` of that scene.
    calib : :class:`detector.kitti.Calib` (its P2 defines truncation and 2-D boxes).
    label_range : horizontal range [m].

    Returns
    -------
    objects : list of :class:`detector.kitti.Object3D`.
    index : (K,) indices into ``scene.boxes`` of the labelled objects.
    """
    from detector.kitti import velo_boxes_to_objects

    if not (np.isfinite(label_range) and label_range > 0):
        raise ValueError(f"label_range must be positive, got {label_range!r}")
    boxes = scene.boxes
    index = np.flatnonzero(np.hypot(boxes[:, 0], boxes[:, 1]) <= label_range)
    occ = occlusion_levels(result.reach, result.blocked, result.n_points)[index]
    objects = velo_boxes_to_objects(boxes[index], calib, [str(c) for c in
                                                          scene.classes[index]],
                                    occluded=occ)
    return objects, index

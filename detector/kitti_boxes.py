"""Box conversions between KITTI camera labels, velodyne-frame boxes and the paper's
parameter vector.

A velodyne box is a row ``[x, y, z, l, w, h, yaw]`` (float64) in the sensor frame: the
centre ``(x, y, z)`` [m] (z the vertical centre of the box), length along the heading,
width across it, height [m], and yaw [rad] counter-clockwise from +x, in (-pi, pi].
"""

from __future__ import annotations

import warnings

import numpy as np

from detector.kitti_calib import Calib
from detector.kitti_labels import Object3D
from uncertain_objects.angles import wrap_angle  # the one convention, (-pi, pi]
from uncertain_objects.boxes import box_corners  # the one vertex order

__all__ = [
    "wrap_angle", "objects_to_velo_boxes", "velo_boxes_to_objects", "velo_boxes_to_params",
    "params_to_velo_boxes", "box_corners_bev", "box_corners_3d", "points_in_boxes",
    "in_camera_fov", "canonical_velo_boxes",
]

# 3-D corner signs (l, w, h) in the box frame: the bottom face counter-clockwise seen
# from above, starting front-right, then the top face in the same order.
_CORNER_SIGNS = np.array([[1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, -1],
                          [1, -1, 1], [1, 1, 1], [-1, 1, 1], [-1, -1, 1]], dtype=np.float64) / 2
_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                   [0, 4], [1, 5], [2, 6], [3, 7]])
_NEAR = 0.1  # near plane for 2-D boxes of objects crossing the image plane [m]


def _boxes(name: str, boxes, min_cols: int = 7) -> np.ndarray:
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, min_cols)
    if arr.ndim != 2 or arr.shape[1] != min_cols:
        raise ValueError(f"{name} must have shape (N, {min_cols}), got {arr.shape}")
    return arr


def objects_to_velo_boxes(objects, calib: Calib) -> np.ndarray:
    """KITTI labels -> (N, 7) velodyne boxes ``[x, y, z, l, w, h, yaw]``.

    The label location is the bottom centre in the rectified camera frame, whose y axis
    points down, so the box centre is ``location - (0, h/2, 0)`` mapped by
    ``calib.rect_to_velo``; ``yaw = -rotation_y - pi/2`` wrapped to (-pi, pi].
    Filter out DontCare objects first: their fields are placeholders.
    """
    objects = list(objects)
    if not objects:
        return np.zeros((0, 7))
    dims = np.array([o.dimensions for o in objects])  # h, w, l
    loc = np.array([o.location for o in objects])
    ry = np.array([o.rotation_y for o in objects])
    centre_rect = loc - np.c_[np.zeros(len(loc)), dims[:, 0] / 2, np.zeros(len(loc))]
    centre = calib.rect_to_velo(centre_rect)
    return np.c_[centre, dims[:, 2], dims[:, 1], dims[:, 0], wrap_angle(-ry - np.pi / 2)]


def box_corners_3d(boxes) -> np.ndarray:
    """(N, 7) velodyne boxes -> (N, 8, 3) corners [m]; bottom face first (see
    ``_CORNER_SIGNS``: counter-clockwise from front-right), then the top face."""
    b = _boxes("boxes", boxes)
    local = _CORNER_SIGNS[None] * b[:, None, 3:6]
    c, s = np.cos(b[:, 6])[:, None], np.sin(b[:, 6])[:, None]
    x = c * local[..., 0] - s * local[..., 1] + b[:, None, 0]
    y = s * local[..., 0] + c * local[..., 1] + b[:, None, 1]
    return np.stack([x, y, local[..., 2] + b[:, None, 2]], axis=-1)


def _image_boxes(corners_rect: np.ndarray, calib: Calib):
    """2-D boxes (N, 4) of corner sets (N, 8, 3) in rect coords, clipped at the near
    plane z = _NEAR (edges crossing it are cut there); NaN rows when nothing is in front."""
    n = corners_rect.shape[0]
    a = corners_rect[:, _EDGES[:, 0]]
    b = corners_rect[:, _EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    crosses = (za - _NEAR) * (zb - _NEAR) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, (_NEAR - za) / (zb - za), 0.0)
    cut = a + t[..., None] * (b - a)
    pts = np.concatenate([corners_rect, cut], axis=1)  # (N, 20, 3)
    valid = np.concatenate([corners_rect[..., 2] >= _NEAR, crosses], axis=1)
    uv = calib.rect_to_image(np.where(valid[..., None], pts, 1.0).reshape(-1, 3))
    uv = np.where(valid[..., None], uv.reshape(n, -1, 2), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: nothing in front
        lo = np.nanmin(uv, axis=1)
        hi = np.nanmax(uv, axis=1)
    return np.c_[lo, hi]


def velo_boxes_to_objects(boxes, calib: Calib, types, scores=None, image_size=(1242, 375),
                          occluded=None) -> list[Object3D]:
    """(N, 7) velodyne boxes -> KITTI objects, the exact inverse of
    :func:`objects_to_velo_boxes` for location, dimensions and rotation_y.

    Parameters
    ----------
    boxes : (N, 7) ``[x, y, z, l, w, h, yaw]``, velodyne frame.
    calib : the frame's calibration.
    types : one class name, or N of them.
    scores : None, or (N,) confidences written as the 16th field.
    image_size : (width, height) of P2's image [px].
    occluded : None (all 0), or (N,) occlusion levels 0-3.

    Notes
    -----
    bbox: the 8 corners projected through P2 (edges cut at a near plane 0.1 m in front
    of the camera), then clipped to the image. truncated: the share of the unclipped 2-D
    box's area outside the image (1 when nothing is in front of the camera, and the
    bbox is then all zeros). alpha = rotation_y - atan2(x, z) of the centre in the
    rectified camera frame, wrapped to (-pi, pi].
    """
    b = _boxes("boxes", boxes)
    n = len(b)
    types = [types] * n if isinstance(types, str) else list(types)
    if len(types) != n:
        raise ValueError(f"types must be one name or {n} names, got {len(types)}")
    if scores is not None:
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        if scores.shape != (n,):
            raise ValueError(f"scores must have shape ({n},), got {scores.shape}")
    occ = np.zeros(n, dtype=int) if occluded is None else np.asarray(occluded).reshape(-1)
    if occ.shape != (n,):
        raise ValueError(f"occluded must have shape ({n},), got {occ.shape}")
    width, height = (float(v) for v in image_size)
    if not (width > 0 and height > 0):
        raise ValueError(f"image_size must be positive (width, height), got {image_size!r}")
    if n == 0:
        return []
    centre_rect = calib.velo_to_rect(b[:, :3])
    loc = centre_rect + np.c_[np.zeros(n), b[:, 5] / 2, np.zeros(n)]
    ry = wrap_angle(-b[:, 6] - np.pi / 2)
    alpha = wrap_angle(ry - np.arctan2(centre_rect[:, 0], centre_rect[:, 2]))
    corners = calib.velo_to_rect(box_corners_3d(b).reshape(-1, 3)).reshape(n, 8, 3)
    raw = _image_boxes(corners, calib)
    visible = np.all(np.isfinite(raw), axis=1)
    raw = np.where(visible[:, None], raw, 0.0)
    clipped = np.c_[np.clip(raw[:, 0], 0, width - 1), np.clip(raw[:, 1], 0, height - 1),
                    np.clip(raw[:, 2], 0, width - 1), np.clip(raw[:, 3], 0, height - 1)]
    area_raw = (raw[:, 2] - raw[:, 0]) * (raw[:, 3] - raw[:, 1])
    area_in = (clipped[:, 2] - clipped[:, 0]) * (clipped[:, 3] - clipped[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        trunc = np.where(visible & (area_raw > 0), 1.0 - area_in / area_raw, 1.0)
    trunc = np.clip(trunc, 0.0, 1.0)
    return [Object3D(type=types[i], truncated=trunc[i], occluded=int(occ[i]), alpha=alpha[i],
                     bbox=clipped[i], dimensions=(b[i, 5], b[i, 4], b[i, 3]), location=loc[i],
                     rotation_y=ry[i], score=None if scores is None else scores[i])
            for i in range(n)]


def velo_boxes_to_params(boxes) -> np.ndarray:
    """(N, 7) velodyne boxes -> (N, 6) paper parameters
    ``[x, y, log l, log w, sin 2yaw, cos 2yaw]`` (sensor frame, metres)."""
    b = _boxes("boxes", boxes)
    if np.any(b[:, 3:5] <= 0):
        raise ValueError(f"boxes l and w must be positive, got min {b[:, 3:5].min()!r}")
    return np.c_[b[:, 0], b[:, 1], np.log(b[:, 3]), np.log(b[:, 4]),
                 np.sin(2 * b[:, 6]), np.cos(2 * b[:, 6])]


def params_to_velo_boxes(params, z, h) -> np.ndarray:
    """(N, 6) paper parameters plus vertical centre ``z`` and height ``h`` [m] (scalars or
    (N,)) -> (N, 7) velodyne boxes. The 2-yaw encoding leaves the heading's direction
    open: yaw = atan2(sin 2yaw, cos 2yaw) / 2 lies in (-pi/2, pi/2]."""
    p = _boxes("params", params, 6)
    n = len(p)
    z = np.broadcast_to(np.asarray(z, dtype=np.float64), (n,))
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (n,))
    yaw = np.arctan2(p[:, 4], p[:, 5]) / 2
    return np.c_[p[:, 0], p[:, 1], z, np.exp(p[:, 2]), np.exp(p[:, 3]), h, yaw]


def canonical_velo_boxes(boxes) -> np.ndarray:
    """Boxes with l >= w (the design's canonical form): where w > l, swap them and turn
    yaw by pi/2 (the same footprint)."""
    b = _boxes("boxes", boxes).copy()
    swap = b[:, 4] > b[:, 3]
    b[swap, 3], b[swap, 4] = b[swap, 4], b[swap, 3].copy()
    b[swap, 6] = wrap_angle(b[swap, 6] + np.pi / 2)
    return b


def box_corners_bev(boxes) -> np.ndarray:
    """Footprint corners (N, 4, 2) [m], counter-clockwise from front-right.

    ``boxes`` is (N, 7) ``[x, y, z, l, w, h, yaw]`` (columns 0, 1, 3, 4, 6 used) or
    (N, 5) ``[x, y, l, w, yaw]``.
    """
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 7:
        x, y, l, w, yaw = arr[:, 0], arr[:, 1], arr[:, 3], arr[:, 4], arr[:, 6]
    elif arr.ndim == 2 and arr.shape[1] == 5:
        x, y, l, w, yaw = arr.T
    else:
        raise ValueError(f"boxes must have shape (N, 7) or (N, 5), got {arr.shape}")
    return box_corners(x, y, yaw, l, w)


def points_in_boxes(points, boxes) -> np.ndarray:
    """(M, N) bool: point n lies inside (or on) box m. points (N, >=3) and boxes (M, 7)
    in the same frame (velodyne)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 3:
        raise ValueError(f"points must have shape (N, 3) or (N, 4), got {p.shape}")
    b = _boxes("boxes", boxes)
    dx = p[None, :, 0] - b[:, None, 0]
    dy = p[None, :, 1] - b[:, None, 1]
    c, s = np.cos(b[:, 6])[:, None], np.sin(b[:, 6])[:, None]
    inside = np.abs(c * dx + s * dy) <= b[:, None, 3] / 2
    inside &= np.abs(-s * dx + c * dy) <= b[:, None, 4] / 2
    inside &= np.abs(p[None, :, 2] - b[:, None, 2]) <= b[:, None, 5] / 2
    return inside


def in_camera_fov(boxes, calib: Calib, image_width: float = 1242) -> np.ndarray:
    """(N,) bool: the benchmark's field-of-view rule, the same for labels and
    predictions: the box's bottom centre lies in front of the camera (rectified
    depth > 0) and projects into P2's image columns [0, image_width)."""
    b = _boxes("boxes", boxes)
    if len(b) == 0:
        return np.zeros(0, dtype=bool)
    bottom = calib.velo_to_rect(b[:, :3]) + np.c_[np.zeros(len(b)), b[:, 5] / 2,
                                                   np.zeros(len(b))]
    front = bottom[:, 2] > 0
    u = calib.rect_to_image(np.where(front[:, None], bottom, 1.0))[:, 0]
    return front & (u >= 0) & (u < image_width)

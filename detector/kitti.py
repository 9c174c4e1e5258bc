"""The KITTI object-detection format: velodyne scans, labels, calibration, image sets,
and the box conversions between them.

Layout of a dataset root (the benchmark's own, also written by ``uncertain-objects
synth``)::

    ROOT/ImageSets/NAME.txt              one frame id per line (train, val, test, ...)
    ROOT/training/velodyne/ID.bin        float32 x y z reflectance, velodyne frame
    ROOT/training/label_2/ID.txt         camera-frame labels (15 fields, 16th = score)
    ROOT/training/calib/ID.txt           P0-P3, R0_rect, Tr_velo_to_cam, Tr_imu_to_velo

Calibration lives in :mod:`detector.kitti_calib`, labels in :mod:`detector.kitti_labels`
and box conversions in :mod:`detector.kitti_boxes`; everything is re-exported here.

Examples
--------
>>> from detector.kitti import read_velodyne, read_labels, read_calib
>>> from detector.kitti import objects_to_velo_boxes, points_in_boxes
>>> root = "tests/data/kitti/training"
>>> pts = read_velodyne(f"{root}/velodyne/000000.bin")
>>> boxes = objects_to_velo_boxes(read_labels(f"{root}/label_2/000000.txt"),
...                               read_calib(f"{root}/calib/000000.txt"))
>>> int(points_in_boxes(pts[:, :3], boxes).sum()) > 100
True
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from detector.kitti_boxes import (
    box_corners_3d,
    box_corners_bev,
    canonical_velo_boxes,
    in_camera_fov,
    objects_to_velo_boxes,
    params_to_velo_boxes,
    points_in_boxes,
    velo_boxes_to_objects,
    velo_boxes_to_params,
    wrap_angle,
)
from detector.kitti_calib import Calib, read_calib, write_calib
from detector.kitti_labels import Object3D, format_label_line, read_labels, write_labels

__all__ = [
    "Calib", "Object3D", "read_velodyne", "check_velodyne_size", "write_velodyne",
    "read_labels", "write_labels",
    "format_label_line", "read_calib", "write_calib", "read_imageset", "write_imageset",
    "frame_path", "objects_to_velo_boxes", "velo_boxes_to_objects", "velo_boxes_to_params",
    "params_to_velo_boxes", "box_corners_bev", "box_corners_3d", "points_in_boxes",
    "in_camera_fov", "canonical_velo_boxes", "wrap_angle", "filter_finite_points",
    "SUBDIRS", "EXTENSIONS",
]

log = logging.getLogger(__name__)

SUBDIRS = {"velodyne": "velodyne", "label": "label_2", "calib": "calib"}
EXTENSIONS = {"velodyne": ".bin", "label": ".txt", "calib": ".txt"}


def frame_path(root, kind: str, frame_id: str, part: str = "training") -> Path:
    """``ROOT/part/{velodyne,label_2,calib}/ID.{bin,txt}`` for kind in
    'velodyne', 'label', 'calib'."""
    if kind not in SUBDIRS:
        raise ValueError(f"kind must be one of {sorted(SUBDIRS)}, got {kind!r}")
    return Path(root) / part / SUBDIRS[kind] / f"{frame_id}{EXTENSIONS[kind]}"


def read_velodyne(path) -> np.ndarray:
    """Read a velodyne scan: (N, 4) float32 ``[x, y, z, reflectance]``, velodyne frame
    [m], reflectance in [0, 1].

    Every command reads scans through here, so all treat a bad scan alike: an error.

    Raises
    ------
    ValueError
        naming the file when its size is not a multiple of 16 bytes (4 float32 a point),
        when it is empty (a lidar scan always holds points: an empty file is a failed
        write), or when a point holds NaN or inf (a corrupt file; KITTI scans never do).
    """
    path = Path(path)
    check_velodyne_size(path)
    pts = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise ValueError(f"{path}: {int(bad.sum())} of {len(pts)} points hold NaN or inf "
                         f"(first at point {int(np.argmax(bad))}); the scan is corrupt, "
                         f"regenerate or remove the frame")
    return pts


def check_velodyne_size(path) -> int:
    """The number of points of a velodyne file, from its size alone (a cheap check of
    every frame before a long run); ValueError naming the file when it is empty or not
    a multiple of 16 bytes."""
    path = Path(path)
    size = path.stat().st_size
    if size % 16:
        raise ValueError(f"{path}: velodyne file of {size} bytes is not a multiple of 16 "
                         f"(4 float32 per point); truncated or not a KITTI scan")
    if size == 0:
        raise ValueError(f"{path}: empty velodyne file (0 points); a scan always holds "
                         f"points, so the file is a failed write: regenerate or remove it")
    return size // 16


def write_velodyne(path, points) -> None:
    """Write (N, 4) ``[x, y, z, reflectance]`` as little-endian float32 (lossless for
    float32 input)."""
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"points must have shape (N, 4), got {arr.shape}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.ascontiguousarray(arr, dtype="<f4").tofile(path)


def filter_finite_points(points, name: str = "points") -> np.ndarray:
    """Drop rows holding NaN or inf, logging how many were dropped."""
    arr = np.asarray(points)
    good = np.isfinite(arr).all(axis=1)
    if not good.all():
        log.warning("%s: dropped %d of %d points with NaN/inf values", name,
                    int((~good).sum()), len(arr))
        arr = arr[good]
    return arr


def read_imageset(root, name: str) -> list[str]:
    """Frame ids listed in ``ROOT/ImageSets/NAME.txt`` (blank lines skipped)."""
    path = Path(root) / "ImageSets" / f"{name}.txt"
    if not path.is_file():
        raise FileNotFoundError(f"image set {name!r} not found: {path}")
    ids = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    for lineno, i in enumerate(ids, start=1):
        if any(c.isspace() for c in i):
            raise ValueError(f"{path}:{lineno}: a frame id has no spaces, got {i!r}")
    return ids


def write_imageset(root, name: str, ids) -> None:
    """Write ``ROOT/ImageSets/NAME.txt``, one id per line."""
    ids = [str(i) for i in ids]
    for i in ids:
        if not i or any(c.isspace() for c in i):
            raise ValueError(f"ids must be non-empty words, got {i!r}")
    path = Path(root) / "ImageSets" / f"{name}.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{i}\n" for i in ids))

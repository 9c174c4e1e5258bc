"""A dataset over a KITTI-layout root (the real benchmark or ``uncertain-objects synth``
output): frames of lidar points, labels and calibration."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detector.kitti import (
    Calib,
    Object3D,
    filter_finite_points,
    frame_path,
    objects_to_velo_boxes,
    read_calib,
    read_imageset,
    read_labels,
    read_velodyne,
)

__all__ = ["KittiFrame", "KittiDataset"]


@dataclass(frozen=True, eq=False)
class KittiFrame:
    """One frame.

    Parameters
    ----------
    frame_id : e.g. '000123'.
    points : (N, 4) float32 ``[x, y, z, reflectance]``, velodyne frame [m]; rows with
        NaN/inf are dropped (with a log line).
    objects : labels, DontCare included; an empty list where the split has no labels.
    calib : the frame's calibration.
    """

    frame_id: str
    points: np.ndarray
    objects: list[Object3D]
    calib: Calib

    def velo_boxes(self, types=None) -> tuple[np.ndarray, list[str]]:
        """Labelled boxes (N, 7) ``[x, y, z, l, w, h, yaw]`` in the velodyne frame and
        their class names; DontCare regions left out, and only ``types`` (an iterable
        of class names) when given."""
        wanted = None if types is None else set(types)
        objs = [o for o in self.objects if o.type != "DontCare"
                and (wanted is None or o.type in wanted)]
        return objects_to_velo_boxes(objs, self.calib), [o.type for o in objs]


class KittiDataset:
    """Frames of ``ROOT/ImageSets/SPLIT.txt``, read from ``ROOT/training``.

    Parameters
    ----------
    root : dataset root holding ``ImageSets/`` and ``training/`` (and possibly
        ``testing/``).
    split : image set name ('train', 'val', 'test', ...).
    part : 'training' or 'testing'; None (default) picks 'testing' for the 'test' split
        when ``ROOT/testing/velodyne`` exists, else 'training'.

    Missing label files are allowed (test splits carry none): such frames have
    ``objects == []`` and :attr:`has_labels` is False for them. A missing root, image
    set, velodyne or calib file is a ``FileNotFoundError`` naming the path.

    Examples
    --------
    >>> ds = KittiDataset("/path/to/kitti", "val")  # doctest: +SKIP
    >>> frame = ds[0]; frame.points.shape  # doctest: +SKIP
    (120268, 4)
    """

    def __init__(self, root, split: str = "train", part: str | None = None) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"KITTI root not found: {self.root}")
        self.split = split
        self.ids: list[str] = read_imageset(self.root, split)
        if part is None:
            part = ("testing" if split == "test" and (self.root / "testing" / "velodyne").is_dir()
                    else "training")
        if part not in ("training", "testing"):
            raise ValueError(f"part must be 'training' or 'testing', got {part!r}")
        self.part = part
        vdir = self.root / part / "velodyne"
        if not vdir.is_dir():
            raise FileNotFoundError(f"velodyne folder not found: {vdir}")

    def __len__(self) -> int:
        return len(self.ids)

    def __repr__(self) -> str:
        return f"KittiDataset({str(self.root)!r}, split={self.split!r}, {len(self)} frames)"

    def path(self, kind: str, index_or_id) -> Path:
        """File of one frame: kind 'velodyne', 'label' or 'calib'."""
        fid = self.ids[index_or_id] if isinstance(index_or_id, (int, np.integer)) else index_or_id
        return frame_path(self.root, kind, fid, self.part)

    def has_labels(self, index: int) -> bool:
        return self.path("label", index).is_file()

    def __getitem__(self, index: int) -> KittiFrame:
        if not isinstance(index, (int, np.integer)):
            raise TypeError(f"index must be an integer, got {type(index).__name__}")
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} frames")
        fid = self.ids[index]
        vpath, cpath, lpath = (self.path(k, fid) for k in ("velodyne", "calib", "label"))
        for p in (vpath, cpath):
            if not p.is_file():
                raise FileNotFoundError(f"frame {fid} of split {self.split!r}: missing {p}")
        points = filter_finite_points(read_velodyne(vpath), name=str(vpath))
        objects = read_labels(lpath) if lpath.is_file() else []
        return KittiFrame(frame_id=fid, points=points, objects=objects, calib=read_calib(cpath))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

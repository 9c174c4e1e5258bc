"""KITTI object labels: the ``label_2/ID.txt`` format (15 fields, a 16th score in
predictions)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Object3D", "read_labels", "write_labels", "format_label_line"]


def _vec(name: str, value, n: int) -> np.ndarray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"Object3D.{name} must have {n} values, got shape "
                         f"{np.shape(value)}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Object3D:
    """One KITTI object label (rectified camera frame of the left colour camera).

    Parameters
    ----------
    type : class name: 'Car', 'Van', 'Truck', 'Pedestrian', 'Person_sitting', 'Cyclist',
        'Tram', 'Misc' or 'DontCare'.
    truncated : share of the object outside the image, in [0, 1] (-1 for DontCare).
    occluded : 0 fully visible, 1 partly occluded, 2 largely occluded, 3 unknown.
    alpha : observation angle [rad], in [-pi, pi].
    bbox : (4,) 2-D box in P2's image, [left, top, right, bottom] [px].
    dimensions : (3,) [height, width, length] [m].
    location : (3,) bottom centre [x, y, z] in the rectified camera frame [m].
    rotation_y : rotation about the camera's y axis (pointing down) [rad], in [-pi, pi].
    score : detection confidence (the 16th field of a prediction); None for labels.

    Arrays are stored as read-only float64 copies. Equality is identity; compare
    fields with ``np.array_equal``.
    """

    type: str
    truncated: float
    occluded: int
    alpha: float
    bbox: np.ndarray
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: float
    score: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.type, str) or not self.type or any(c.isspace() for c in self.type):
            raise ValueError(f"Object3D.type must be a non-empty word, got {self.type!r}")
        object.__setattr__(self, "truncated", float(self.truncated))
        occ = self.occluded
        if isinstance(occ, float) and occ.is_integer():
            occ = int(occ)
        if not isinstance(occ, (int, np.integer)):
            raise ValueError(f"Object3D.occluded must be an integer, got {self.occluded!r}")
        object.__setattr__(self, "occluded", int(occ))
        object.__setattr__(self, "alpha", float(self.alpha))
        object.__setattr__(self, "rotation_y", float(self.rotation_y))
        object.__setattr__(self, "bbox", _vec("bbox", self.bbox, 4))
        object.__setattr__(self, "dimensions", _vec("dimensions", self.dimensions, 3))
        object.__setattr__(self, "location", _vec("location", self.location, 3))
        if self.score is not None:
            object.__setattr__(self, "score", float(self.score))
        scalars = [self.truncated, self.alpha, self.rotation_y]
        if self.score is not None:
            scalars.append(self.score)
        for name, v in zip(("truncated", "alpha", "rotation_y", "score"), scalars):
            if not math.isfinite(v):
                raise ValueError(f"Object3D.{name} must be finite, got {v!r}")
        for name in ("bbox", "dimensions", "location"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"Object3D.{name} must be finite, got "
                                 f"{getattr(self, name).tolist()}")
        # KITTI marks DontCare regions with sizes -1; a real object has a real size
        if self.type != "DontCare" and not np.all(self.dimensions > 0):
            raise ValueError(f"Object3D.dimensions (height, width, length) of a {self.type} "
                             f"must be > 0 [m], got {self.dimensions.tolist()}")

    @property
    def height(self) -> float:
        """Height of the 2-D box [px] (the benchmark's difficulty criterion)."""
        return float(self.bbox[3] - self.bbox[1])


def _parse_line(path: Path, lineno: int, line: str) -> Object3D:
    parts = line.split()
    if len(parts) not in (15, 16):
        raise ValueError(f"{path}:{lineno}: a label line needs 15 fields (16 with a score), "
                         f"got {len(parts)}: {line.strip()!r}")
    try:
        v = [float(p) for p in parts[1:]]
    except ValueError:
        raise ValueError(f"{path}:{lineno}: non-numeric field in {line.strip()!r}") from None
    try:
        return Object3D(type=parts[0], truncated=v[0], occluded=int(v[1]), alpha=v[2],
                        bbox=v[3:7], dimensions=v[7:10], location=v[10:13], rotation_y=v[13],
                        score=v[14] if len(v) == 15 else None)
    except ValueError as exc:
        raise ValueError(f"{path}:{lineno}: {exc}") from None


def read_labels(path) -> list[Object3D]:
    """Read a KITTI label (or prediction) file; DontCare regions are kept.

    Raises
    ------
    ValueError
        naming file and line for a line with the wrong number of fields, a
        non-numeric or non-finite value, or an object (not DontCare) whose size is not
        > 0.
    """
    path = Path(path)
    with open(path) as fh:
        return [_parse_line(path, i, line) for i, line in enumerate(fh, start=1) if line.strip()]


def _num(x: float, precision: int | None) -> str:
    if precision is None:
        return repr(float(x))  # shortest string that reads back to the same float
    return f"{float(x):.{precision}f}"


def format_label_line(obj: Object3D, precision: int | None = None) -> str:
    """One label line. ``precision=None`` writes the shortest exact representation
    (lossless); an int writes that many decimals (KITTI's own files use 2)."""
    head = [obj.type, _num(obj.truncated, precision), str(obj.occluded)]
    nums = [obj.alpha, *obj.bbox, *obj.dimensions, *obj.location, obj.rotation_y]
    if obj.score is not None:
        nums.append(obj.score)
    return " ".join(head + [_num(x, precision) for x in nums])


def write_labels(path, objects, precision: int | None = None) -> None:
    """Write objects as a KITTI label file (the score as 16th field when not None).

    Parameters
    ----------
    path : file to write.
    objects : iterable of Object3D.
    precision : decimals per number; None (default) writes lossless shortest reprs, so
        ``read_labels(write_labels(objs))`` gives back the same values exactly.
    """
    objects = list(objects)
    for i, o in enumerate(objects):
        if not isinstance(o, Object3D):
            raise ValueError(f"objects[{i}] must be an Object3D, got {type(o).__name__}")
    text = "".join(format_label_line(o, precision) + "\n" for o in objects)
    Path(path).write_text(text)

"""KITTI calibration: the ``calib/ID.txt`` file and the frame transforms it defines.

Frames (KITTI conventions):

- velodyne (sensor) frame: x forward, y left, z up [m];
- reference camera frame: x right, y down, z forward [m], reached by ``Tr_velo_to_cam``;
- rectified camera frame ("rect"): the reference frame turned by ``R0_rect``; label
  locations live here;
- image of the left colour camera: pixels ``(u, v)`` through the 3x4 projection ``P2``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

__all__ = ["Calib", "read_calib", "write_calib"]

# Matrix name -> shape; the order is the order of a KITTI object calib file.
_SHAPES = {
    "P0": (3, 4), "P1": (3, 4), "P2": (3, 4), "P3": (3, 4),
    "R0_rect": (3, 3), "Tr_velo_to_cam": (3, 4), "Tr_imu_to_velo": (3, 4),
}
# Names used by other KITTI releases (tracking, raw) for the same matrices.
_ALIASES = {"R_rect": "R0_rect", "Tr_velo_cam": "Tr_velo_to_cam", "Tr_imu_velo": "Tr_imu_to_velo"}


def _homogeneous(m: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[: m.shape[0], : m.shape[1]] = m
    return out


def _as_points(name: str, pts) -> np.ndarray:
    arr = np.asarray(pts, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class Calib:
    """One frame's KITTI calibration.

    Parameters
    ----------
    P0, P1, P2, P3 : (3, 4) projection matrices of the four cameras (rectified frame to
        pixels); ``P2`` is the left colour camera that labels refer to.
    R0_rect : (3, 3) rectifying rotation, reference camera frame -> rectified frame.
    Tr_velo_to_cam : (3, 4) rigid transform, velodyne frame -> reference camera frame [m].
    Tr_imu_to_velo : (3, 4) rigid transform, IMU frame -> velodyne frame [m].

    Matrices are stored as read-only float64 copies. Equality is identity; compare
    fields with ``np.array_equal``.

    Examples
    --------
    >>> c = Calib.kitti_default()
    >>> c.rect_to_velo(c.velo_to_rect([[10.0, 1.0, -1.0]])).round(6)
    array([[10.,  1., -1.]])
    """

    P0: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    R0_rect: np.ndarray
    Tr_velo_to_cam: np.ndarray
    Tr_imu_to_velo: np.ndarray

    def __post_init__(self) -> None:
        for f in fields(self):
            value = np.array(getattr(self, f.name), dtype=np.float64)
            if value.shape != _SHAPES[f.name]:
                raise ValueError(f"Calib.{f.name} must have shape {_SHAPES[f.name]}, "
                                 f"got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"Calib.{f.name} must be finite, got {value.tolist()}")
            value.setflags(write=False)
            object.__setattr__(self, f.name, value)
        velo_to_rect = _homogeneous(self.R0_rect) @ _homogeneous(self.Tr_velo_to_cam)
        if abs(np.linalg.det(velo_to_rect)) < 1e-9:
            raise ValueError("Calib: R0_rect @ Tr_velo_to_cam is singular")
        object.__setattr__(self, "_velo_to_rect", velo_to_rect)
        object.__setattr__(self, "_rect_to_velo", np.linalg.inv(velo_to_rect))

    @classmethod
    def kitti_default(cls) -> Calib:
        """The calibration of KITTI object frame 000000 (drive of 2011-09-26).

        The synthetic generator writes it into every frame, so synthetic data sees the
        camera geometry of the real benchmark.
        """
        return cls(**{k: np.array(v, dtype=np.float64).reshape(_SHAPES[k])
                      for k, v in _KITTI_000000.items()})

    def velo_to_rect(self, pts) -> np.ndarray:
        """Points (N, 3) velodyne frame [m] -> (N, 3) rectified camera frame [m]."""
        p = _as_points("pts", pts)
        m = self._velo_to_rect
        return p @ m[:3, :3].T + m[:3, 3]

    def rect_to_velo(self, pts) -> np.ndarray:
        """Points (N, 3) rectified camera frame [m] -> (N, 3) velodyne frame [m]."""
        p = _as_points("pts", pts)
        m = self._rect_to_velo
        return p @ m[:3, :3].T + m[:3, 3]

    def rect_to_image(self, pts) -> np.ndarray:
        """Points (N, 3) rectified camera frame [m] -> (N, 2) pixels ``(u, v)`` in P2.

        Points at or behind the image plane (depth <= 0) give meaningless pixels; check
        the depth (column 2 of the rectified point) first.
        """
        p = _as_points("pts", pts)
        uvw = p @ self.P2[:, :3].T + self.P2[:, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            return uvw[:, :2] / uvw[:, 2:3]

    def velo_to_image(self, pts) -> np.ndarray:
        """Points (N, 3) velodyne frame [m] -> (N, 2) pixels in P2 (see rect_to_image)."""
        return self.rect_to_image(self.velo_to_rect(pts))


def read_calib(path) -> Calib:
    """Read a KITTI ``calib/ID.txt`` file.

    Raises
    ------
    ValueError
        naming the file (and line) when a line is malformed, a matrix has the wrong
        number of values, or a matrix is missing.
    """
    path = Path(path)
    found: dict[str, np.ndarray] = {}
    with open(path) as fh:
        for lineno, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            key, sep, rest = line.partition(":")
            key = _ALIASES.get(key.strip(), key.strip())
            if not sep:
                raise ValueError(f"{path}:{lineno}: expected 'NAME: values', got {line.strip()!r}")
            if key not in _SHAPES:
                continue  # other matrices (e.g. Tr_cam_to_road) are not used
            try:
                values = np.array([float(v) for v in rest.split()], dtype=np.float64)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: {key} has a non-numeric value: "
                                 f"{rest.strip()!r}") from None
            shape = _SHAPES[key]
            if values.size != shape[0] * shape[1]:
                raise ValueError(f"{path}:{lineno}: {key} needs {shape[0] * shape[1]} values, "
                                 f"got {values.size}")
            found[key] = values.reshape(shape)
    missing = [k for k in _SHAPES if k not in found]
    if missing:
        raise ValueError(f"{path}: calib file lacks matrix {', '.join(missing)}")
    return Calib(**found)


def _fmt(x: float) -> str:
    return f"{float(x):.12e}"


def write_calib(path, calib: Calib) -> None:
    """Write ``calib`` in the KITTI object format (12-digit mantissas, lossless for
    the values KITTI ships; a float64 round-trips to within 1e-12 relative)."""
    if not isinstance(calib, Calib):
        raise ValueError(f"calib must be a Calib, got {type(calib).__name__}")
    lines = [f"{k}: " + " ".join(_fmt(v) for v in getattr(calib, k).ravel()) for k in _SHAPES]
    Path(path).write_text("\n".join(lines) + "\n\n")


_KITTI_000000 = {
    "P0": [7.070493e02, 0.0, 6.040814e02, 0.0, 0.0, 7.070493e02, 1.805066e02, 0.0,
           0.0, 0.0, 1.0, 0.0],
    "P1": [7.070493e02, 0.0, 6.040814e02, -3.797842e02, 0.0, 7.070493e02, 1.805066e02, 0.0,
           0.0, 0.0, 1.0, 0.0],
    "P2": [7.070493e02, 0.0, 6.040814e02, 4.575831e01, 0.0, 7.070493e02, 1.805066e02,
           -3.454157e-01, 0.0, 0.0, 1.0, 4.981016e-03],
    "P3": [7.070493e02, 0.0, 6.040814e02, -3.341081e02, 0.0, 7.070493e02, 1.805066e02,
           2.330660e00, 0.0, 0.0, 1.0, 3.201153e-03],
    "R0_rect": [9.999128e-01, 1.009263e-02, -8.511932e-03, -1.012729e-02, 9.999406e-01,
                -4.037671e-03, 8.470675e-03, 4.123522e-03, 9.999556e-01],
    "Tr_velo_to_cam": [6.927964e-03, -9.999722e-01, -2.757829e-03, -2.457729e-02,
                       -1.162982e-03, 2.749836e-03, -9.999955e-01, -6.127237e-02,
                       9.999753e-01, 6.931141e-03, -1.143899e-03, -3.321029e-01],
    "Tr_imu_to_velo": [9.999976e-01, 7.553071e-04, -2.035826e-03, -8.086759e-01,
                       -7.854027e-04, 9.998898e-01, -1.482298e-02, 3.195559e-01,
                       2.024406e-03, 1.482454e-02, 9.998881e-01, -7.997231e-01],
}

"""Multi-layer top-view grid maps from a lidar scan (the paper's Fig. 3 input).

Array convention: :func:`build_gridmap` returns ``(C, H, W)`` float32 with H along x and
W along y of the velodyne (sensor) frame: row ``i`` covers ``x in [x0 + i c, x0 +
(i + 1) c)`` and column ``j`` covers ``y in [y0 + j c, y0 + (j + 1) c)``, ``c`` the cell
size. Row 0 is the nearest row (x0) and column 0 the rightmost (y0, since y points left).

Layers (``GridSpec.channels``), every one normalised into [0, 1]:

``count``
    detections in the cell: ``min(log1p(n) / log1p(count_max), 1)``.
``min_height``, ``max_height``
    lowest / highest detection above the ground [m], clipped to [0, z_max] and divided
    by z_max; 0 in empty cells (read ``count`` to tell empty from ground level).
``intensity``
    mean reflectance of the cell's detections (KITTI reflectance is in [0, 1]).
``occlusion_height``
    how high the space hidden behind reflections reaches, divided by z_max. Polar-grid
    approximation: the scan is binned by azimuth (``azimuth_bins`` sectors) and by range
    (steps of one cell). Every obstacle point p (height above ground in
    [occluder_min_height, z_max], in a bin with at least occluder_min_points such
    points) stops a ray of slope ``s_p = z_p / r_p`` from the
    sensor origin; behind it the ray would have reached ``z = s r`` at range r. The
    hidden space at range r of a sector reaches ``max s_p * r`` over the sector's
    points nearer than r's bin, taken as a running maximum along range. This assumes
    the space between the ground and the highest stopped ray is hidden too (true for
    objects standing on the ground; an overhanging branch over-states it).
``free_space`` (when ``GridSpec.free_space``)
    rays that passed through the cell before their reflection: per sector and range
    bin, the number of points of that sector farther away (rays per sector), times the
    number of sectors the cell spans at its range (``cell_size / (r dtheta)``, below 1
    far out), i.e. assuming rays spread evenly over neighbouring sectors; then
    normalised like ``count``.

Ground: ``ground="flat"`` puts it at ``z = ground_z`` (KITTI's HDL-64E sits 1.73 m up);
``ground="plane"`` fits ``z = a x + b y + c`` by least squares on the points near
ground_z (two passes, the second on the inliers of the first) and falls back to flat
when too few points support it. Points lower than ``z_min`` below ground or higher
than ``z_max`` above it are left out of the height layers; NaN/inf points are dropped
with a log line; an empty scan gives an all-zero map.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, fields
from enum import Enum
from functools import lru_cache

import numpy as np

__all__ = ["GridSpec", "GroundModel", "build_gridmap", "fit_ground_plane", "to_uint8",
           "from_uint8"]

log = logging.getLogger(__name__)

BASE_CHANNELS = ("count", "min_height", "max_height", "intensity", "occlusion_height")


class GroundModel(str, Enum):
    """How the ground height is found: 'flat' (z = ground_z) or 'plane' (fitted)."""

    FLAT = "flat"
    PLANE = "plane"

    @classmethod
    def parse(cls, value) -> GroundModel:
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"GridSpec.ground must be one of "
                             f"{[m.value for m in cls]}, got {value!r}") from None


def _cells(name: str, lo: float, hi: float, cell: float) -> int:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        raise ValueError(f"GridSpec.{name} must be an increasing finite pair, got ({lo}, {hi})")
    n = (hi - lo) / cell
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ValueError(f"GridSpec.{name} length {hi - lo:g} m is not a multiple of "
                         f"cell_size {cell:g} m")
    return int(round(n))


@dataclass(frozen=True)
class GridSpec:
    """Extent, resolution and layer settings of a grid map (velodyne frame).

    The default is the KITTI front view: 0.16 m cells over x in [0, 51.2) m and
    y in [-25.6, 25.6) m, i.e. 320 x 320 cells. :meth:`surround` gives the 360-degree
    map the highway harness uses. Store :meth:`to_dict` with every model checkpoint.

    Parameters
    ----------
    x_range, y_range : (min, max) [m], half-open; multiples of cell_size long.
    cell_size : cell edge [m].
    ground_z : ground height in the sensor frame [m] (-1.73 for KITTI).
    z_min : lowest height above ground kept in the height layers [m] (negative:
        below ground, e.g. noise or a dip).
    z_max : highest height above ground kept, and the heights' normalisation [m].
    free_space : add the free-space observation count layer.
    ground : 'flat' or 'plane' (see :class:`GroundModel`).
    count_max : detections per cell that saturate the count layers.
    occluder_min_height : lowest point above ground that casts an occlusion shadow [m].
    occluder_min_points : obstacle points a polar bin needs before it casts a shadow
        (so a lone spurious return does not hide a whole sector).
    azimuth_bins : sectors of the polar grid for the occlusion and free-space layers.

    Examples
    --------
    >>> spec = GridSpec()
    >>> spec.shape, spec.channels[:2]
    ((320, 320), ('count', 'min_height'))
    >>> GridSpec.from_dict(spec.to_dict()) == spec
    True
    """

    x_range: tuple[float, float] = (0.0, 51.2)
    y_range: tuple[float, float] = (-25.6, 25.6)
    cell_size: float = 0.16
    ground_z: float = -1.73
    z_min: float = -0.3
    z_max: float = 3.0
    free_space: bool = False
    ground: str = "flat"
    count_max: float = 64.0
    occluder_min_height: float = 0.2
    occluder_min_points: int = 2
    azimuth_bins: int = 720

    def __post_init__(self) -> None:
        for name in ("x_range", "y_range"):
            value = getattr(self, name)
            try:
                pair = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"GridSpec.{name} must be a (min, max) pair, got "
                                 f"{value!r}") from None
            if len(pair) != 2:
                raise ValueError(f"GridSpec.{name} must be a (min, max) pair, got {value!r}")
            object.__setattr__(self, name, pair)
        for name in ("cell_size", "ground_z", "z_min", "z_max", "count_max",
                     "occluder_min_height"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"GridSpec.{name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        if self.cell_size <= 0:
            raise ValueError(f"GridSpec.cell_size must be positive, got {self.cell_size!r}")
        if not self.z_min < self.z_max or self.z_max <= 0:
            raise ValueError(f"GridSpec needs z_min < z_max and z_max > 0, got "
                             f"z_min={self.z_min!r}, z_max={self.z_max!r}")
        if self.count_max < 1:
            raise ValueError(f"GridSpec.count_max must be >= 1, got {self.count_max!r}")
        if (not isinstance(self.occluder_min_points, (int, np.integer))
                or self.occluder_min_points < 1):
            raise ValueError(f"GridSpec.occluder_min_points must be an integer >= 1, got "
                             f"{self.occluder_min_points!r}")
        object.__setattr__(self, "occluder_min_points", int(self.occluder_min_points))
        if not isinstance(self.azimuth_bins, (int, np.integer)) or self.azimuth_bins < 4:
            raise ValueError(f"GridSpec.azimuth_bins must be an integer >= 4, got "
                             f"{self.azimuth_bins!r}")
        object.__setattr__(self, "azimuth_bins", int(self.azimuth_bins))
        object.__setattr__(self, "free_space", bool(self.free_space))
        object.__setattr__(self, "ground", GroundModel.parse(self.ground).value)
        _cells("x_range", *self.x_range, self.cell_size)
        _cells("y_range", *self.y_range, self.cell_size)

    @classmethod
    def surround(cls, **overrides) -> GridSpec:
        """360-degree map: x and y in [-51.2, 51.2) m, 0.16 m cells (640 x 640)."""
        kw = {"x_range": (-51.2, 51.2), "y_range": (-51.2, 51.2)}
        kw.update(overrides)
        return cls(**kw)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W): cells along x, cells along y."""
        return (_cells("x_range", *self.x_range, self.cell_size),
                _cells("y_range", *self.y_range, self.cell_size))

    @property
    def channels(self) -> tuple[str, ...]:
        """Layer names in output order."""
        return BASE_CHANNELS + (("free_space",) if self.free_space else ())

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) [m]."""
        return (*self.x_range, *self.y_range)

    def to_dict(self) -> dict:
        """Plain JSON-ready dict; :meth:`from_dict` inverts it."""
        d = asdict(self)
        d["x_range"], d["y_range"] = list(self.x_range), list(self.y_range)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> GridSpec:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"GridSpec.from_dict: unknown field(s) {unknown}; known: "
                             f"{sorted(known)}")
        return cls(**d)

    def world_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells of points (N, 2) [m]: (rows i along x, columns j along y, inside mask).
        Rows and columns of points outside the map are -1."""
        p = np.asarray(xy, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] < 2:
            raise ValueError(f"xy must have shape (N, 2), got {p.shape}")
        h, w = self.shape
        i = np.floor((p[:, 0] - self.x_range[0]) / self.cell_size)
        j = np.floor((p[:, 1] - self.y_range[0]) / self.cell_size)
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        return (np.where(inside, i, -1).astype(np.int64), np.where(inside, j, -1).astype(np.int64),
                inside)

    def cell_centers(self) -> np.ndarray:
        """(H, W, 2) cell centres ``[x, y]`` [m]."""
        h, w = self.shape
        xs = self.x_range[0] + (np.arange(h) + 0.5) * self.cell_size
        ys = self.y_range[0] + (np.arange(w) + 0.5) * self.cell_size
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)


@lru_cache(maxsize=8)
def _polar_lookup(spec: GridSpec):
    """For every cell centre: its polar bin (sector * n_range + range bin), range, and
    the number of sectors the cell spans; plus the polar grid size."""
    centres = spec.cell_centers().reshape(-1, 2)
    r = np.hypot(centres[:, 0], centres[:, 1])
    n_range = int(np.ceil(r.max() / spec.cell_size)) + 2
    sector = _sector(centres[:, 0], centres[:, 1], spec.azimuth_bins)
    rbin = np.minimum((r / spec.cell_size).astype(np.int64), n_range - 1)
    dtheta = 2 * np.pi / spec.azimuth_bins
    share = spec.cell_size / np.maximum(r, spec.cell_size / 2) / dtheta
    for a in (sector, rbin, r, share):
        a.setflags(write=False)
    return sector * n_range + rbin, r, share, n_range


def _sector(x, y, n: int) -> np.ndarray:
    s = ((np.arctan2(y, x) + np.pi) * (n / (2 * np.pi))).astype(np.int64)
    return np.minimum(s, n - 1)


def fit_ground_plane(points, spec: GridSpec = GridSpec(), band: float = 0.4,
                     inlier: float = 0.15, min_points: int = 200):
    """Least-squares ground plane ``z = a x + b y + c`` on the points within ``band`` [m]
    of ``spec.ground_z`` and inside 30 m, refitted on the first fit's inliers (within
    ``inlier`` [m]). Returns (a, b, c), or None when fewer than ``min_points`` support
    it or the plane tilts more than 10 degrees."""
    p = np.asarray(points, dtype=np.float64)
    near = (np.abs(p[:, 2] - spec.ground_z) < band) & (np.hypot(p[:, 0], p[:, 1]) < 30.0)
    q = p[near, :3]
    coef = None
    for _ in range(2):
        if len(q) < min_points:
            return None
        a = np.c_[q[:, 0], q[:, 1], np.ones(len(q))]
        coef, *_ = np.linalg.lstsq(a, q[:, 2], rcond=None)
        q = q[np.abs(a @ coef - q[:, 2]) < inlier]
    if np.hypot(coef[0], coef[1]) > math.tan(math.radians(10)):
        return None
    return tuple(float(c) for c in coef)


def _ground(points: np.ndarray, spec: GridSpec):
    if spec.ground == GroundModel.PLANE.value:
        coef = fit_ground_plane(points, spec)
        if coef is not None:
            return coef
        log.info("ground plane fit found too little support; using flat ground_z=%g",
                 spec.ground_z)
    return (0.0, 0.0, spec.ground_z)


def build_gridmap(points, spec: GridSpec = GridSpec(), return_ground: bool = False):
    """Multi-layer grid map of a lidar scan.

    Parameters
    ----------
    points : (N, 4) ``[x, y, z, reflectance]`` in the velodyne frame [m] (N, 3 gives an
        all-zero intensity layer).
    spec : extent, resolution and layers.
    return_ground : also return the ground plane (a, b, c) used, z = a x + b y + c.

    Returns
    -------
    (C, H, W) float32, channels ``spec.channels``, layout and normalisation as in the
    module docstring.

    Examples
    --------
    >>> m = build_gridmap(np.array([[10.0, 0.0, -1.0, 0.5]]))
    >>> m.shape, float(m[3, 62, 160])
    ((5, 320, 320), 0.5)
    """
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] not in (3, 4):
        raise ValueError(f"points must have shape (N, 4) or (N, 3), got {p.shape}")
    if not isinstance(spec, GridSpec):
        raise ValueError(f"spec must be a GridSpec, got {type(spec).__name__}")
    p = p.astype(np.float64, copy=False)
    good = np.isfinite(p).all(axis=1)
    if not good.all():
        log.warning("build_gridmap: dropped %d of %d points with NaN/inf values",
                    int((~good).sum()), len(p))
        p = p[good]
    h, w = spec.shape
    out = np.zeros((len(spec.channels), h * w), dtype=np.float32)
    plane = _ground(p, spec) if len(p) else (0.0, 0.0, spec.ground_z)
    if len(p) == 0:
        out = out.reshape(-1, h, w)
        return (out, plane) if return_ground else out
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    height = z - (plane[0] * x + plane[1] * y + plane[2])
    refl = p[:, 3] if p.shape[1] == 4 else np.zeros(len(p))
    c = spec.cell_size
    log_norm = 1.0 / math.log1p(spec.count_max)

    # Cartesian layers
    i = np.floor((x - spec.x_range[0]) / c)
    j = np.floor((y - spec.y_range[0]) / c)
    keep = ((i >= 0) & (i < h) & (j >= 0) & (j < w)
            & (height >= spec.z_min) & (height <= spec.z_max))
    flat = (i[keep] * w + j[keep]).astype(np.int64)
    hk = np.clip(height[keep], 0.0, spec.z_max) / spec.z_max
    n = np.bincount(flat, minlength=h * w)
    occupied = n > 0
    out[0] = np.minimum(np.log1p(n) * log_norm, 1.0)
    lo = np.full(h * w, np.inf)
    np.minimum.at(lo, flat, hk)
    hi = np.zeros(h * w)
    np.maximum.at(hi, flat, hk)
    out[1] = np.where(occupied, lo, 0.0)
    out[2] = hi
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_refl = np.bincount(flat, weights=refl[keep], minlength=h * w) / n
    out[3] = np.where(occupied, np.clip(mean_refl, 0.0, 1.0), 0.0)

    # polar layers
    cell_bin, cell_r, share, n_range = _polar_lookup(spec)
    nb = spec.azimuth_bins * n_range
    r = np.hypot(x, y)
    pbin = _sector(x, y, spec.azimuth_bins) * n_range + np.minimum(
        (r / c).astype(np.int64), n_range - 1)
    occl = (height >= spec.occluder_min_height) & (height <= spec.z_max) & (r > c)
    slope = np.full(nb, -np.inf)
    np.maximum.at(slope, pbin[occl], z[occl] / r[occl])
    if spec.occluder_min_points > 1:
        few = np.bincount(pbin[occl], minlength=nb) < spec.occluder_min_points
        slope[few] = -np.inf
    slope = np.maximum.accumulate(slope.reshape(spec.azimuth_bins, n_range), axis=1)
    before = np.concatenate([np.full((spec.azimuth_bins, 1), -np.inf), slope[:, :-1]], axis=1)
    s = before.reshape(-1)[cell_bin]
    centres = spec.cell_centers().reshape(-1, 2)
    ground_cells = plane[0] * centres[:, 0] + plane[1] * centres[:, 1] + plane[2]
    with np.errstate(invalid="ignore"):
        occ = np.where(np.isfinite(s), s * cell_r - ground_cells, 0.0)
    out[4] = np.clip(occ, 0.0, spec.z_max) / spec.z_max
    if spec.free_space:
        stops = np.bincount(pbin, minlength=nb).reshape(spec.azimuth_bins, n_range)
        beyond = np.cumsum(stops[:, ::-1], axis=1)[:, ::-1]  # points at this bin or farther
        passing = np.concatenate([beyond[:, 1:], np.zeros((spec.azimuth_bins, 1))], axis=1)
        rays = passing.reshape(-1)[cell_bin] * share
        out[5] = np.minimum(np.log1p(rays) * log_norm, 1.0)
    out = out.reshape(-1, h, w)
    return (out, plane) if return_ground else out


def to_uint8(gridmap) -> np.ndarray:
    """Compact cache form: layers in [0, 1] quantised to uint8 (error <= 1/510)."""
    return np.round(np.clip(np.asarray(gridmap, dtype=np.float32), 0, 1) * 255).astype(np.uint8)


def from_uint8(gridmap) -> np.ndarray:
    """Inverse of :func:`to_uint8`: float32 in [0, 1]."""
    return np.asarray(gridmap, dtype=np.float32) / np.float32(255)

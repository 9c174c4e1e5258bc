"""Confidence hulls: convex sets that hold an uncertain object's footprint with
probability at least p.

A set H is a p-confidence hull when ``P(footprint within H) >= p`` under the object's
distribution; then an ego footprint that misses H meets the object with probability at
most ``1 - p``. Methods (see :class:`HullMethod`):

- ``"joint"`` (default): proven coverage for any covariance, nested in p
  (:mod:`uncertain_objects.hull_joint`);
- ``"paper"``: the seed paper's construction, each face bounded separately, so its joint
  coverage falls below p (:mod:`uncertain_objects.hull_paper`);
- ``"sampled"``: the smallest level of the joint family that holds p of sampled
  footprints with confidence 1 - delta (:mod:`uncertain_objects.hull_sampled`).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uncertain_objects._validate import check_finite, check_probability
from uncertain_objects.boxes import UncertainBox, UncertainBoxes
from uncertain_objects.hull_joint import DEFAULT_DIRECTIONS, joint_rings, joint_vertices
from uncertain_objects.support import distinct_vertices, points_in_convex, polygon_area


class HullMethod(str, enum.Enum):
    """Hull construction methods; ``HullMethod.parse("jiont")`` lists the valid ones."""

    JOINT = "joint"
    PAPER = "paper"
    SAMPLED = "sampled"

    @classmethod
    def parse(cls, value) -> HullMethod:
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(repr(m.value) for m in cls)
            raise ValueError(f"method must be one of {valid}, got {value!r}") from None


# Options each method takes, with defaults.
METHOD_OPTIONS = {
    HullMethod.JOINT: {"n_directions": DEFAULT_DIRECTIONS},
    HullMethod.PAPER: {"n_samples": 10_000, "n_rotations": 16, "rng": 0},
    HullMethod.SAMPLED: {"n_samples": 4000, "delta": 0.05, "rng": 0,
                         "n_directions": DEFAULT_DIRECTIONS},
}


@dataclass(frozen=True, eq=False)
class Hull:
    """A convex confidence hull in the sensor frame.

    Parameters
    ----------
    vertices : (K, 2) float [m], counter-clockwise, convex, K >= 3.
    p : float, the level asked for.
    method : str, the construction (a :class:`HullMethod` value).
    level : float, optional: the joint-family level used (the ``sampled`` method's q;
        ``p`` for ``joint``; None for ``paper``).

    Examples
    --------
    >>> h = Hull(np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]]), p=0.9, method="joint")
    >>> h.area, bool(h.contains(np.array([1.0, 0.5])))
    (2.0, True)
    """

    vertices: np.ndarray
    p: float
    method: str
    level: float | None = None

    def __post_init__(self):
        v = check_finite("vertices", np.asarray(self.vertices, dtype=np.float64))
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError(f"vertices must have shape (K, 2) with K >= 3, got {v.shape}")
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        scale = float(np.abs(e).max()) ** 2
        if polygon_area(v) <= 0 or (cross < -1e-9 * scale).any():
            raise ValueError("vertices must form a convex counter-clockwise polygon")
        object.__setattr__(self, "vertices", _read_only(v))
        object.__setattr__(self, "p", check_probability("p", self.p))
        object.__setattr__(self, "method", HullMethod.parse(self.method).value)

    @classmethod
    def _make(cls, vertices: np.ndarray, p: float, method: str, level: float | None) -> Hull:
        """Construct without validation or copy (for fresh vertices built here)."""
        vertices.setflags(write=False)
        h = object.__new__(cls)
        h.__dict__.update(vertices=vertices, p=p, method=method, level=level)
        return h

    @cached_property
    def polygon(self):
        """The hull as a shapely Polygon (built on first use)."""
        import shapely

        return shapely.Polygon(self.vertices)

    @property
    def area(self) -> float:
        """Area [m^2]."""
        return polygon_area(self.vertices)

    def contains(self, corners) -> np.ndarray | bool:
        """Whether points or footprints lie inside (boundary within 1e-9 relative).

        Parameters
        ----------
        corners : (..., 4, 2) footprints (all four corners must be inside; a (4, 2)
            array is one footprint) or (..., 2) points.

        Returns
        -------
        bool array of shape (...), or a bool for one footprint or point.
        """
        c = check_finite("corners", np.asarray(corners, dtype=np.float64))
        if c.ndim == 0 or c.shape[-1] != 2:
            raise ValueError(f"corners must have shape (..., 2) or (..., 4, 2), got {c.shape}")
        inside = points_in_convex(self.vertices, c)
        if c.ndim >= 2 and c.shape[-2] == 4:
            inside = inside.all(axis=-1)
        return inside if np.ndim(inside) else bool(inside)


def _read_only(v: np.ndarray) -> np.ndarray:
    v = np.array(v, dtype=np.float64, copy=True)
    v.setflags(write=False)
    return v


def _as_boxes(boxes) -> UncertainBoxes:
    if isinstance(boxes, UncertainBoxes):
        return boxes
    if isinstance(boxes, UncertainBox):
        return UncertainBoxes.from_list([boxes])
    if isinstance(boxes, Sequence) and all(isinstance(b, UncertainBox) for b in boxes):
        return UncertainBoxes.from_list(boxes)
    raise ValueError(f"boxes must be UncertainBoxes or a sequence of UncertainBox, got "
                     f"{type(boxes).__name__}")


def _options(method: HullMethod, options: dict) -> dict:
    allowed = METHOD_OPTIONS[method]
    for key in options:
        if key not in allowed:
            raise ValueError(f"option {key!r} is not one of method {method.value!r}'s options "
                             f"({', '.join(allowed)})")
    return {**allowed, **options}


def _rings_to_hulls(verts: np.ndarray, p: float, method: str, levels, keep=None) -> list[Hull]:
    """Hulls of fresh rings (N, K, 2), dropping repeated vertices (``keep``: their
    :func:`distinct_vertices` mask, if known). A ring without any is a read-only view of
    ``verts``; the rest are copies."""
    if keep is None:
        keep = distinct_vertices(verts)
    verts.setflags(write=False)
    rows = list(verts)
    for i in np.flatnonzero(~keep.all(axis=1)).tolist():
        rows[i] = verts[i][keep[i]]
        rows[i].setflags(write=False)
    new, cls = object.__new__, Hull
    out = []
    append = out.append
    for v, lev in zip(rows, levels):
        h = new(cls)
        d = h.__dict__
        d["vertices"], d["p"], d["method"], d["level"] = v, p, method, lev
        append(h)
    return out


def confidence_hulls(boxes, p: float = 0.95, method: str = "joint", **options) -> list[Hull]:
    """Confidence hulls for a batch of objects (the vectorised path).

    Parameters
    ----------
    boxes : UncertainBoxes (or a sequence of UncertainBox).
    p : float in (0, 1), the coverage level.
    method : "joint" (default), "paper" or "sampled".
    **options : per method (defaults in ``METHOD_OPTIONS``): joint ``n_directions``
        (64, a multiple of 4); paper ``n_samples`` (10_000), ``n_rotations`` (16),
        ``rng`` (0); sampled ``n_samples`` (4000), ``delta`` (0.05), ``rng`` (0),
        ``n_directions``. With the default fixed seed, sampled and paper hulls are
        reproducible and the sampled ones nest in p.

    Returns
    -------
    list of Hull, one per box, sensor frame.

    Examples
    --------
    >>> b = UncertainBox.from_pose(10.0, 2.0, 0.1, 4.5, 1.9, 0.3, 0.2, 0.05, 0.2, 0.1)
    >>> h = confidence_hulls([b], 0.95)[0]
    >>> bool(h.contains(b.corners())), h.area > 4.5 * 1.9
    (True, True)
    """
    p = check_probability("p", p)
    m = HullMethod.parse(method)
    opts = _options(m, options)
    bs = _as_boxes(boxes)
    if len(bs) == 0:
        return []
    if m is HullMethod.JOINT:
        verts, keep = joint_rings(bs.mean, bs.cov, p, _n_directions(opts["n_directions"]))
        return _rings_to_hulls(verts, p, m.value, [p] * len(bs), keep)
    if m is HullMethod.PAPER:
        from uncertain_objects.hull_paper import paper_vertices

        rings = paper_vertices(bs.mean, bs.cov, p, n_samples=_positive_int(
            "n_samples", opts["n_samples"]), n_rotations=_positive_int(
            "n_rotations", opts["n_rotations"]), rng=opts["rng"])
        return [Hull._make(v, p, m.value, None) for v in rings]
    from uncertain_objects.hull_sampled import sampled_levels

    k = _n_directions(opts["n_directions"])
    q = sampled_levels(bs.mean, bs.cov, p, n_samples=_positive_int("n_samples", opts[
        "n_samples"]), delta=check_probability("delta", opts["delta"]), rng=opts["rng"],
        n_directions=k)
    verts = joint_vertices(bs.mean, bs.cov, q, k)
    return _rings_to_hulls(verts, p, m.value, q.tolist())


def confidence_hull(box: UncertainBox, p: float = 0.95, method: str = "joint",
                    **options) -> Hull:
    """The confidence hull of one object: the N=1 case of :func:`confidence_hulls`."""
    if not isinstance(box, UncertainBox):
        raise ValueError(f"box must be an UncertainBox, got {type(box).__name__}")
    return confidence_hulls([box], p, method, **options)[0]


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


def _n_directions(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 8 \
            or value % 4:
        raise ValueError(f"n_directions must be a multiple of 4 and >= 8, got {value!r}")
    return int(value)

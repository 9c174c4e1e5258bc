"""Confidence hulls: convex sets that hold an uncertain object's footprint with
probability at least p.

A set H is a p-confidence hull when ``P(footprint within H) >= p`` under the object's
distribution; then an ego footprint that misses H meets the object with probability at
most ``1 - p``. Methods (see :class:`HullMethod` and ``docs/design.md``, hull family):

- ``"joint"`` (default): proven coverage for any covariance, nested in p
  (:mod:`uncertain_objects.hull_joint`);
- ``"paper"``: the seed paper's construction, each face bounded separately, so its joint
  coverage falls below p (:mod:`uncertain_objects.hull_paper`);
- ``"sampled"``: the smallest member of a continuous nested family that holds p of sampled
  footprints, PAC: coverage >= p with confidence 1 - delta over the draw, not proven
  (:mod:`uncertain_objects.hull_sampled`);
- ``"median"``: the median box itself (no coverage claim; the baseline a planner that
  ignores uncertainty uses);
- ``"calibrated"``: joint hulls of a :class:`~uncertain_objects.Calibrator`'s scaled
  covariances at its conformal level per class and distance bin (distance from the
  sensor origin the boxes carry).
"""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import check_probability
from uncertain_objects.boxes import UncertainBox, as_batch
from uncertain_objects.hull_joint import DEFAULT_DIRECTIONS, area_split, joint_rings
from uncertain_objects.hull_paper import paper_vertices
from uncertain_objects.hull_polygon import Hull, HullMethod
from uncertain_objects.hull_sampled import sampled_rings
from uncertain_objects.hulls_batch import Hulls

__all__ = ["METHOD_OPTIONS", "Hull", "HullMethod", "Hulls", "confidence_hull",
           "confidence_hulls"]

# Options each method takes, with defaults.
METHOD_OPTIONS = {
    HullMethod.JOINT: {"n_directions": DEFAULT_DIRECTIONS, "split": "equal"},
    HullMethod.PAPER: {"n_samples": 10_000, "n_rotations": 16, "rng": 0},
    HullMethod.SAMPLED: {"n_samples": None, "delta": 0.05, "rng": 0,
                         "n_directions": DEFAULT_DIRECTIONS},
    HullMethod.MEDIAN: {},
    HullMethod.CALIBRATED: {"calibrator": None, "n_directions": DEFAULT_DIRECTIONS},
}


def _options(method: HullMethod, options: dict) -> dict:
    allowed = METHOD_OPTIONS[method]
    for key in options:
        if key not in allowed:
            raise ValueError(f"option {key!r} is not one of method {method.value!r}'s options "
                             f"({', '.join(allowed) or 'none'})")
    return {**allowed, **options}


def confidence_hulls(boxes, p: float = 0.95, method: str = "joint", **options) -> Hulls:
    """Confidence hulls for a batch of objects (the vectorised path).

    Parameters
    ----------
    boxes : UncertainBoxes (or a sequence of UncertainBox).
    p : float in (0, 1), the coverage level.
    method : "joint" (default), "paper", "sampled", "median" or "calibrated".
    **options : per method (defaults in ``METHOD_OPTIONS``): joint ``n_directions``
        (64, a multiple of 4), ``split`` ("equal": ``p^(1/g)`` per group; "area": the
        split of p across the groups with the least area per object,
        ``hull_joint.area_split``, proven alike but not nested in p); paper
        ``n_samples`` (10_000), ``n_rotations`` (16),
        ``rng`` (0); sampled ``n_samples`` (None: enough for coverage in [p, p + 0.02],
        ``hull_sampled.sample_count``), ``delta`` (0.05), ``rng`` (0),
        ``n_directions``; calibrated ``calibrator`` (required: a
        :class:`~uncertain_objects.Calibrator`), ``n_directions``. With the default
        fixed seed, sampled and paper hulls are reproducible and, at a fixed
        ``n_samples``, the sampled ones nest in p.

    Returns
    -------
    Hulls, one hull per box in the boxes' frame (a Sequence of Hull; ``.boxes`` holds
    the boxes they were built from: the calibrator's scaled boxes for ``calibrated``).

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
    bs, _ = as_batch(boxes)
    if len(bs) == 0:
        return Hulls.empty(p, m.value, bs)
    n = len(bs)
    if m is HullMethod.JOINT:
        k = _n_directions(opts["n_directions"])
        if opts["split"] not in ("equal", "area"):
            raise ValueError(f"split must be 'equal' or 'area', got {opts['split']!r}")
        weights = area_split(bs.mean, bs.cov, p, k) if opts["split"] == "area" else None
        verts, keep = joint_rings(bs.mean, bs.cov, p, k, weights=weights)
        return Hulls.from_rings(verts, p, m.value, np.full(n, p), bs, keep)
    if m is HullMethod.MEDIAN:
        return Hulls.from_rings(list(bs.corners()), p, m.value, None, bs)
    if m is HullMethod.PAPER:
        rings = paper_vertices(bs.mean, bs.cov, p, n_samples=_positive_int(
            "n_samples", opts["n_samples"]), n_rotations=_positive_int(
            "n_rotations", opts["n_rotations"]), rng=opts["rng"])
        return Hulls.from_rings(rings, p, m.value, None, bs)
    k = _n_directions(opts["n_directions"])
    if m is HullMethod.CALIBRATED:
        cal = opts["calibrator"]
        if cal is None or not hasattr(cal, "levels") or not hasattr(cal, "apply"):
            raise ValueError("method 'calibrated' needs calibrator=Calibrator (the fitted "
                             f"variance scales and levels), got {cal!r}")
        scaled = cal.apply(bs)
        q = np.asarray(cal.levels(scaled, p), dtype=np.float64)
        verts = np.empty((n, k, 2))
        keep = np.empty((n, k), dtype=bool)
        for level in np.unique(q):
            idx = np.flatnonzero(q == level)
            verts[idx], keep[idx] = joint_rings(scaled.mean[idx], scaled.cov[idx],
                                                float(level), k)
        return Hulls.from_rings(verts, p, m.value, q, scaled, keep)
    n_samples = opts["n_samples"]
    verts, q = sampled_rings(bs.mean, bs.cov, p, n_samples=None if n_samples is None else
                             _positive_int("n_samples", n_samples),
                             delta=check_probability("delta", opts["delta"]), rng=opts["rng"],
                             n_directions=k)
    return Hulls.from_rings(verts, p, m.value, q, bs)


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

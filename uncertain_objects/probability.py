"""Collision probabilities: Monte Carlo estimates with intervals, and proven upper bounds.

Under an uncertain object's model (a Gaussian over ``[x, y, log l, log w, sin 2phi,
cos 2phi]``, sensor frame), the probability that an ego footprint E meets the object's
footprint is

- estimated by :func:`collision_probability`, sampling footprints and testing them all
  against E at once (separating axes in numpy), with a Clopper-Pearson interval;
- bounded from above by :func:`collision_probability_bound`: if the joint p-confidence
  hull misses E, then P(E meets the object) <= 1 - p, so the equal split's bound is
  1 - p_lo for the highest level p_lo found (by bisection over the nested joint family)
  whose hull misses E. Hulls are tested against the ego on their own half-planes
  (normals from the direction grid, never from vertex differences, so round-off-length
  edges cannot pose as separating axes) with a relative margin of 1e-12; a hull beyond
  float range meets every ego. By default (``split="best"``) the bound is then
  tightened per pair by :mod:`uncertain_objects.bound_split`: the split of the level
  across the groups and the position set chosen for this ego (any choice fixed by the
  ego and the object's parameters gives a bound, so the least of them is one), never
  above the equal split's. The bound holds exactly as far as the sets' proven
  probabilities do;
- summed over a plan by :func:`risk_bound` (union bound over objects and time steps),
  and over several plans at once by :func:`risk_bounds`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from uncertain_objects._validate import as_rng
from uncertain_objects.bound_split import split_bounds
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, as_batch, box_corners
from uncertain_objects.geometry import (
    as_polygon,
    as_polygons,
    halfplane_separation,
    intersects_many,
    max_separation_many,
    swept_polygon,
)
from uncertain_objects.hull_joint import joint_halfplanes
from uncertain_objects.hulls_batch import Hulls
from uncertain_objects.polygons import convex_hulls
from uncertain_objects.sampling import sample_footprints
from uncertain_objects.stats import clopper_pearson

#: Smallest level tried by the bound's bisection: a hull at this level that still meets
#: the ego gives the bound 1.
P_MIN = 1e-6
#: Largest level tried: an ego missing even this hull gets the bound 1 - P_MAX.
P_MAX = 1.0 - 1e-12
#: Levels evaluated per pair in each round of the bound's search.
LEVELS_PER_ROUND = 8
# Samples per chunk in collision_probability (bounds memory at ~50 MB).
_CHUNK = 50_000


class CollisionProbability(NamedTuple):
    """A Monte Carlo collision probability.

    Attributes
    ----------
    estimate : float
        Fraction of sampled footprints meeting the ego footprint.
    low, high : float
        Clopper-Pearson interval at the requested confidence (95% by default).
    n : int
        Number of samples.
    """

    estimate: float
    low: float
    high: float
    n: int


def _check_box(box: object, name: str = "box") -> UncertainBox:
    if not isinstance(box, UncertainBox):
        raise ValueError(f"{name} must be an UncertainBox, got {type(box).__name__}")
    return box


def collision_probability(ego: object, box: UncertainBox, n_samples: int = 100_000,
                          rng: np.random.Generator | int | None = None,
                          confidence: float = 0.95) -> CollisionProbability:
    """Monte Carlo probability that the ego footprint meets the object's footprint.

    Parameters
    ----------
    ego : Hull, shapely.Polygon or array_like, shape (K, 2)
        Convex ego footprint [m], sensor frame.
    box : UncertainBox
        The uncertain object.
    n_samples : int
        Number of footprints drawn from the object's distribution.
    rng : numpy Generator, int seed or None
    confidence : float
        Level of the two-sided Clopper-Pearson interval.

    Returns
    -------
    CollisionProbability
        (estimate, low, high, n). Touching counts as meeting.

    Examples
    --------
    >>> b = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[1, 1, 0, 0, 0, 0])
    >>> r = collision_probability([[5, -1], [7, -1], [7, 1], [5, 1]], b, 10_000, rng=0)
    >>> r.low <= r.estimate <= r.high
    True
    """
    poly = as_polygon(ego, "ego")
    box = _check_box(box)
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or (
        n_samples < 1
    ):
        raise ValueError(f"n_samples must be a positive int, got {n_samples!r}")
    rng = as_rng(rng)
    hits = 0
    left = int(n_samples)
    while left > 0:
        m = min(left, _CHUNK)
        hits += int(intersects_many(poly, sample_footprints(box, m, rng)).sum())
        left -= m
    low, high = clopper_pearson(hits, n_samples, confidence)
    return CollisionProbability(hits / n_samples, low, high, int(n_samples))


def _pad(polys: list[np.ndarray]) -> np.ndarray:
    """Stack polygons (K_i, 2) into (B, K, 2), repeating each one's last vertex."""
    k = max(len(q) for q in polys)
    out = np.empty((len(polys), k, 2))
    for i, q in enumerate(polys):
        out[i, : len(q)] = q
        out[i, len(q):] = q[-1]
    return out


def _as_batch(boxes: object, name: str) -> UncertainBoxes:
    if isinstance(boxes, Hulls):  # hulls carry the boxes they were built from
        if boxes.boxes is None:
            raise ValueError(f"{name} is Hulls without their boxes (method {boxes.method!r})")
        boxes = boxes.boxes
    if not isinstance(boxes, (UncertainBoxes, UncertainBox, list, tuple)):
        try:  # any other sequence of boxes
            boxes = list(boxes)
        except TypeError:
            pass  # as_batch names the type
    return as_batch(boxes, name)[0]


def _bounds(egos: np.ndarray, mean: np.ndarray, cov: np.ndarray, rtol: float,
            cap: float | None = None, weights: np.ndarray | None = None,
            cap_ones: float | None = None) -> np.ndarray:
    """Bounds (B,) for padded CCW ego polygons (B, K, 2) against boxes (B, 6), (B, 6, 6).

    Search on u = log(1 - p): after the end levels P_MIN and P_MAX, each round evaluates
    the joint hulls of every open pair at LEVELS_PER_ROUND levels inside its bracket in
    one vectorised call, keeping the highest level whose hull misses the ego and the
    next one above it, which meets it.

    With ``cap``, the search stops as soon as the sum of the bounds is known to reach
    it (each open pair's final bound is at least exp of its bracket's high end); the
    open pairs are then left at their current, valid but looser, bound. ``weights``
    (B, 3): each pair's split of the level across the groups (``hull_joint.group_shares``;
    any split gives a valid bound, so the least over splits is one too). ``cap_ones``:
    the search stops after its end levels where the pairs already at 1 (a bound that no
    later step lowers) sum to it; the rest are then left at 1.
    """
    n = len(mean)
    out = np.ones(n)
    if n == 0:
        return out
    # A clear positive gap on some axis, well above round-off: verified apart.
    ego_scale = 1.0 + np.abs(egos).max(axis=(1, 2))
    with np.errstate(over="ignore", invalid="ignore"):
        median = box_corners(mean[:, 0], mean[:, 1], 0.5 * np.arctan2(mean[:, 4], mean[:, 5]),
                             np.exp(mean[:, 2]), np.exp(mean[:, 3]))
        size = np.abs(median).max(axis=(1, 2))
        # the median box itself misses (an extent beyond float range never does)
        open_ = np.isfinite(size) & (
            max_separation_many(egos, median) > 1e-12 * np.maximum(ego_scale, size))

    def misses(idx: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Whether the joint hulls at levels 1 - exp(u) miss the egos, tested on the
        hulls' own half-planes (grid normals, never normals of vertex differences) and
        the egos' edges; a hull beyond float range meets every ego."""
        rows = np.repeat(idx, u.shape[1])
        normals, offsets, verts = joint_halfplanes(
            mean[rows], cov[rows], -np.expm1(u.ravel()),
            weights=None if weights is None else weights[rows])
        with np.errstate(invalid="ignore", over="ignore"):
            scale = np.maximum(ego_scale[rows], np.abs(verts).max(axis=(1, 2)))
            gap = halfplane_separation(egos[rows], normals, offsets, verts)
            return (gap > 1e-12 * scale).reshape(u.shape)

    u_lo = np.full(n, np.log1p(-P_MIN))  # highest u (lowest p) known to miss
    u_hi = np.full(n, np.log1p(-P_MAX))  # lowest u (highest p) known to meet
    # Round 0: the end levels. Far objects (missing even the P_MAX hull) stop here.
    idx = np.flatnonzero(open_)
    if len(idx):
        ends = misses(idx, np.column_stack([u_lo[idx], u_hi[idx]]))
        out[idx[ends[:, 1]]] = 1.0 - P_MAX
        open_[idx[ends[:, 1] | ~ends[:, 0]]] = False  # ~ends[:, 0]: bound 1
    if cap_ones is not None and (out[~open_] >= 1.0).sum() >= cap_ones:
        return out
    t = np.linspace(0.0, 1.0, LEVELS_PER_ROUND + 2)[1:-1]
    while open_.any():
        idx = np.flatnonzero(open_)
        if cap is not None and out[~open_].sum() + np.exp(u_hi[idx]).sum() >= cap:
            out[idx] = np.exp(u_lo[idx])
            break
        u = u_lo[idx, None] + (u_hi[idx] - u_lo[idx])[:, None] * t[None, :]  # (I, L)
        miss = misses(idx, u)
        # Highest-p level that misses (the bracket's low end is a known miss, its high
        # end a known hit).
        seq_u = np.column_stack([u_lo[idx], u, u_hi[idx]])
        seq_miss = np.column_stack([np.ones(len(idx), bool), miss, np.zeros(len(idx), bool)])
        j = seq_miss.shape[1] - 1 - np.argmax(seq_miss[:, ::-1], axis=1)
        rows = np.arange(len(idx))
        u_lo[idx] = seq_u[rows, j]
        u_hi[idx] = seq_u[rows, j + 1]
        converged = u_lo[idx] - u_hi[idx] <= np.log1p(rtol)
        out[idx[converged]] = np.exp(u_lo[idx[converged]])
        open_[idx[converged]] = False
    return out


SPLITS = ("best", "equal")


def _check_split(split: object) -> str:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return str(split)


def _split_bounds(egos: np.ndarray, mean: np.ndarray, cov: np.ndarray, rtol: float,
                  split: str, cap: float | None = None) -> np.ndarray:
    """The equal split's bounds (:func:`_bounds`) and, with ``split="best"``, the least
    of them and the per-pair bounds of :func:`~uncertain_objects.bound_split.split_bounds`."""
    if split == "equal":
        return _bounds(egos, mean, cov, rtol, cap=cap)
    # the equal split's early stop (its sum known to reach the cap) says nothing of the
    # tightened terms: only the terms of 1, which nothing lowers, may stop the search
    ref = _bounds(egos, mean, cov, rtol, cap_ones=cap)
    if len(ref) == 0 or (cap is not None and (ref >= 1.0).sum() >= cap):
        return ref
    return split_bounds(egos, mean, cov, ref)


def _check_rtol(rtol: object) -> float:
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float)) or not (
        np.isfinite(rtol) and rtol > 0
    ):
        raise ValueError(f"rtol must be a positive number, got {rtol!r}")
    return float(rtol)


def collision_probability_bounds(egos: Sequence, boxes: UncertainBoxes | Sequence,
                                 rtol: float = 0.01, split: str = "best") -> np.ndarray:
    """Row-wise :func:`collision_probability_bound` of paired egos and boxes.

    Parameters
    ----------
    egos : sequence of B convex polygons (Hull, shapely.Polygon or (K, 2) vertices) [m]
    boxes : UncertainBoxes or a sequence of B UncertainBox
    rtol : float
    split : "best" (default) or "equal"

    Returns
    -------
    numpy.ndarray, shape (B,)
    """
    rtol = _check_rtol(rtol)
    split = _check_split(split)
    polys = [as_polygon(e, f"egos[{i}]") for i, e in enumerate(egos)]
    batch = _as_batch(boxes, "boxes")
    if len(polys) != len(batch):
        raise ValueError(f"egos and boxes differ in length: {len(polys)} != {len(batch)}")
    if not polys:
        return np.zeros(0)
    return _split_bounds(_pad(polys), batch.mean, batch.cov, rtol, split)


def collision_probability_bound(ego: object, box: UncertainBox, rtol: float = 0.01,
                                split: str = "best") -> float:
    """Upper bound on the probability that the ego footprint meets the object.

    With ``split="equal"`` the bound is ``1 - p_lo`` where ``p_lo`` is the highest level
    found whose joint confidence hull misses the ego footprint (apart by a positive
    gap). The joint hulls hold the footprint with probability at least p, so the bound
    is never below the true probability under the object's model; they are nested in
    p, so the search (a vectorised bisection over ``log(1 - p)``) finds the best level
    to within rtol. With ``split="best"`` (the default) it is the least of that bound
    and those of :mod:`uncertain_objects.bound_split`, where the level's split across
    the parameter groups and the position set are chosen for this ego (each choice
    proven alike, ``docs/design.md``): never above the equal split's; on the test
    suite's placements a median 4.6 times the Monte Carlo estimate, against 24.5.

    Parameters
    ----------
    ego : Hull, shapely.Polygon or array_like, shape (K, 2)
        Convex ego footprint [m], sensor frame.
    box : UncertainBox
        The uncertain object.
    rtol : float
        The equal split's search stops when its bound is within a factor ``1 + rtol`` of
        the smallest bound the joint family can verify on the search grid.
    split : "best" (default) or "equal"
        "equal": the joint hull's own split (``p^(1/g)`` per group), the bound the
        public hull at ``1 - bound`` verifies; "best": chosen per pair, as above.

    Returns
    -------
    float
        In ``[1 - P_MAX, 1]``: 1 if the ego meets the median box or even the hull at
        level ``P_MIN``; ``1 - P_MAX`` (1e-12) if it misses even the hull at ``P_MAX``.

    Examples
    --------
    >>> b = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[1, 1, 0, 0, 0, 0])
    >>> 0 < collision_probability_bound([[5, -1], [7, -1], [7, 1], [5, 1]], b) < 1
    True
    """
    poly = as_polygon(ego, "ego")
    box = _check_box(box)
    rtol = _check_rtol(rtol)
    split = _check_split(split)
    return float(_split_bounds(poly[None], box.mean[None], box.cov[None], rtol, split)[0])


def _swept_batch(traj: np.ndarray) -> list[np.ndarray] | None:
    """The swept sets of :func:`_trajectory_sets` for footprints (T, K, 2) by batch paths
    (:func:`~uncertain_objects.geometry.as_polygons`, one shapely call for every hull):
    the same vertices, each hull started at its lexicographically smallest vertex as
    :func:`~uncertain_objects.geometry.convex_hull_points` starts it. None when a
    footprint or a hull needs :func:`~uncertain_objects.geometry.as_polygon` (its
    normalisation or its error message)."""
    foot, ok = as_polygons(traj)
    if not ok.all() or len(foot) < 2:
        return None
    verts, counts = convex_hulls(np.concatenate([foot[:-1], foot[1:]], axis=1))
    out: list = [None] * len(verts)
    for k in np.unique(counts):
        rows = np.flatnonzero(counts == k)
        v = verts[rows, :k]
        first = np.lexsort((v[..., 1], v[..., 0]), axis=-1)[:, 0]  # min x, then min y
        idx = (first[:, None] + np.arange(k)[None, :]) % k
        polys, good = as_polygons(np.take_along_axis(v, idx[..., None], axis=1))
        if not good.all():
            return None
        for r, q in zip(rows, polys):
            out[r] = q
    return out + [foot[-1]]


def _trajectory_sets(ego_trajectory: object, swept: bool) -> list[np.ndarray]:
    if isinstance(ego_trajectory, np.ndarray):
        if ego_trajectory.ndim != 3 or ego_trajectory.shape[2] != 2:
            raise ValueError(
                f"ego_trajectory must have shape (T, K, 2), got {ego_trajectory.shape}"
            )
        if swept:
            sets = _swept_batch(ego_trajectory.astype(np.float64, copy=False))
            if sets is not None:
                return sets
    foot = [as_polygon(e, f"ego_trajectory[{t}]") for t, e in enumerate(ego_trajectory)]
    if not foot:
        raise ValueError("ego_trajectory holds no footprints")
    if not swept:
        return foot
    return [swept_polygon(foot[t], foot[t + 1]) for t in range(len(foot) - 1)] + [foot[-1]]


def _risk_terms(ego_trajectory, predictions, swept: bool, rtol: float,
                cap: float | None, split: str = "best") -> list[np.ndarray]:
    rtol = _check_rtol(rtol)
    split = _check_split(split)
    sets = _trajectory_sets(ego_trajectory, swept)
    preds = list(predictions)
    if len(preds) != len(sets):
        raise ValueError(
            f"predictions has {len(preds)} time steps, ego_trajectory {len(sets)}"
        )
    batches = [_as_batch(step, f"predictions[{t}]") for t, step in enumerate(preds)]
    counts = [len(b) for b in batches]
    if sum(counts) == 0:
        return [np.zeros(0) for _ in counts]
    flat = _plan_bounds([sets], batches, rtol, split, cap)
    return np.split(flat, np.cumsum(counts)[:-1])


def _plan_bounds(plans: list[list[np.ndarray]], batches: list[UncertainBoxes], rtol: float,
                 split: str, cap: float | None) -> np.ndarray:
    """Bounds of every plan's step sets against that step's objects, in one search:
    (C * P,), plan-major, P the pairs of one plan (objects in step order)."""
    counts = [len(b) for b in batches]
    egos = _pad([sets[t] for sets in plans for t, n in enumerate(counts) for _ in range(n)])
    mean = np.concatenate([b.mean for b in batches if len(b)])
    cov = np.concatenate([b.cov for b in batches if len(b)])
    c = len(plans)
    if c > 1:
        mean, cov = np.tile(mean, (c, 1)), np.tile(cov, (c, 1, 1))
    return _split_bounds(egos, mean, cov, rtol, split, cap=cap)


def risk_terms(ego_trajectory: Sequence | np.ndarray, predictions: Sequence,
               swept: bool = True, rtol: float = 0.01, split: str = "best") -> list[np.ndarray]:
    """Per time step and object, the collision-probability bound of a plan.

    Parameters and the ego sets checked are those of :func:`risk_bound`; all pairs are
    bounded in one vectorised search.

    Returns
    -------
    list over T of numpy.ndarray, shape (N_t,)
        ``collision_probability_bound`` of step t's ego set against each object.
    """
    return _risk_terms(ego_trajectory, predictions, swept, rtol, cap=None, split=split)


def risk_bounds(ego_trajectories: Sequence, predictions: Sequence, swept: bool = True,
                rtol: float = 0.01, split: str = "best") -> np.ndarray:
    """:func:`risk_bound` of several plans against the same predictions, in one search.

    A planner scoring C candidate trajectories meets the same objects at the same time
    steps in each; bounding all C x (objects x steps) pairs in one vectorised search
    costs far less than C calls. Each entry equals ``risk_bound(ego_trajectories[c],
    predictions, swept, rtol, split)``: every pair's search is its own, and a sum that
    :func:`risk_bound` stops early at 1 is 1 here too.

    Parameters
    ----------
    ego_trajectories : sequence of C plans, each as ``ego_trajectory`` of
        :func:`risk_bound` (T footprints, the same T for all).
    predictions, swept, rtol, split : as in :func:`risk_bound`.

    Returns
    -------
    numpy.ndarray, shape (C,)
        Each plan's ``min(1, sum of its per-object, per-step bounds)``.

    Examples
    --------
    >>> b = UncertainBox([20, 0, np.log(4), np.log(2), 0, 1], var=[0.5, 0.5, 0, 0, 0, 0])
    >>> far = np.array([[[x - 2, -1], [x + 2, -1], [x + 2, 1], [x - 2, 1]] for x in (0.0, 5.0)])
    >>> near = far + [12.0, 0.0]
    >>> r = risk_bounds([far, near], [[b], [b]])
    >>> bool(r[0] < 1e-6), bool(r[1] == 1.0)
    (True, True)
    """
    rtol = _check_rtol(rtol)
    split = _check_split(split)
    plans = list(ego_trajectories)
    if not plans:
        return np.zeros(0)
    sets = [_trajectory_sets(tr, swept) for tr in plans]
    preds = list(predictions)
    for c, s in enumerate(sets):
        if len(s) != len(preds):
            raise ValueError(f"predictions has {len(preds)} time steps, "
                             f"ego_trajectories[{c}] {len(s)}")
    batches = [_as_batch(step, f"predictions[{t}]") for t, step in enumerate(preds)]
    counts = [len(b) for b in batches]
    n_pairs = sum(counts)
    if n_pairs == 0:
        return np.zeros(len(plans))
    flat = _plan_bounds(sets, batches, rtol, split, cap=None)
    return np.minimum(1.0, flat.reshape(len(plans), n_pairs).sum(axis=1))


def risk_bound(ego_trajectory: Sequence | np.ndarray, predictions: Sequence,
               swept: bool = True, rtol: float = 0.01, split: str = "best") -> float:
    """Upper bound on the probability that a plan meets any object at any time step.

    Parameters
    ----------
    ego_trajectory : array_like, shape (T, K, 2), or a sequence of T convex polygons
        Ego footprint at each of the T time samples of the plan [m], sensor frame (for
        a rectangular ego, its four corners; build them with
        ``uncertain_objects.boxes.box_corners(x, y, yaw, length, width)`` from poses).
    predictions : sequence of length T
        The objects predicted for each time sample: ``UncertainBoxes`` or a sequence of
        ``UncertainBox`` (the number of objects may change between steps; a step may be
        empty).
    swept : bool
        If True (the default), step t checks the convex hull of the ego footprints at t
        and t + 1 (the exact area swept by a translation; it holds both poses when the
        ego also turns) against the objects predicted for t, so an ego that moves
        further than its own length per step cannot pass through an object unseen; the
        last step checks its own footprint. The objects' own motion between samples is
        not swept: sample the predictions densely enough that an object moves little
        against its hull per step.
    rtol : float
        Relative precision of each term's bisection (see
        :func:`collision_probability_bound`).
    split : "best" (default) or "equal"
        Each term's split of the level across the parameter groups (see
        :func:`collision_probability_bound`).

    Returns
    -------
    float
        ``min(1, sum over t and objects of the per-object bound)``: by the union bound,
        an upper bound on P(the ego meets some object at some step) under the objects'
        models. Each term is at least 1e-12 (the highest level checked).

    Examples
    --------
    >>> b = UncertainBox([20, 0, np.log(4), np.log(2), 0, 1], var=[0.5, 0.5, 0, 0, 0, 0])
    >>> traj = np.array([[[x - 2, -1], [x + 2, -1], [x + 2, 1], [x - 2, 1]]
    ...                  for x in (0.0, 5.0)])
    >>> risk_bound(traj, [[b], [b]]) < 1e-6
    True
    """
    terms = _risk_terms(ego_trajectory, predictions, swept, rtol, cap=1.0, split=split)
    return float(min(1.0, sum(float(t.sum()) for t in terms)))

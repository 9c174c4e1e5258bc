"""Hulls for the planner: confidence hulls of predicted boxes, swept polygons, FCL checks.

Polygons travel as lists of (K, 2) float64 vertex arrays, counter-clockwise, in the
road frame (DESIGN.md orientation) [m]. The hull methods come from
``uncertain_objects``; ``median`` is the mean box itself. ``calibrated`` is resolved
before planning (:mod:`sim_harness.calibrate`: scaled covariances and a joint hull at
the calibrated level) and never reaches :func:`hull_vertices`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from uncertain_objects.boxes import box_corners


class HullUnavailable(RuntimeError):
    """A hull method this installation cannot build."""


def check_hull_method(method: str, perception: str = "noise") -> None:
    """Refuse, before an episode starts, a hull method that cannot run here."""
    if method == "calibrated" and perception == "oracle":
        raise HullUnavailable(
            "hull 'calibrated' needs uncertain perception (noise or detector), not "
            "'oracle'; use median, paper, joint or sampled")


def mean_box_corners(mean: np.ndarray) -> np.ndarray:
    """Corners (N, 4, 2) of the boxes at the parameter means (N, 6)."""
    mean = np.asarray(mean, dtype=np.float64).reshape(-1, 6)
    yaw = 0.5 * np.arctan2(mean[:, 4], mean[:, 5])
    return box_corners(mean[:, 0], mean[:, 1], yaw, np.exp(mean[:, 2]), np.exp(mean[:, 3]))


def hull_vertices(mean: np.ndarray, cov: np.ndarray, method: str, p: float,
                  rng: np.random.Generator | None = None,
                  n_directions: int = 32, n_samples: int | None = None) -> list[np.ndarray]:
    """Confidence hulls of N uncertain boxes as vertex arrays.

    Parameters
    ----------
    mean : (N, 6), cov : (N, 6, 6), road frame.
    method : ``median`` (the mean box), ``paper``, ``joint`` or ``sampled``.
    p : confidence level. rng : for the sampled and paper methods.
    n_directions : support directions of joint and sampled hulls (circumscribed, so
        fewer directions only add area, never lose coverage).
    n_samples : Monte Carlo samples of the sampled and paper methods (None: the
        library's defaults).
    """
    if method == "calibrated":
        raise HullUnavailable("hull 'calibrated' is resolved to joint hulls at the "
                              "calibrated level before planning (sim_harness.calibrate)")
    mean = np.asarray(mean, dtype=np.float64).reshape(-1, 6)
    cov = np.asarray(cov, dtype=np.float64).reshape(-1, 6, 6)
    if mean.shape[0] == 0:
        return []
    if method == "median":
        return list(mean_box_corners(mean))
    from uncertain_objects import UncertainBoxes, confidence_hulls

    boxes = UncertainBoxes(mean, cov=np.asarray(cov, dtype=np.float64).reshape(-1, 6, 6))
    opts: dict = {}
    if method in ("joint", "sampled"):
        opts["n_directions"] = n_directions
    if method in ("sampled", "paper") and rng is not None:
        opts["rng"] = rng
    if method in ("sampled", "paper") and n_samples is not None:
        opts["n_samples"] = int(n_samples)
    hulls = confidence_hulls(boxes, p, method=method, **opts)
    return [np.asarray(h.vertices, dtype=np.float64) for h in hulls]


def convex_hulls(point_sets: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Convex hull of each point set (P_i, 2), counter-clockwise, vectorised via shapely.

    A degenerate hull (a point or a segment) is padded to a 2 mm square around its centre.
    """
    import shapely

    if len(point_sets) == 0:
        return []
    sizes = np.array([len(p) for p in point_sets])
    coords = np.concatenate([np.asarray(p, dtype=np.float64) for p in point_sets])
    owner = np.repeat(np.arange(sizes.size), sizes)
    hulls = shapely.convex_hull(shapely.multipoints(coords, indices=owner))
    is_poly = shapely.get_type_id(hulls) == 3
    rings = shapely.get_exterior_ring(hulls[is_poly])
    ccw = shapely.is_ccw(rings)
    pts, index = shapely.get_coordinates(rings, return_index=True)
    polys = iter(np.split(pts, np.searchsorted(index, np.arange(1, rings.size))))
    flips = iter(~ccw)
    out = []
    for k in range(sizes.size):
        if is_poly[k]:
            v = next(polys)[:-1]
            out.append(v[::-1].copy() if next(flips) else v)
        else:
            c = coords[owner == k].mean(axis=0)
            out.append(c + 1e-3 * np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]]))
    return out


class VertexPolygon(NamedTuple):
    """A convex counter-clockwise polygon without repeated vertices, as vertices (K, 2).

    Objects with a ``vertices`` attribute enter ``uncertain_objects`` as trusted hulls
    (only shape and finiteness are checked), which the planner's own polygons are.
    """

    vertices: np.ndarray


def overlaps_box(polys: Sequence[np.ndarray], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) whether each polygon's bounding box meets the box [lo, hi] (2,)."""
    if len(polys) == 0:
        return np.zeros(0, dtype=bool)
    sizes = np.array([len(p) for p in polys])
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    allv = np.concatenate(polys)
    pmin = np.minimum.reduceat(allv, starts, axis=0)
    pmax = np.maximum.reduceat(allv, starts, axis=0)
    return np.all((pmax >= lo) & (pmin <= hi), axis=1)


def polygon_area(vertices: Sequence[np.ndarray]) -> np.ndarray:
    """Areas [m^2] of simple polygons (shoelace)."""
    out = np.empty(len(vertices))
    for i, v in enumerate(vertices):
        x, y = v[:, 0], v[:, 1]
        out[i] = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return out


def contains_points(vertices: np.ndarray, points: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether a convex counter-clockwise polygon (K, 2) holds every point (P, 2)."""
    v = np.asarray(vertices, dtype=np.float64)
    e = np.roll(v, -1, axis=0) - v  # (K, 2)
    rel = np.asarray(points, dtype=np.float64)[:, None, :] - v[None, :, :]  # (P, K, 2)
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return bool(np.all(cross >= -tol * max(1.0, float(np.abs(e).max()))))


def collision_matrix(obstacles: Sequence[np.ndarray], egos: Sequence[np.ndarray]) -> np.ndarray:
    """Bool matrix (n_ego, n_obstacle): which ego polygon meets which obstacle polygon.

    Goes through :class:`uncertain_objects.CollisionChecker` (an FCL broadphase).
    """
    if len(egos) == 0 or len(obstacles) == 0:
        return np.zeros((len(egos), len(obstacles)), dtype=bool)
    from uncertain_objects import CollisionChecker

    return np.asarray(CollisionChecker(list(obstacles)).query(list(egos)), dtype=bool)


def trajectories_blocked(obstacles: Sequence[Sequence[np.ndarray]],
                         egos: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    """(C, J) whether each ego trajectory meets an obstacle at each time step.

    Parameters
    ----------
    obstacles : per time step, the obstacle polygons of that step (a step may be empty).
    egos : per trajectory, one ego polygon per time step.

    One time-indexed :class:`uncertain_objects.CollisionChecker` serves all steps.
    """
    if len(egos) == 0 or sum(len(o) for o in obstacles) == 0:
        return np.zeros((len(egos), len(obstacles)), dtype=bool)
    from uncertain_objects import CollisionChecker

    checker = CollisionChecker([[VertexPolygon(p) for p in o] for o in obstacles])
    trajs = [[VertexPolygon(p) for p in e] for e in egos]
    return np.asarray(checker.query_trajectories(trajs).by_step, dtype=bool)

"""What the planner's collision checks are made of, per check interval: the objects'
hulls as checked (stretched for leads that brake, clipped to ahead of where they begin),
the ego's swept sets (hulls where they may meet an obstacle, bounding boxes elsewhere)
and the batches a :class:`uncertain_objects.CollisionChecker` takes (docs/design.md,
"Leads that brake", "forward-only hulls", "Planner lattice").
"""

from __future__ import annotations

import numpy as np

from sim_harness.forecast import stopping_travel
from uncertain_objects import Hulls
from uncertain_objects.polygons import Rings, convex_hulls, point_bounds


def braking_envelope(steps: list[Hulls], x: np.ndarray, v: np.ndarray, times: np.ndarray,
                     decel: float) -> list[Hulls]:
    """Each object's hulls at the check times, stretched back along the road by how far
    short of its forecast it would be, braking at ``decel`` [m/s^2] from now to
    standstill: ``max(d_forecast(t) - d_brake(t), 0)``, ``d_forecast`` the forecast
    mean's along-road travel since now, ``d_brake`` the travel of its speed now braked
    at ``decel`` (:func:`~sim_harness.forecast.stopping_travel`).

    A stretched hull holds the footprint whenever the forecast hull holds the footprint
    the vehicle would have without braking that hard, so checked against these the
    contingency fallback stays clear of a lead braking at up to ``decel`` at any
    moment (docs/design.md, "Leads that brake"). ``x``: (J + 1, M) the forecast means'
    along-road positions at the check ``times``; ``v``: (M,) speeds now (the objects of
    ``steps``).
    """
    v = np.maximum(v, 0.0)
    out = []
    for h, xj, t in zip(steps, x, times):
        if t <= 0:
            out.append(h)
            continue
        short = xj - x[0] - stopping_travel(v, float(decel), float(t))
        out.append(h.stretched((-1.0, 0.0), np.maximum(short, 0.0)))
    return out


def forward_only(steps: list[Hulls]) -> list[Hulls]:
    """Each object's hulls at the check times (the same objects in each), the later
    ones clipped to the half-plane ahead of where its hull now begins along the road.

    Vehicles on the road never reverse (:func:`sim_harness.env_adapter.no_reversing`),
    so wherever the hull now holds the footprint, no later footprint lies behind the
    hull's rear: a clipped hull misses only where the hull itself or the hull now
    misses, and the hull now is checked too, so the union bound over the plan's steps
    is the same. What it removes is the backward tail a forecast error model puts on a
    slow or stopped car (docs/design.md, "forward-only hulls").
    """
    rear = steps[0].bounds[0][:, 0]
    return [steps[0]] + [h.clipped((1.0, 0.0), rear) for h in steps[1:]]


def swept_sets(sets: np.ndarray, need: np.ndarray | None = None, lo: np.ndarray | None = None,
                hi: np.ndarray | None = None) -> Rings:
    """Convex hulls of point sets (N, P, 2) as one ``Rings`` batch; with ``need`` (N,)
    bool, only those sets' hulls, the others their bounding boxes ``lo``, ``hi`` (N, 2)
    as counter-clockwise rectangles."""
    if need is None or need.all():
        return Rings(*convex_hulls(sets))
    idx = np.flatnonzero(need)
    rect = np.stack([lo, np.stack([hi[:, 0], lo[:, 1]], axis=1), hi,
                     np.stack([lo[:, 0], hi[:, 1]], axis=1)], axis=1)  # (N, 4, 2) CCW
    counts = np.full(len(sets), 4, dtype=np.int64)
    if idx.size == 0:
        return Rings(rect, counts)
    verts, c = convex_hulls(sets[idx])
    k = max(4, verts.shape[1])
    out = np.concatenate([rect, np.repeat(rect[:, 3:], k - 4, axis=1)], axis=1)
    out[idx, :verts.shape[1]] = verts
    out[idx, verts.shape[1]:] = verts[:, -1:]
    counts[idx] = c
    return Rings(out, counts)


def meets_any(lo: np.ndarray, hi: np.ndarray, against: list[tuple[np.ndarray, np.ndarray]]
               ) -> np.ndarray:
    """(C, J) whether box (lo, hi) (C, J, 2) of candidate c in interval j meets (or
    touches) any box of ``against[j]`` (lo, hi), each (M_j, 2)."""
    out = np.zeros(lo.shape[:2], dtype=bool)
    for j, (a, b) in enumerate(against):
        if len(a):
            out[:, j] = ((lo[:, j, None, :] <= b[None]) & (hi[:, j, None, :] >= a[None])
                         ).all(axis=2).any(axis=1)
    return out


def boxes_of(items) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes (lo, hi), each (M, 2), of a Hulls or Rings batch or a list of
    polygons (``Hull`` objects or vertex arrays)."""
    if isinstance(items, (Hulls, Rings)):
        return point_bounds(items.vertices)
    if len(items) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    verts = [np.asarray(getattr(v, "vertices", v), dtype=np.float64) for v in items]
    return np.array([v.min(axis=0) for v in verts]), np.array([v.max(axis=0) for v in verts])


def per_step(obstacles: list) -> list:
    """Obstacles per check interval as the CollisionChecker takes them: batches as they
    are, anything else as a list."""
    return [o if isinstance(o, (Hulls, Rings)) else list(o) for o in obstacles]

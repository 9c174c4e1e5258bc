"""Collision checks: pairwise tests, signed distances and the broadphase checker.

Boolean checks go through :mod:`uncertain_objects.fcl_adapter` (python-fcl). Distances
are the project's own exact 2-D signed distances (:mod:`uncertain_objects.geometry`):
python-fcl 0.7's ``distance`` over-states clearance for parallel faces.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from uncertain_objects import fcl_adapter as fa
from uncertain_objects.geometry import (
    as_polygon,
    meet_many,
    signed_distance,
    swept_polygon,
)
from uncertain_objects.hull import Hull

# Relative tolerance for recognising rectangles among ego footprints.
_RECT_TOL = 1e-9
#: Narrowphase choices of CollisionChecker: exact separating axes in numpy over all
#: candidate pairs at once, or one FCL GJK query per pair on convex prisms.
NARROWPHASES = ("sat", "fcl")
#: Broadphase choices: FCL's dynamic AABB tree, or a vectorised numpy box-overlap test
#: per time step (no FCL objects at all; needs the "sat" narrowphase).
BROADPHASES = ("fcl", "numpy")
# Candidate pairs per vectorised narrowphase block (bounds memory).
_SAT_BLOCK = 4096


def _pad(polys: list[np.ndarray]) -> np.ndarray:
    """Stack CCW polygons (K_i, 2) into (N, K, 2), repeating each one's last vertex."""
    sizes = {len(q) for q in polys}
    if len(sizes) == 1:
        return np.stack(polys).astype(np.float64, copy=False)
    k = max(sizes)
    out = np.empty((len(polys), k, 2))
    for i, q in enumerate(polys):
        out[i, : len(q)] = q
        out[i, len(q):] = q[-1]
    return out


def collides(a: object, b: object) -> bool:
    """Whether two convex polygons meet, checked by FCL.

    Parameters
    ----------
    a, b : Hull, shapely.Polygon or array_like, shape (K, 2)
        Convex polygons in the same frame [m].

    Returns
    -------
    bool
        True when the polygons overlap or touch. FCL's independent GJK solver is used;
        it counts contact within about 1e-6 m as collision, erring on the safe side.

    Examples
    --------
    >>> collides([[0, 0], [1, 0], [1, 1], [0, 1]], [[0.5, 0.5], [2, 0.5], [2, 2], [0.5, 2]])
    True
    """
    return fa.collide_polygons(as_polygon(a, "a"), as_polygon(b, "b"))


def distance(a: object, b: object) -> float:
    """Signed 2-D distance between two convex polygons [m].

    Positive: the gap between them; zero: touching; negative: minus the penetration
    depth (the length of the shortest translation that separates them). Computed
    exactly from the polygons' edges, not by FCL.

    Parameters
    ----------
    a, b : Hull, shapely.Polygon or array_like, shape (K, 2)
        Convex polygons in the same frame [m].

    Examples
    --------
    >>> distance([[0, 0], [1, 0], [1, 1], [0, 1]], [[0, 3], [1, 3], [1, 4], [0, 4]])
    2.0
    """
    return signed_distance(a, b)


def _is_hull_like(x: object) -> bool:
    if type(x) is Hull:
        return True
    if getattr(x, "vertices", None) is not None or getattr(x, "geom_type", None) is not None:
        return True
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return arr.ndim == 2 and arr.shape[1] == 2


def _vertices_of(p: object) -> object:
    """An object's ``.vertices`` array if it has one (so rectangles stack), else itself."""
    v = getattr(p, "vertices", None)
    return p if v is None or callable(v) else v


def _rectangle_poses(polys: np.ndarray) -> np.ndarray | None:
    """(x, y, yaw, length, width) per (N, 4, 2) rectangle, or None if any is not one."""
    if polys.ndim != 3 or polys.shape[1] != 4 or polys.shape[2] != 2:
        return None
    if not np.isfinite(polys).all():
        return None
    e0 = polys[:, 1] - polys[:, 0]
    e1 = polys[:, 2] - polys[:, 1]
    e2 = polys[:, 3] - polys[:, 2]
    e3 = polys[:, 0] - polys[:, 3]
    length = np.linalg.norm(e0, axis=1)
    width = np.linalg.norm(e1, axis=1)
    scale = np.maximum(length, width)
    tol = _RECT_TOL * np.maximum(scale, 1e-300)
    ok = (
        (np.abs(e0 + e2).max(axis=1) <= tol)
        & (np.abs(e1 + e3).max(axis=1) <= tol)
        & (np.abs(np.einsum("nd,nd->n", e0, e1)) <= tol * scale)
        & (np.minimum(length, width) > 1e3 * tol)
    )
    if not ok.all():
        return None
    centre = polys.mean(axis=1)
    yaw = np.arctan2(e0[:, 1], e0[:, 0])
    return np.column_stack([centre, yaw, length, width])


class TrajectoryCollisions(NamedTuple):
    """Result of :meth:`CollisionChecker.query_trajectories`.

    Attributes
    ----------
    collides : numpy.ndarray of bool, shape (n_traj,)
        Whether any footprint of the trajectory meets any hull of its time step.
    by_step : numpy.ndarray of bool, shape (n_traj, T)
        Whether the trajectory's footprint at each step meets a hull of that step.
    hits : list of list of (step, hull index)
        Per trajectory, the colliding (time step key, index within that step) pairs,
        sorted.
    """

    collides: np.ndarray
    by_step: np.ndarray
    hits: list


class CollisionChecker:
    """Many hulls against many ego footprints, for one time step or per time step.

    Candidate pairs come from an FCL broadphase (a dynamic AABB tree) and are decided
    exactly; a planner checks all its candidate trajectories in one query.

    Parameters
    ----------
    hulls : sequence of polygons, or sequence of sequences, or mapping
        Either a flat sequence of convex polygons (``Hull``, shapely ``Polygon`` or
        (K, 2) vertices [m]) for one time step, or one such sequence per time step
        (a list over T, or a mapping from step key to sequence; a mapping's steps are
        taken in sorted key order). A step may hold no hulls.
    narrowphase : {"sat", "fcl"}
        How candidate pairs found by the broadphase are decided: ``"sat"`` (default)
        tests all of them at once with exact separating axes in numpy; ``"fcl"`` runs
        one FCL GJK query per pair on convex prisms (built the first time a hull is a
        candidate, then cached). Both count touching as meeting; ``"fcl"`` also counts
        gaps below about 1e-6 m.
    broadphase : {"fcl", "numpy"}
        How candidate pairs are found: FCL's dynamic AABB tree (default) or a
        vectorised numpy test of axis-aligned boxes per time step (no FCL objects are
        built; needs ``narrowphase="sat"``).

    Notes
    -----
    Each hull enters an FCL dynamic AABB tree as an axis-aligned proxy box. Time steps
    live in separate z slabs (see :mod:`uncertain_objects.fcl_adapter`), so one tree
    serves all of them and one tree-against-tree query finds every candidate pair.
    Rectangular ego footprints become ``fcl.Box`` objects that are kept and moved
    between queries of the same size instead of rebuilt.

    Examples
    --------
    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    >>> checker = CollisionChecker([sq, sq + [5, 0]])
    >>> checker.query([sq + [0.5, 0], sq + [10, 0]]).tolist()
    [[True, False], [False, False]]
    """

    def __init__(self, hulls: Sequence | Mapping, narrowphase: str = "sat",
                 broadphase: str = "fcl") -> None:
        if narrowphase not in NARROWPHASES:
            raise ValueError(f"narrowphase must be one of {list(NARROWPHASES)}, "
                             f"got {narrowphase!r}")
        if broadphase not in BROADPHASES:
            raise ValueError(f"broadphase must be one of {list(BROADPHASES)}, "
                             f"got {broadphase!r}")
        if broadphase == "numpy" and narrowphase != "sat":
            raise ValueError("broadphase='numpy' needs narrowphase='sat', "
                             f"got narrowphase={narrowphase!r}")
        self.narrowphase: str = narrowphase
        self.broadphase: str = broadphase
        steps, per_step = self._parse(hulls)
        self.steps: tuple = tuple(steps)
        self.timed: bool = not (len(steps) == 1 and steps[0] is None)
        # A Hull's vertices are validated CCW convex polygons already.
        self._polys: list[list[np.ndarray]] = [
            [h.vertices if type(h) is Hull else
             as_polygon(h, f"hulls[{key!r}][{j}]" if self.timed else f"hulls[{j}]")
             for j, h in enumerate(items)]
            for key, items in zip(steps, per_step)
        ]
        self._prisms: dict[int, object] = {}  # fcl narrowphase: prism per hull code
        self._broadphase = fa.Broadphase()
        flat = [p for step in self._polys for p in step]
        if len(flat) >= fa.MAX_CODES:
            raise ValueError(f"hulls holds {len(flat)} polygons, at most {fa.MAX_CODES - 1}")
        self._step_of = np.repeat(np.arange(len(self._polys)), [len(s) for s in self._polys])
        self._index_of = np.concatenate([np.arange(len(s)) for s in self._polys] + [[]]).astype(int)
        self._hull_pad = _pad(flat) if flat and narrowphase == "sat" else None
        if flat:
            sizes = np.array([len(p) for p in flat])
            starts = np.r_[0, np.cumsum(sizes)[:-1]]
            allv = np.concatenate(flat)
            self._lo = np.minimum.reduceat(allv, starts, axis=0)
            self._hi = np.maximum.reduceat(allv, starts, axis=0)
            if broadphase == "fcl":
                codes = np.arange(len(flat))
                proxies, zs = fa.aabb_objects(self._lo, self._hi, self._step_of, codes)
                self._broadphase.add(proxies, codes.tolist(), zs)
                self._broadphase.setup()
        self._ego_pool: dict[tuple, tuple[fa.Broadphase, list]] = {}

    @staticmethod
    def _parse(hulls: Sequence | Mapping) -> tuple[list, list]:
        if isinstance(hulls, Mapping):
            try:
                keys = sorted(hulls)
            except TypeError:
                raise ValueError(f"hulls keys must be sortable, got {list(hulls)!r}") from None
            return keys, [list(hulls[k]) for k in keys]
        if isinstance(hulls, np.ndarray) and hulls.ndim == 3:
            return [None], [list(hulls)]
        if _is_hull_like(hulls):
            raise ValueError("hulls must be a sequence of polygons, got a single polygon")
        items = list(hulls)
        if all(_is_hull_like(h) for h in items):
            return [None], [items]
        if all(isinstance(h, (list, tuple)) and all(_is_hull_like(x) for x in h)
               for h in items) or all(isinstance(h, np.ndarray) and h.ndim == 3 for h in items):
            return list(range(len(items))), [list(h) for h in items]
        raise ValueError(
            "hulls must be a sequence of polygons or one sequence of polygons per time step"
        )

    @property
    def n_hulls(self) -> list[int]:
        """Number of hulls per time step."""
        return [len(step) for step in self._polys]

    def _hull_prism(self, code: int):
        obj = self._prisms.get(code)
        if obj is None:
            s, j = int(self._step_of[code]), int(self._index_of[code])
            # Narrowphase pairs are known already: both prisms sit at z = 0, as in
            # `collides` (identification offsets in z made GST_INDEP miss overlaps).
            obj = fa.prism_object(self._polys[s][j])
            self._prisms[code] = obj
        return obj

    @staticmethod
    def _ego_arrays(polys: list | np.ndarray, name: str):
        """Padded CCW ego vertices (n, K, 2) and, for same-size rectangles, their poses.

        Returns ``(vertices, poses)`` with poses (n, 5) = (x, y, yaw, length, width) or
        None when the footprints are not rectangles of one size.
        """
        n = len(polys)
        if n >= fa.MAX_CODES:
            raise ValueError(f"{name} holds {n} footprints, at most {fa.MAX_CODES - 1}")
        arr = None
        if isinstance(polys, np.ndarray):
            arr = polys
        else:
            try:
                arr = np.asarray(polys, dtype=np.float64)
            except (TypeError, ValueError):
                arr = None
        poses = _rectangle_poses(arr) if arr is not None and arr.ndim == 3 else None
        if poses is not None and np.ptp(poses[:, 3]) <= _RECT_TOL * poses[:, 3].max() and (
            np.ptp(poses[:, 4]) <= _RECT_TOL * poses[:, 4].max()
        ):
            e0, e1 = arr[:, 1] - arr[:, 0], arr[:, 2] - arr[:, 1]
            cw = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0] < 0
            return np.where(cw[:, None, None], arr[:, ::-1], arr), poses
        return _pad([as_polygon(p, f"{name}[{i}]") for i, p in enumerate(polys)]), None

    def _ego_objects(self, vertices: np.ndarray, poses: np.ndarray | None, layers: np.ndarray):
        """Ego objects in an FCL broadphase: (broadphase, objects); keys are slot indices.

        Same-size rectangles reuse pooled ``fcl.Box`` objects, moved to their new poses;
        other polygons become fresh prisms.
        """
        n = len(vertices)
        if poses is not None:
            size = (n, float(poses[0, 3]), float(poses[0, 4]), tuple(layers.tolist()))
            pooled = self._ego_pool.get(size)
            if pooled is None:
                geom = fa.box_geometry(poses[0, 3], poses[0, 4])
                objs, zs = fa.box_objects(geom, poses[:, :3], layers, np.arange(n), ego=True)
                bp = fa.Broadphase()
                bp.add(objs, list(range(n)), zs)
                bp.setup()
                self._ego_pool.clear()
                self._ego_pool[size] = (bp, objs)
                return bp, objs
            bp, objs = pooled
            fa.set_box_poses(objs, poses[:, :3], layers, np.arange(n), ego=True)
            bp.update()
            return bp, objs
        objs = [fa.prism_object(v, layer=int(layers[i]), code=i, ego=True)
                for i, v in enumerate(vertices)]
        bp = fa.Broadphase()
        bp.add(objs, list(range(n)))
        bp.setup()
        return bp, objs

    def _aabb_pairs(self, vertices: np.ndarray, layers: np.ndarray):
        """(hull codes, ego slots) whose axis-aligned boxes overlap, step by step (numpy)."""
        lo, hi = vertices.min(axis=1), vertices.max(axis=1)
        codes, slots = [], []
        for s in np.unique(layers):
            sl = np.flatnonzero(layers == s)
            cd = np.flatnonzero(self._step_of == s)
            if not len(cd):
                continue
            meet = ((lo[sl, None] <= self._hi[None, cd]) & (hi[sl, None] >= self._lo[None, cd])
                    ).all(axis=2)
            i, j = np.nonzero(meet)
            slots.append(sl[i])
            codes.append(cd[j])
        if not codes:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(codes), np.concatenate(slots)

    def _hits(self, polys, layers: np.ndarray, name: str) -> list[tuple[int, int, int]]:
        """(ego slot, step index, hull index) of every colliding pair, sorted."""
        if len(polys) == 0:
            return []
        ego_pad, poses = self._ego_arrays(polys, name)
        if len(self._step_of) == 0:
            return []
        if self.broadphase == "numpy":
            codes, slots = self._aabb_pairs(ego_pad, layers)
        else:
            bp, objs = self._ego_objects(ego_pad, poses, layers)
            pairs = np.array(self._broadphase.candidate_pairs(bp), dtype=np.int64).reshape(-1, 2)
            codes, slots = pairs[:, 0], pairs[:, 1]
        # Separate slabs keep steps apart; the check is kept as a guard.
        same = self._step_of[codes] == layers[slots]
        codes, slots = codes[same], slots[same]
        if self.narrowphase == "sat":
            hit = np.zeros(len(codes), dtype=bool)
            for b in range(0, len(codes), _SAT_BLOCK):
                c, e = codes[b:b + _SAT_BLOCK], slots[b:b + _SAT_BLOCK]
                # Touching counts as meeting; round-off of 1e-12 relative counts too.
                hit[b:b + _SAT_BLOCK] = meet_many(ego_pad[e], self._hull_pad[c], 1e-12)
        else:
            # Ego prisms at z = 0, not the pooled, z-offset fcl.Box objects: python-fcl
            # 0.7's GST_INDEP solver missed real overlaps of both (0.24 m and 0.64 m
            # penetrations, found by tests/test_checker.py::test_query_property), while
            # prisms placed as in `collides` agree with shapely on every tested pair.
            ego_prisms: dict[int, object] = {}

            def ego_prism(e: int):
                if e not in ego_prisms:
                    ego_prisms[e] = fa.prism_object(as_polygon(polys[e], f"{name}[{e}]"))
                return ego_prisms[e]

            hit = np.array([fa.collide(ego_prism(e), self._hull_prism(c))
                            for c, e in zip(codes.tolist(), slots.tolist())], dtype=bool)
        codes, slots = codes[hit], slots[hit]
        return sorted(zip(slots.tolist(), self._step_of[codes].tolist(),
                          self._index_of[codes].tolist()))

    def query(self, ego_polygons: Sequence, step: object = None) -> np.ndarray:
        """Which ego polygons meet which hulls.

        Parameters
        ----------
        ego_polygons : sequence of polygons or array_like, shape (n_ego, K, 2)
            Convex ego footprints [m].
        step : optional
            For a time-indexed checker, the key of the time step to check against
            (required there); not used for a single-step checker.

        Returns
        -------
        numpy.ndarray of bool, shape (n_ego, n_hulls)
            Entry (i, j) is True when ego polygon i meets hull j of the step.
        """
        if self.timed:
            if step not in self.steps:
                raise ValueError(f"step must be one of {list(self.steps)!r}, got {step!r}")
            s = self.steps.index(step)
        else:
            if step is not None:
                raise ValueError(f"step is only for time-indexed checkers, got {step!r}")
            s = 0
        polys = self._ego_list(ego_polygons, "ego_polygons")
        out = np.zeros((len(polys), len(self._polys[s])), dtype=bool)
        layers = np.full(len(polys), s)
        for slot, _, j in self._hits(polys, layers, "ego_polygons"):
            out[slot, j] = True
        return out

    @staticmethod
    def _ego_list(ego: Sequence, name: str):
        if isinstance(ego, np.ndarray):
            if ego.ndim != 3 or ego.shape[2] != 2:
                raise ValueError(f"{name} must have shape (n, K, 2), got {ego.shape}")
            return ego.astype(np.float64, copy=False)
        if _is_hull_like(ego):
            raise ValueError(f"{name} must be a sequence of polygons, got a single polygon")
        return [_vertices_of(e) for e in ego]

    def query_trajectories(self, ego_footprints: np.ndarray | Sequence,
                           swept: bool = False) -> TrajectoryCollisions:
        """Check candidate ego trajectories against the hulls of their time steps.

        Parameters
        ----------
        ego_footprints : array_like, shape (n_traj, T, K, 2), or nested sequences
            Ego footprint of each trajectory at each of the checker's T time steps, in
            the order of :attr:`steps` [m].
        swept : bool
            If True, the footprint checked at step t is the convex hull of the
            footprints at t and t + 1 (the area swept by a translation between them),
            so an ego moving fast cannot pass through a hull between samples; the last
            step uses its own footprint.

        Returns
        -------
        TrajectoryCollisions
        """
        n_steps = len(self.steps)
        trajs = list(ego_footprints)
        for i, tr in enumerate(trajs):
            if len(tr) != n_steps:
                raise ValueError(
                    f"ego_footprints[{i}] has {len(tr)} footprints, the checker {n_steps} steps"
                )
        n_traj = len(trajs)
        if swept and n_steps > 1:
            flat = []
            for i, tr in enumerate(trajs):
                pts = [as_polygon(p, f"ego_footprints[{i}][{t}]") for t, p in enumerate(tr)]
                flat += [swept_polygon(pts[t], pts[t + 1]) for t in range(n_steps - 1)]
                flat.append(pts[-1])
        elif isinstance(ego_footprints, np.ndarray) and ego_footprints.ndim == 4:
            flat = ego_footprints.reshape(n_traj * n_steps, *ego_footprints.shape[2:])
        else:
            flat = [_vertices_of(p) for tr in trajs for p in tr]
        layers = np.tile(np.arange(n_steps), n_traj)
        by_step = np.zeros((n_traj, n_steps), dtype=bool)
        hits: list[list] = [[] for _ in range(n_traj)]
        for slot, s, j in self._hits(flat, layers, "ego_footprints"):
            i = slot // n_steps
            by_step[i, s] = True
            hits[i].append((self.steps[s] if self.timed else s, j))
        return TrajectoryCollisions(by_step.any(axis=1), by_step, hits)

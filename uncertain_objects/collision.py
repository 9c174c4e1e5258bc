"""Collision checks: pairwise tests, signed distances and the broadphase checker.

Boolean checks go through :mod:`uncertain_objects.fcl_adapter` (python-fcl). Distances
are the project's own exact 2-D signed distances (:mod:`uncertain_objects.geometry`):
python-fcl 0.7's ``distance`` over-states clearance for parallel faces.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import numpy as np

from uncertain_objects import fcl_adapter as fa
from uncertain_objects.geometry import (
    as_polygon,
    as_polygons,
    meet_many,
    signed_distance,
    swept_polygon,
)
from uncertain_objects.hull import Hull, Hulls
from uncertain_objects.polygons import Rings, point_bounds

# Padded-ring batches, taken without per-polygon checks.
_BATCHES = (Hulls, Rings)

#: Narrowphase choices of CollisionChecker: exact separating axes in numpy over all
#: candidate pairs at once, or one FCL GJK query per pair on convex prisms.
NARROWPHASES = ("sat", "fcl")
#: Broadphase choices: "auto" (numpy for small queries, else FCL's tree), FCL's dynamic
#: AABB tree, or a vectorised numpy box-overlap test per time step (no FCL objects at
#: all; needs the "sat" narrowphase).
BROADPHASES = ("auto", "fcl", "numpy")
# Candidate pairs per vectorised narrowphase block (bounds memory).
_SAT_BLOCK = 4096
# Largest (steps x egos per step x hulls per step) table the numpy broadphase builds at once.
_AABB_TABLE = 2_000_000
#: Consecutive time steps one FCL proxy may cover: the boxes of a hull index (or of a
#: trajectory) over up to this many steps share one proxy when their union is tight.
PROXY_STEPS = 5
# A shared proxy's box may hold at most this multiple of its members' box areas.
_PROXY_SLACK = 2.0


def _pad(polys: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack CCW polygons (K_i, 2) into (N, K, 2), repeating each one's last vertex,
    and their vertex counts (N,)."""
    if len(polys) == 0:
        return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
    lens = list(map(len, polys))
    k = max(lens)
    if min(lens) == k:  # concatenate: several times faster than np.stack here
        out = np.concatenate(polys).reshape(len(polys), k, 2).astype(np.float64, copy=False)
        return out, np.full(len(polys), k, dtype=np.int64)
    sizes = np.array(lens, dtype=np.int64)
    out = np.empty((len(polys), k, 2))
    for i, q in enumerate(polys):
        out[i, : len(q)] = q
        out[i, len(q):] = q[-1]
    return out, sizes


def _normalise(objs: Sequence | np.ndarray, name_of: Callable[[int], str]
               ) -> tuple[np.ndarray, np.ndarray]:
    """Normalised CCW polygons, padded (N, K, 2), and their vertex counts (N,).

    The same polygons as :func:`~uncertain_objects.geometry.as_polygon` one by one, by
    fast paths: a ``Hull``'s vertices are trusted (CCW convex by its contract), and
    vertex arrays of one size are checked all at once by
    :func:`~uncertain_objects.geometry.as_polygons`; only the rows that check leaves
    undecided (repeated or collinear vertices, errors) go through ``as_polygon``. A
    ``Hulls`` or ``Rings`` batch is taken as it is (padded CCW rings by contract).
    """
    if isinstance(objs, _BATCHES):
        return objs.vertices, objs.counts
    if isinstance(objs, np.ndarray):
        arr = objs.astype(np.float64, copy=False)
        polys, ok = as_polygons(arr)
        if ok.all():
            return polys, np.full(len(arr), arr.shape[1], dtype=np.int64)
        return _pad([polys[i] if ok[i] else as_polygon(arr[i], name_of(i))
                     for i in range(len(arr))])
    items: list = [o.vertices if type(o) is Hull else None for o in objs]
    groups: dict[int, list] = {}
    for i in [i for i, o in enumerate(objs) if type(o) is not Hull]:
        o = objs[i]
        src = _vertices_of(o)
        if getattr(src, "geom_type", None) is None:
            try:
                a = np.asarray(src, dtype=np.float64)
            except (TypeError, ValueError):
                a = None
            if a is not None and a.ndim == 2 and a.shape[1] == 2 and len(a) >= 3:
                groups.setdefault(len(a), []).append((i, a))
                continue
        items[i] = as_polygon(o, name_of(i))
    for members in groups.values():
        stacked = np.concatenate([a for _, a in members]).reshape(len(members), -1, 2)
        polys, ok = as_polygons(stacked)
        for r, (i, a) in enumerate(members):
            items[i] = polys[r] if ok[r] else as_polygon(a, name_of(i))
    return _pad(items)


def _track_proxies(table: np.ndarray, lo: np.ndarray, hi: np.ndarray, window: int):
    """Proxy boxes over tracks: the columns of ``table`` (T, J), each holding one item
    index per time step (-1 where missing), items' boxes ``lo``, ``hi`` (N, 2).

    Consecutive windows of ``window`` steps of one track share a proxy when the union
    of their boxes is tight (at most ``_PROXY_SLACK`` times their areas); otherwise, and
    for windows with one item, each item gets its own one-step proxy.

    Returns
    -------
    track, first, last : numpy.ndarray of int, shape (P,)
        Each proxy's column and its steps ``first .. last - 1``.
    plo, phi : numpy.ndarray, shape (P, 2)
        The proxies' boxes [m].
    """
    n_steps, n_tracks = table.shape
    n_win = -(-n_steps // window)
    tab = np.full((n_win * window, n_tracks), -1, dtype=np.int64)
    tab[:n_steps] = table
    tab = tab.reshape(n_win, window, n_tracks)
    exists = tab >= 0
    idx = np.where(exists, tab, 0)
    if window > 1:
        mlo = np.where(exists[..., None], lo[idx], np.inf)
        mhi = np.where(exists[..., None], hi[idx], -np.inf)
        ulo, uhi = mlo.min(axis=1), mhi.max(axis=1)  # (n_win, n_tracks, 2)
        size = np.where(exists[..., None], mhi - mlo, 0.0)
        member_area = (size[..., 0] * size[..., 1]).sum(axis=1)
        count = exists.sum(axis=1)
        with np.errstate(invalid="ignore"):
            union = np.where(count[..., None] > 1, uhi - ulo, 0.0)
        shared = (count > 1) & (union[..., 0] * union[..., 1] <= _PROXY_SLACK * member_area)
    else:
        shared = np.zeros((n_win, n_tracks), dtype=bool)
    w, j = np.nonzero(shared)
    ws, ks, js = np.nonzero(exists & ~shared[:, None, :])
    single = tab[ws, ks, js]
    first = np.concatenate([w * window, ws * window + ks])
    last = np.concatenate([np.minimum(w * window + window, n_steps), ws * window + ks + 1])
    track = np.concatenate([j, js])
    if len(w):
        plo = np.concatenate([ulo[w, j], lo[single]])
        phi = np.concatenate([uhi[w, j], hi[single]])
    else:
        plo, phi = lo[single], hi[single]
    return track, first, last, plo, phi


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
    if isinstance(x, (list, tuple)) and x:
        # A sequence of polygons (or of steps), not one polygon: no slow asarray on it.
        first = x[0]
        if (type(first) is Hull or getattr(first, "vertices", None) is not None
                or getattr(first, "geom_type", None) is not None):
            return False
        if isinstance(first, (list, tuple)) and first and not np.isscalar(first[0]):
            return False
    if getattr(x, "vertices", None) is not None or getattr(x, "geom_type", None) is not None:
        return True
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return arr.ndim == 2 and arr.shape[1] == 2


def _all_polygons(items: Sequence) -> bool:
    """Whether every item is a polygon (Hulls recognised at C speed)."""
    if set(map(type, items)) <= {Hull}:
        return True
    return all(_is_hull_like(x) for x in items)


def _vertices_of(p: object) -> object:
    """An object's ``.vertices`` array if it has one (so rectangles stack), else itself."""
    v = getattr(p, "vertices", None)
    return p if v is None or callable(v) else v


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

    Candidate pairs come from a broadphase (FCL's dynamic AABB tree, or a vectorised
    box test for planning-step sizes) and are decided exactly; a planner checks all its
    candidate trajectories in one query. A :class:`~uncertain_objects.Hulls` or
    :class:`~uncertain_objects.polygons.Rings` batch (or one per time step) is taken as
    it is, its padded vertices trusted.

    Parameters
    ----------
    hulls : Hulls, sequence of polygons, or sequence of sequences, or mapping
        Either a ``Hulls`` or ``Rings`` batch or a flat sequence of convex
        polygons (``Hull``, shapely ``Polygon`` or (K, 2) vertices [m]) for one time
        step, or one such batch or sequence per time step
        (a list over T, or a mapping from step key to sequence; a mapping's steps are
        taken in sorted key order). A step may hold no hulls.
    narrowphase : {"sat", "fcl"}
        How candidate pairs found by the broadphase are decided: ``"sat"`` (default)
        tests all of them at once with exact separating axes in numpy; ``"fcl"`` runs
        one FCL GJK query per pair on convex prisms (built the first time a hull is a
        candidate, then cached). Both count touching as meeting; ``"fcl"`` also counts
        gaps below about 1e-6 m.
    broadphase : {"auto", "fcl", "numpy"}
        How candidate pairs are found: FCL's dynamic AABB tree, a vectorised numpy
        test of axis-aligned boxes per time step (no FCL objects are built; needs
        ``narrowphase="sat"``), or ``"auto"`` (default): the numpy test when a query's
        (steps x footprints per step x hulls per step) table is at most
        ``_AABB_TABLE`` entries (a planning step's size), else the FCL tree, built on
        first use. All three give the same candidate pairs after the box test.

    Notes
    -----
    Hulls enter an FCL dynamic AABB tree as axis-aligned proxy boxes, and each ego
    proxy box is queried against it. Time steps live in separate z slabs (see
    :mod:`uncertain_objects.fcl_adapter`), so one tree serves all of them. A proxy
    covers up to :data:`PROXY_STEPS` consecutive steps of one hull index (or of one ego
    trajectory) when their boxes' union is tight, as for a predicted object's hulls;
    each pair of proxies is then split into its steps and the pairs whose own boxes
    overlap go to the narrowphase. The ego proxies are kept between queries and resized
    and moved when a query needs as many as the last one. ``Hull`` objects are trusted
    as they are; other polygons of one vertex count are validated all at once.

    Examples
    --------
    >>> sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    >>> checker = CollisionChecker([sq, sq + [5, 0]])
    >>> checker.query([sq + [0.5, 0], sq + [10, 0]]).tolist()
    [[True, False], [False, False]]
    """

    def __init__(self, hulls: Sequence | Mapping, narrowphase: str = "sat",
                 broadphase: str = "auto") -> None:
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
        counts = [len(items) for items in per_step]
        # Hulls and Rings batches are taken as they are: their padded vertices, no
        # per-hull objects.
        batched = all(isinstance(items, _BATCHES) for items in per_step)
        flat = range(sum(counts)) if batched else [h for items in per_step for h in items]
        if len(flat) >= fa.MAX_CODES:
            raise ValueError(f"hulls holds {len(flat)} polygons, at most {fa.MAX_CODES - 1}")
        self._counts = counts
        self._step_of = np.repeat(np.arange(len(counts)), counts)
        self._index_of = (np.arange(len(flat)) - np.repeat(np.cumsum([0] + counts[:-1]), counts)
                          ).astype(np.int64)

        def name_of(c: int) -> str:
            if self.timed:
                return f"hulls[{steps[self._step_of[c]]!r}][{self._index_of[c]}]"
            return f"hulls[{c}]"

        if batched:
            self._hull_pad, self._hull_sizes = Hulls.stack_padded(per_step)
        else:
            self._hull_pad, self._hull_sizes = _normalise(flat, name_of)
        self._lo, self._hi = point_bounds(self._hull_pad)
        # Hull code (flat index) per (step, index within the step), -1 where missing.
        self._table = np.full((len(counts), max(counts + [1])), -1, dtype=np.int64)
        self._table[self._step_of, self._index_of] = np.arange(len(flat))
        self._prisms: dict[int, object] = {}  # fcl narrowphase: prism per hull code
        self._tree = None
        self._ego_tree = None  # ego proxies, kept between queries
        if len(flat) and broadphase == "fcl":
            self._build_tree()

    def _build_tree(self) -> None:
        """The hulls' proxies in FCL's dynamic AABB tree."""
        track, first, last, plo, phi = _track_proxies(self._table, self._lo, self._hi,
                                                      PROXY_STEPS)
        self._proxy_track, self._proxy_first, self._proxy_last = track, first, last
        self._tree = fa.ProxyTree(plo, phi, first, last, ego=False)

    @staticmethod
    def _parse(hulls: Sequence | Mapping) -> tuple[list, list]:
        if isinstance(hulls, Mapping):
            try:
                keys = sorted(hulls)
            except TypeError:
                raise ValueError(f"hulls keys must be sortable, got {list(hulls)!r}") from None
            return keys, [hulls[k] if isinstance(hulls[k], _BATCHES) else list(hulls[k])
                          for k in keys]
        if isinstance(hulls, _BATCHES):
            return [None], [hulls]
        if isinstance(hulls, (list, tuple)) and hulls and all(
                isinstance(h, _BATCHES) for h in hulls):
            return list(range(len(hulls))), list(hulls)
        if isinstance(hulls, np.ndarray) and hulls.ndim == 3:
            return [None], [list(hulls)]
        if _is_hull_like(hulls):
            raise ValueError("hulls must be a sequence of polygons, got a single polygon")
        items = list(hulls)
        if all(_is_hull_like(h) for h in items):
            return [None], [items]
        if all(isinstance(h, (list, tuple)) and _all_polygons(h) for h in items) or all(
            isinstance(h, np.ndarray) and h.ndim == 3 for h in items
        ):
            return list(range(len(items))), [list(h) for h in items]
        raise ValueError(
            "hulls must be a sequence of polygons or one sequence of polygons per time step"
        )

    @property
    def n_hulls(self) -> list[int]:
        """Number of hulls per time step."""
        return list(self._counts)

    def _hull_prism(self, code: int):
        obj = self._prisms.get(code)
        if obj is None:
            # Narrowphase pairs are known already: both prisms sit at z = 0, as in
            # `collides` (identification offsets in z made GST_INDEP miss overlaps).
            obj = fa.prism_object(self._hull_pad[code, : self._hull_sizes[code]])
            self._prisms[code] = obj
        return obj

    def _aabb_pairs(self, vertices: np.ndarray, layers: np.ndarray):
        """(hull codes, ego slots) whose axis-aligned boxes overlap, step by step (numpy).

        All steps at once on (steps, egos per step, hulls per step) tables when those
        are small enough (:data:`_AABB_TABLE`), else one step at a time.
        """
        lo, hi = point_bounds(vertices)
        n_steps = len(self._counts)
        per_step = np.bincount(layers, minlength=n_steps)
        width = self._table.shape[1]
        if n_steps * int(per_step.max(initial=0)) * width <= _AABB_TABLE:
            order = np.argsort(layers, kind="stable")
            starts = np.cumsum(per_step) - per_step
            ego_tab = np.full((n_steps, int(per_step.max(initial=1))), -1, dtype=np.int64)
            ego_tab[layers[order], np.arange(len(order)) - starts[layers[order]]] = order
            e_ok, h_ok = ego_tab >= 0, self._table >= 0
            e, h = np.where(e_ok, ego_tab, 0), np.where(h_ok, self._table, 0)
            elo, ehi, hlo, hhi = lo[e], hi[e], self._lo[h], self._hi[h]
            meet = ((elo[:, :, None, 0] <= hhi[:, None, :, 0])
                    & (elo[:, :, None, 1] <= hhi[:, None, :, 1])
                    & (ehi[:, :, None, 0] >= hlo[:, None, :, 0])
                    & (ehi[:, :, None, 1] >= hlo[:, None, :, 1])
                    & e_ok[:, :, None] & h_ok[:, None, :])
            st, i, j = np.nonzero(meet)
            return self._table[st, j], ego_tab[st, i]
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

    def _tree_pairs(self, lo: np.ndarray, hi: np.ndarray, layers: np.ndarray,
                    tracks: np.ndarray):
        """(hull codes, ego slots) from the FCL trees, split into steps, boxes overlapping.

        ``tracks`` (n,) groups the ego slots into trajectories (slot i is at step
        ``layers[i]`` of trajectory ``tracks[i]``).
        """
        n = len(lo)
        table = np.full((len(self._counts), int(tracks.max()) + 1), -1, dtype=np.int64)
        table[layers, tracks] = np.arange(n)
        track, first, last, plo, phi = _track_proxies(table, lo, hi, PROXY_STEPS)
        # The ego proxies of the last query are resized and moved when they are as many.
        if self._ego_tree is None or not self._ego_tree.move(plo, phi, first, last):
            self._ego_tree = fa.ProxyTree(plo, phi, first, last, ego=True)
        hp, ep = self._tree.candidate_pairs(self._ego_tree)
        s0 = np.maximum(self._proxy_first[hp], first[ep])
        s1 = np.minimum(self._proxy_last[hp], last[ep])
        width = int((s1 - s0).max()) if len(s0) else 0
        if width > 1:
            span = s0[:, None] + np.arange(width)
            rows, k = np.nonzero(span < s1[:, None])
            hp, ep, s0 = hp[rows], ep[rows], span[rows, k]
        else:
            keep = s0 < s1  # proxies of different steps never overlap in z; a guard
            hp, ep, s0 = hp[keep], ep[keep], s0[keep]
        codes = self._table[s0, self._proxy_track[hp]]
        slots = table[s0, track[ep]]
        keep = (codes >= 0) & (slots >= 0)
        codes, slots = codes[keep], slots[keep]
        h_lo, h_hi, e_lo, e_hi = self._lo[codes], self._hi[codes], lo[slots], hi[slots]
        keep = ((e_lo[:, 0] <= h_hi[:, 0]) & (e_lo[:, 1] <= h_hi[:, 1])
                & (e_hi[:, 0] >= h_lo[:, 0]) & (e_hi[:, 1] >= h_lo[:, 1]))
        return codes[keep], slots[keep]

    def _meet(self, ego: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """Whether ego polygons (B, K, 2) meet hulls ``codes`` (B,), exactly.

        A sufficient test settles most overlapping pairs cheaply: a vertex of the ego
        polygon, or its vertex mean, lies in the hull, or in the convex polygon of
        every fourth hull vertex (which the hull holds) when all hulls have 32 or more
        vertices. The pairs left go through the separating-axis test
        :func:`~uncertain_objects.geometry.meet_many`, where touching and gaps of 1e-12
        relative count as meeting.
        """
        unique, inverse = np.unique(codes, return_inverse=True)
        k_hull = self._hull_pad.shape[1]
        coarse = k_hull >= 32 and bool((self._hull_sizes == k_hull).all())
        pad = self._hull_pad[unique, ::4] if coarse else self._hull_pad[unique]
        e = np.concatenate((pad[:, 1:], pad[:, :1]), axis=1) - pad
        # Edge lines as columns (nx, ny, c): n outward, not normalised; padding edges
        # give zeros. Kept (3, edges) so that the reductions run over the last axis.
        line = np.empty((len(unique), 3, pad.shape[1]))
        line[:, 0] = e[..., 1]
        line[:, 1] = -e[..., 0]
        line[:, 2] = e[..., 0] * pad[..., 1] - e[..., 1] * pad[..., 0]
        k = ego.shape[1]
        points = np.ones((len(codes), k + 1, 3))  # homogeneous ego vertices and mean
        points[:, :k, :2] = ego
        points[:, k, :2] = ego.sum(axis=1) / k
        # A point with n . p + c <= 0 on every edge (one gather, one batched product).
        side = np.matmul(points, line[inverse])  # (B, points, edges)
        hit = (side <= 0.0).all(axis=2).any(axis=1)
        rest = np.flatnonzero(~hit)
        if len(rest):
            hit[rest] = meet_many(ego[rest], self._hull_pad[codes[rest]], 1e-12)
        return hit

    def _hits(self, polys, layers: np.ndarray, tracks: np.ndarray,
              name_of: Callable[[int], str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ego slots, step indices, hull indices) of every colliding pair, sorted."""
        empty = np.zeros(0, dtype=np.int64)
        if len(polys) == 0:
            return empty, empty, empty
        if len(polys) >= fa.MAX_CODES:
            raise ValueError(f"{name_of(0)[:-3]} and the rest: {len(polys)} footprints, "
                             f"at most {fa.MAX_CODES - 1}")
        ego_pad, ego_sizes = _normalise(polys, name_of)
        if len(self._step_of) == 0:
            return empty, empty, empty
        use_numpy = self.broadphase == "numpy"
        if self.broadphase == "auto":
            per_step = int(np.bincount(layers, minlength=len(self._counts)).max())
            use_numpy = len(self._counts) * per_step * self._table.shape[1] <= _AABB_TABLE
        if use_numpy:
            codes, slots = self._aabb_pairs(ego_pad, layers)
        else:
            if self._tree is None:
                self._build_tree()
            codes, slots = self._tree_pairs(*point_bounds(ego_pad), layers, tracks)
        if self.narrowphase == "sat":
            hit = np.zeros(len(codes), dtype=bool)
            for b in range(0, len(codes), _SAT_BLOCK):
                hit[b:b + _SAT_BLOCK] = self._meet(ego_pad[slots[b:b + _SAT_BLOCK]],
                                                   codes[b:b + _SAT_BLOCK])
        else:
            # Ego prisms at z = 0, never z-offset or fcl.Box objects: python-fcl 0.7's
            # GST_INDEP solver missed real overlaps of both (0.24 m and 0.64 m
            # penetrations, found by tests/test_checker.py::test_query_property), while
            # prisms placed as in `collides` agree with shapely on every tested pair.
            ego_prisms: dict[int, object] = {}

            def ego_prism(e: int):
                if e not in ego_prisms:
                    ego_prisms[e] = fa.prism_object(ego_pad[e, : ego_sizes[e]])
                return ego_prisms[e]

            hit = np.array([fa.collide(ego_prism(e), self._hull_prism(c))
                            for c, e in zip(codes.tolist(), slots.tolist())], dtype=bool)
        codes, slots = codes[hit], slots[hit]
        step, index = self._step_of[codes], self._index_of[codes]
        order = np.lexsort((index, step, slots))
        return slots[order], step[order], index[order]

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
        out = np.zeros((len(polys), self._counts[s]), dtype=bool)
        layers = np.full(len(polys), s)
        slots, _, index = self._hits(polys, layers, np.arange(len(polys)),
                                     lambda i: f"ego_polygons[{i}]")
        out[slots, index] = True
        return out

    @staticmethod
    def _ego_list(ego: Sequence, name: str):
        if isinstance(ego, Hulls):
            return [h.vertices for h in ego]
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
        ego_footprints : array_like, shape (n_traj, T, K, 2), nested sequences, or Rings
            Ego footprint of each trajectory at each of the checker's T time steps, in
            the order of :attr:`steps` [m]. A :class:`~uncertain_objects.polygons.Rings`
            (or :class:`~uncertain_objects.Hulls`) batch holds ``n_traj * T``
            footprints, trajectory by trajectory, and is taken without checking each
            polygon.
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
        if isinstance(ego_footprints, _BATCHES):
            if len(ego_footprints) % n_steps:
                raise ValueError(f"ego_footprints holds {len(ego_footprints)} footprints, not "
                                 f"a multiple of the checker's {n_steps} steps")
            n_traj = len(ego_footprints) // n_steps
            if swept and n_steps > 1:
                v, c = ego_footprints.vertices, ego_footprints.counts
                rings = [v[k, :c[k]] for k in range(len(c))]
                return self.query_trajectories(
                    [rings[i * n_steps:(i + 1) * n_steps] for i in range(n_traj)], swept=True)
            return self._trajectory_hits(ego_footprints, n_traj, n_steps)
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
        return self._trajectory_hits(flat, n_traj, n_steps)

    def _trajectory_hits(self, flat, n_traj: int, n_steps: int) -> TrajectoryCollisions:
        """:meth:`query_trajectories` of ``n_traj * n_steps`` footprints ``flat``,
        trajectory by trajectory."""
        layers = np.tile(np.arange(n_steps), n_traj)
        tracks = np.repeat(np.arange(n_traj), n_steps)
        slots, step, index = self._hits(
            flat, layers, tracks,
            lambda k: f"ego_footprints[{k // n_steps}][{k % n_steps}]")
        traj = slots // max(n_steps, 1)
        by_step = np.zeros((n_traj, n_steps), dtype=bool)
        by_step[traj, step] = True
        keys = list(self.steps) if self.timed else list(range(n_steps))
        key = [keys[t] for t in step.tolist()]
        ends = np.searchsorted(traj, np.arange(1, n_traj + 1)).tolist()
        pairs = list(zip(key, index.tolist()))
        hits = [pairs[a:b] for a, b in zip([0] + ends[:-1], ends)]
        return TrajectoryCollisions(by_step.any(axis=1), by_step, hits)

"""``Hulls``: the batched result of :func:`~uncertain_objects.confidence_hulls`.

N convex hulls as one padded array: vertices (N, K, 2), counter-clockwise, each hull's
``counts[i]`` distinct vertices first and the last one repeated to K (a repeated vertex
adds a zero-length edge and changes neither the polygon nor any test on it). With them:
the level asked for, the level each hull was built at, the method and the boxes they
came from. ``Hulls`` is a ``Sequence`` of :class:`~uncertain_objects.Hull`, so code
written for a list of hulls keeps working, and its vectorised ``area``, ``contains``,
``bounds``, ``polygons()`` and ``strtree()`` work on all hulls at once. See
``docs/design.md`` (hull family).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from uncertain_objects._validate import check_finite, check_probability
from uncertain_objects.boxes import UncertainBoxes
from uncertain_objects.hull_polygon import Hull, HullMethod
from uncertain_objects.polygons import convex_hulls, pad_rings, point_bounds
from uncertain_objects.support import CONTAINS_RTOL, distinct_vertices

__all__ = ["Hulls", "compact_rings", "pad_rings"]


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def compact_rings(verts: np.ndarray, keep: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Rings (N, K, 2) with their repeated vertices (``keep`` False, by default
    :func:`~uncertain_objects.support.distinct_vertices`) moved to the end as copies of
    the last kept vertex, and the counts of kept vertices (N,)."""
    if keep is None:
        keep = distinct_vertices(verts) if len(verts) else np.zeros(verts.shape[:2], bool)
    counts = keep.sum(axis=1).astype(np.int64)
    if len(verts) == 0 or bool(keep.all()):
        return verts, counts
    order = np.argsort(~keep, axis=1, kind="stable")
    k = verts.shape[1]
    pos = np.minimum(np.arange(k)[None, :], counts[:, None] - 1)
    src = np.take_along_axis(order, pos, axis=1)
    return np.take_along_axis(verts, src[..., None], axis=1), counts


class Hulls(Sequence):
    """A batch of convex confidence hulls (read-only arrays).

    Parameters
    ----------
    vertices : (N, K, 2) [m], in the frame of ``boxes``; hull i is
        ``vertices[i, :counts[i]]``, counter-clockwise and convex, with the rows
        beyond ``counts[i]`` copies of its last vertex.
    counts : (N,) int, vertex counts (>= 3).
    p : float, the level asked for.
    method : str, a :class:`HullMethod` value (or ``"swept"`` for :meth:`swept`).
    levels : (N,), optional: the joint-family level each hull was built at (NaN
        where there is none, as for ``paper`` and ``median``).
    boxes : UncertainBoxes, optional: the boxes the hulls came from (hull i of box i).

    The constructor trusts the vertices (it checks shapes and finiteness only);
    ``Hull(vertices[i, :counts[i]], ...)`` validates one.

    Examples
    --------
    >>> sq = np.array([[[0, 0], [2, 0], [2, 1], [0, 1.0]]])
    >>> hs = Hulls(sq, [4], p=0.9, method="joint")
    >>> len(hs), hs.area.tolist(), hs.contains(np.array([[[1.0, 0.5]]])).tolist()
    (1, [2.0], [True])
    """

    __slots__ = ("vertices", "counts", "p", "method", "levels", "boxes", "_polygons", "_items")

    def __init__(self, vertices, counts, p: float, method: str, levels=None,
                 boxes: UncertainBoxes | None = None) -> None:
        v = check_finite("vertices", np.asarray(vertices, dtype=np.float64))
        if v.ndim != 3 or v.shape[2] != 2:
            raise ValueError(f"vertices must have shape (N, K, 2), got {v.shape}")
        n = v.shape[0]
        c = np.asarray(counts)
        if c.shape != (n,) or (n and not np.issubdtype(c.dtype, np.integer)):
            raise ValueError(f"counts must be {n} integers, got {counts!r}")
        c = c.astype(np.int64)
        if n and (c.min() < 3 or c.max() > v.shape[1]):
            raise ValueError(f"counts must lie in [3, {v.shape[1]}], got {c.tolist()}")
        lv = np.full(n, np.nan) if levels is None else np.asarray(levels, dtype=np.float64)
        if lv.shape != (n,):
            raise ValueError(f"levels must have shape ({n},), got shape {lv.shape}")
        if boxes is not None and (not isinstance(boxes, UncertainBoxes) or len(boxes) != n):
            raise ValueError(f"boxes must be UncertainBoxes of {n} boxes, got {boxes!r}")
        if method != "swept":
            method = HullMethod.parse(method).value
        set_ = object.__setattr__
        set_(self, "vertices", _read_only(v if v is not vertices else v.copy()))
        set_(self, "counts", _read_only(c))
        set_(self, "p", check_probability("p", p))
        set_(self, "method", method)
        set_(self, "levels", _read_only(np.array(lv)))
        set_(self, "boxes", boxes)
        set_(self, "_polygons", None)
        set_(self, "_items", {})

    def __setattr__(self, name, value):
        raise AttributeError(f"Hulls is read-only, cannot set {name!r}")

    @classmethod
    def _trusted(cls, vertices: np.ndarray, counts: np.ndarray, p: float, method: str,
                 levels: np.ndarray, boxes: UncertainBoxes | None) -> Hulls:
        """Construct from fresh arrays built here, without checks or copies."""
        h = object.__new__(cls)
        set_ = object.__setattr__
        for name, val in (("vertices", _read_only(vertices)), ("counts", _read_only(counts)),
                          ("p", p), ("method", method), ("levels", _read_only(levels)),
                          ("boxes", boxes), ("_polygons", None), ("_items", {})):
            set_(h, name, val)
        return h

    @classmethod
    def from_rings(cls, rings, p: float, method: str, levels=None,
                   boxes: UncertainBoxes | None = None, keep: np.ndarray | None = None) -> Hulls:
        """Hulls of freshly built rings: an (N, K, 2) array of closed support polygons
        (their repeated vertices, ``keep`` False or found by
        :func:`~uncertain_objects.support.distinct_vertices`, are moved to the end) or
        a sequence of (K_i, 2) rings without repeats. The rings are trusted (convex,
        counter-clockwise), as the library's own constructions are."""
        if isinstance(rings, np.ndarray):
            verts, counts = compact_rings(np.asarray(rings, dtype=np.float64), keep)
        else:
            verts, counts = pad_rings(list(rings))
        n = len(counts)
        lv = np.full(n, np.nan) if levels is None else np.array(levels, dtype=np.float64)
        return cls._trusted(verts, counts, p, method, lv, boxes)

    @classmethod
    def empty(cls, p: float, method: str, boxes: UncertainBoxes | None = None) -> Hulls:
        """No hulls (for an empty batch of boxes)."""
        return cls(np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64), p, method, None, boxes)

    # -- Sequence -----------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.vertices.shape[0])

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            n = len(self)
            if not -n <= key < n:
                raise IndexError(f"hull index {key} out of range for {n} hulls")
            i = int(key) % n
            h = self._items.get(i)
            if h is None:  # one Hull object per index, built on first use
                lev = float(self.levels[i])
                v = self.vertices[i, : self.counts[i]]
                h = Hull._make(v, self.p, self.method, None if np.isnan(lev) else lev)
                self._items[i] = h
            return h
        idx = np.atleast_1d(np.arange(len(self))[key])
        return Hulls._trusted(self.vertices[idx], self.counts[idx], self.p, self.method,
                              self.levels[idx], None if self.boxes is None else self.boxes[idx])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        return (f"Hulls(n={len(self)}, method={self.method!r}, p={self.p:g}, "
                f"max_vertices={self.vertices.shape[1]})")

    # -- vectorised geometry ------------------------------------------------------------
    @property
    def area(self) -> np.ndarray:
        """Areas (N,) [m^2] (shoelace over the padded rings)."""
        x, y = self.vertices[..., 0], self.vertices[..., 1]
        return 0.5 * (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding boxes: lower and upper corners, each (N, 2) [m]."""
        return point_bounds(self.vertices)

    def contains(self, points) -> np.ndarray:
        """Whether hull i holds all of ``points[i]`` (boundary included within the
        library's relative tolerance, as :meth:`Hull.contains`).

        Parameters
        ----------
        points : (N, P, 2): per hull, P points (a footprint's 4 corners: the footprint).

        Returns
        -------
        (N,) bool.
        """
        pts = check_finite("points", np.asarray(points, dtype=np.float64))
        if pts.ndim != 3 or pts.shape[0] != len(self) or pts.shape[2] != 2:
            raise ValueError(f"points must have shape ({len(self)}, P, 2), got {pts.shape}")
        v = self.vertices
        e = np.roll(v, -1, axis=1) - v  # (N, K, 2); padding edges are zero
        norm = np.hypot(e[..., 0], e[..., 1])
        scale = np.maximum(1.0, np.abs(v).max(axis=(1, 2)))
        rel_x = pts[:, :, None, 0] - v[:, None, :, 0]
        rel_y = pts[:, :, None, 1] - v[:, None, :, 1]
        cross = e[:, None, :, 0] * rel_y - e[:, None, :, 1] * rel_x  # (N, P, K)
        ok = cross >= -CONTAINS_RTOL * scale[:, None, None] * norm[:, None, :]
        return ok.all(axis=(1, 2))

    def polygons(self) -> np.ndarray:
        """The hulls as a numpy array (N,) of shapely Polygons (built once, then kept)."""
        if self._polygons is None:
            import shapely

            if len(self) == 0:
                polys = np.empty(0, dtype=object)
            else:
                k = self.vertices.shape[1]
                keep = np.arange(k)[None, :] < self.counts[:, None]
                flat = self.vertices[keep]
                owner = np.repeat(np.arange(len(self)), self.counts)
                polys = shapely.polygons(shapely.linearrings(flat, indices=owner))
            object.__setattr__(self, "_polygons", polys)
        return self._polygons

    def strtree(self):
        """A shapely STRtree over :meth:`polygons` (query results index these hulls)."""
        import shapely

        return shapely.STRtree(self.polygons())

    def swept(self, later: Hulls) -> Hulls:
        """Hull i of ``self`` and hull i of ``later`` together: their convex hulls (the
        area an object covers between two times, as planners check it); method
        ``"swept"``, levels the smaller of the two.

        A swept hull holds the object's footprint at each of the two times with the
        probability each of the two hulls does.
        """
        if not isinstance(later, Hulls) or len(later) != len(self):
            raise ValueError(f"later must be Hulls of {len(self)} hulls, got {later!r}")
        if len(self) == 0:
            return Hulls.empty(self.p, "swept")
        pts = np.concatenate([self.vertices, later.vertices], axis=1)
        verts, counts = convex_hulls(pts)
        return Hulls._trusted(verts, counts, self.p, "swept",
                              np.fmin(self.levels, later.levels), None)

    @staticmethod
    def swept_over(steps: Sequence[Hulls]) -> list[Hulls]:
        """``[steps[j].swept(steps[j + 1]) for j in range(len(steps) - 1)]``, the swept
        hulls of consecutive steps of the same objects, in one convex-hull computation
        (the same polygons; each batch's ``p`` and levels as :meth:`swept` gives them)."""
        if len(steps) < 2:
            return []
        n = len(steps[0])
        if n == 0 or any(not isinstance(h, Hulls) or len(h) != n for h in steps):
            return [steps[j].swept(steps[j + 1]) for j in range(len(steps) - 1)]
        v, _ = Hulls.stack_padded(steps)
        v = v.reshape(len(steps), n, v.shape[1], 2)
        verts, counts = convex_hulls(
            np.concatenate([v[:-1], v[1:]], axis=2).reshape((len(steps) - 1) * n, -1, 2))
        return [Hulls._trusted(verts[j * n:(j + 1) * n], counts[j * n:(j + 1) * n],
                               steps[j].p, "swept",
                               np.fmin(steps[j].levels, steps[j + 1].levels), None)
                for j in range(len(steps) - 1)]

    def clipped(self, normal, offsets) -> Hulls:
        """Hull i intersected with the half-plane ``normal . x >= offsets[i]``.

        For a bound the object cannot cross (a vehicle that never reverses is never
        behind where its footprint is now): a clipped hull holds the footprint whenever
        the hull does and the footprint lies in the half-plane, and is never larger. A
        hull inside its half-plane is returned as it is; one with no area left in it
        (nothing of it where the object can be) too, unclipped, so the result is never
        empty. ``normal``: (2,); ``offsets``: (N,) [m]. Method and levels are kept.

        >>> sq = Hulls(np.array([[[0, 0], [2, 0], [2, 2], [0, 2.0]]]), [4], 0.9, "joint")
        >>> sq.clipped([1.0, 0.0], [1.5]).area.round(6).tolist()
        [1.0]
        """
        nrm = check_finite("normal", np.asarray(normal, dtype=np.float64))
        if nrm.shape != (2,) or not np.any(nrm):
            raise ValueError(f"normal must be a non-zero 2-vector, got {normal!r}")
        off = check_finite("offsets", np.asarray(offsets, dtype=np.float64))
        if off.shape != (len(self),):
            raise ValueError(f"offsets must have shape ({len(self)},), got {off.shape}")
        if len(self) == 0:
            return self
        v = self.vertices  # (N, K, 2), the padded edges have zero length
        d = v @ nrm - off[:, None]  # (N, K) signed distances, >= 0 inside
        nxt, dn = np.roll(v, -1, axis=1), np.roll(d, -1, axis=1)
        inside = d >= 0
        # something outside, and some area inside (d > 0 somewhere)
        clip = ~inside.all(axis=1) & (d.max(axis=1) > 0)
        if not clip.any():
            return self
        v, d, nxt, dn, inside = v[clip], d[clip], nxt[clip], dn[clip], inside[clip]
        cross = (d > 0) & (dn < 0) | (d < 0) & (dn > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, d / (d - dn), 0.0)
        hits = v + t[..., None] * (nxt - v)
        # candidate points: inside vertices and edge crossings; the rest replaced by an
        # inside vertex of the same polygon (a repeat changes no hull)
        pts = np.concatenate([v, hits], axis=1)
        ok = np.concatenate([inside, cross], axis=1)
        first = np.argmax(inside, axis=1)
        fill = v[np.arange(len(v)), first][:, None, :]
        pts = np.where(ok[..., None], pts, fill)
        cv, cc = convex_hulls(pts)
        return self._with_rows(np.flatnonzero(clip), cv, cc)

    def stretched(self, direction, lengths) -> Hulls:
        """Hull i swept along ``direction`` by ``lengths[i]``: its Minkowski sum with the
        segment from 0 to ``lengths[i] * direction``.

        Where an object may be when it can lie anywhere up to that far along the line
        from a footprint the hull holds (a lead that may brake harder than its forecast
        lies up to its extra braking distance behind it): a stretched hull holds the
        footprint whenever the hull holds it before the displacement, and contains the
        hull. ``direction``: (2,) unit-normalised here; ``lengths``: (N,) [m], >= 0 (0
        keeps the hull). Method and levels are kept.

        >>> sq = Hulls(np.array([[[0, 0], [2, 0], [2, 2], [0, 2.0]]]), [4], 0.9, "joint")
        >>> sq.stretched([-1.0, 0.0], [3.0]).area.round(6).tolist()
        [10.0]
        """
        u = check_finite("direction", np.asarray(direction, dtype=np.float64))
        if u.shape != (2,) or not np.any(u):
            raise ValueError(f"direction must be a non-zero 2-vector, got {direction!r}")
        u = u / np.hypot(u[0], u[1])
        ln = check_finite("lengths", np.asarray(lengths, dtype=np.float64))
        if ln.shape != (len(self),):
            raise ValueError(f"lengths must have shape ({len(self)},), got {ln.shape}")
        if np.any(ln < 0):
            raise ValueError(f"lengths must be >= 0, got min {float(ln.min())!r}")
        move = ln > 0
        if not move.any():
            return self
        v = self.vertices[move]
        pts = np.concatenate([v, v + ln[move, None, None] * u], axis=1)
        cv, cc = convex_hulls(pts)
        return self._with_rows(np.flatnonzero(move), cv, cc)

    def _with_rows(self, idx: np.ndarray, verts: np.ndarray, counts: np.ndarray) -> Hulls:
        """These hulls with rows ``idx`` replaced by padded vertices (len(idx), K', 2) and
        their counts; method, levels and boxes kept."""
        k = max(verts.shape[1], self.vertices.shape[1])
        out = np.concatenate([self.vertices, np.repeat(self.vertices[:, -1:],
                              k - self.vertices.shape[1], axis=1)], axis=1)
        verts = np.concatenate([verts, np.repeat(verts[:, -1:], k - verts.shape[1], axis=1)],
                               axis=1)
        n = self.counts.copy()
        out[idx], n[idx] = verts, counts
        return Hulls._trusted(out, n, self.p, self.method, self.levels.copy(), self.boxes)

    @staticmethod
    def stack_padded(batches: Sequence[Hulls]) -> tuple[np.ndarray, np.ndarray]:
        """All hulls of several batches as one padded array (M, K, 2) and counts (M,)."""
        full = [b for b in batches if len(b)]
        if not full:
            return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
        k = max(b.vertices.shape[1] for b in full)
        parts = []
        for b in full:
            v = b.vertices
            if v.shape[1] < k:
                v = np.concatenate([v, np.repeat(v[:, -1:], k - v.shape[1], axis=1)], axis=1)
            parts.append(v)
        return np.concatenate(parts), np.concatenate([b.counts for b in full])

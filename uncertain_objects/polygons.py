"""Convex polygons in batches: convex hulls of point sets, padded (N, K, 2) rings.

Rings are counter-clockwise, padded by repeating their last vertex (the convention of
:class:`~uncertain_objects.Hulls`), frame and units those of the points [m].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Half side [m] of the square a degenerate convex hull (a point or a segment) becomes.
DEGENERATE_HALF_SIDE = 1e-3
#: Relative tolerance under which a vertex's turn counts as straight (that of
#: :func:`uncertain_objects.geometry.as_polygon`).
FLAT_REL_TOL = 1e-9


def point_bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned boxes (lo, hi), each (N, 2), of point sets (N, P, 2) such as padded
    rings [m].

    By ``reduceat`` over the flat point list: numpy reduces a middle axis of length P
    with a last axis of length 2 several times slower.
    """
    n, k = points.shape[:2]
    if n == 0 or k == 0:
        return np.zeros((n, 2)), np.zeros((n, 2))
    flat = points.reshape(n * k, 2)
    starts = np.arange(0, n * k, k)
    return np.minimum.reduceat(flat, starts, axis=0), np.maximum.reduceat(flat, starts, axis=0)


class Rings:
    """A batch of convex polygons as padded counter-clockwise rings.

    Parameters
    ----------
    vertices : (N, K, 2) [m]; polygon i is ``vertices[i, :counts[i]]``, counter-clockwise
        and convex, the rows beyond ``counts[i]`` copies of its last vertex (what
        :func:`convex_hulls` returns).
    counts : (N,) int, vertex counts (>= 3).

    The vertices are trusted (shapes and counts are checked, not each polygon):
    :class:`~uncertain_objects.CollisionChecker` takes them as they are, the fast way
    to hand it many footprints, such as a planner's swept ego sets. ``len`` is N;
    indexing with an int array or a slice gives the sub-batch.

    Examples
    --------
    >>> r = Rings(*convex_hulls(np.array([[[0, 0], [1, 0], [0, 1.0]]] * 3)))
    >>> len(r), len(r[[0, 2]]), r.counts.tolist()
    (3, 2, [3, 3, 3])
    """

    __slots__ = ("vertices", "counts")

    def __init__(self, vertices: np.ndarray, counts: np.ndarray) -> None:
        v = np.asarray(vertices, dtype=np.float64)
        c = np.asarray(counts)
        if v.ndim != 3 or v.shape[2] != 2:
            raise ValueError(f"vertices must have shape (N, K, 2), got {v.shape}")
        if c.shape != (v.shape[0],) or (len(c) and not np.issubdtype(c.dtype, np.integer)):
            raise ValueError(f"counts must be {v.shape[0]} integers, got {counts!r}")
        c = c.astype(np.int64, copy=False)
        if len(c) and (c.min() < 3 or c.max() > v.shape[1]):
            raise ValueError(f"counts must lie in [3, {v.shape[1]}], got {c.tolist()}")
        self.vertices, self.counts = v, c

    def __len__(self) -> int:
        return int(self.counts.shape[0])

    def __getitem__(self, rows) -> Rings:
        if isinstance(rows, (int, np.integer)):
            raise TypeError("index Rings with a slice or an index array (a sub-batch)")
        return Rings(self.vertices[rows], self.counts[rows])

    def __repr__(self) -> str:
        return f"Rings(n={len(self)}, max_vertices={self.vertices.shape[1]})"


def pad_rings(rings: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack rings (K_i, 2) into (N, K, 2), each padded by repeating its last vertex,
    and their vertex counts (N,)."""
    if len(rings) == 0:
        return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
    counts = np.fromiter((len(r) for r in rings), dtype=np.int64, count=len(rings))
    k = int(counts.max())
    if int(counts.min()) == k:
        return np.concatenate(rings).reshape(len(rings), k, 2).astype(np.float64), counts
    out = np.empty((len(rings), k, 2))
    for i, r in enumerate(rings):
        out[i, : len(r)] = r
        out[i, len(r):] = r[-1]
    return out, counts


def convex_hulls(point_sets: np.ndarray | Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of each point set, vectorised through shapely.

    Parameters
    ----------
    point_sets : (N, P, 2) array, or a sequence of N arrays (P_i, 2) [m].

    Returns
    -------
    vertices : (N, K, 2) counter-clockwise rings without repeated or collinear vertices,
        padded by repeating each one's last vertex; counts : (N,) vertex counts. A
        degenerate hull (a point or a segment) becomes the square of half side
        :data:`DEGENERATE_HALF_SIDE` around its points' mean.

    Examples
    --------
    >>> v, c = convex_hulls(np.array([[[0, 0], [2, 0], [1, 1], [2, 2], [0, 2.0]]]))
    >>> int(c[0]), v[0, :4].tolist()
    (4, [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
    """
    import shapely

    if isinstance(point_sets, np.ndarray):
        if point_sets.ndim != 3 or point_sets.shape[2] != 2:
            raise ValueError(f"point_sets must have shape (N, P, 2), got {point_sets.shape}")
        n, p = point_sets.shape[:2]
        coords = point_sets.reshape(n * p, 2).astype(np.float64, copy=False)
        sizes = np.full(n, p)
    else:
        n = len(point_sets)
        sizes = np.array([len(s) for s in point_sets], dtype=np.int64)
        coords = (np.concatenate([np.asarray(s, dtype=np.float64) for s in point_sets])
                  if n else np.zeros((0, 2)))
    if n == 0:
        return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
    if sizes.min() < 1:
        raise ValueError(f"point set {int(np.argmin(sizes))} is empty")
    owner = np.repeat(np.arange(n), sizes)
    # The hull of a path through the points is theirs: building linestrings makes no
    # point geometries (several times faster than multipoints); a lone point is
    # doubled to make a path of zero length.
    lone = np.flatnonzero(sizes == 1)
    if lone.size:
        line_owner = np.concatenate([owner, lone])
        order = np.argsort(line_owner, kind="stable")
        coords = np.concatenate([coords, coords[np.cumsum(sizes)[lone] - 1]])[order]
        owner = line_owner[order]
    hulls = shapely.convex_hull(shapely.linestrings(coords, indices=owner))
    is_poly = shapely.get_type_id(hulls) == 3
    poly = np.flatnonzero(is_poly)
    rings = shapely.get_exterior_ring(hulls[poly])
    ccw = shapely.is_ccw(rings)
    pts, index = shapely.get_coordinates(rings, return_index=True)
    # every ring is closed (its last point repeats its first): drop that point, reverse
    # the clockwise ones, and scatter all of them into one padded array at once
    size = np.bincount(index, minlength=poly.size) - 1
    start = np.r_[0, np.cumsum(size + 1)[:-1]]
    counts = np.full(n, 4, dtype=np.int64)
    counts[poly] = size
    k = int(counts.max())
    pos = np.arange(pts.shape[0]) - start[index]
    own = pos < size[index]
    pos = np.where(ccw[index], pos, size[index] - 1 - pos)
    out = np.empty((n, k, 2))
    out[poly[index[own]], pos[own]] = pts[own]
    if poly.size < n:
        # a point or a segment: the square of DEGENERATE_HALF_SIDE around its mean
        bad = np.flatnonzero(~is_poly)
        mean = (np.stack([np.bincount(owner, coords[:, d], minlength=n) for d in (0, 1)], 1)
                / np.bincount(owner, minlength=n)[:, None])
        square = DEGENERATE_HALF_SIDE * np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0],
                                                  [-1.0, -1.0]])
        out[bad, :4] = mean[bad, None, :] + square
    j = np.arange(k)[None, :]
    last = np.take_along_axis(out, (counts - 1)[:, None, None], axis=1)
    out = np.where((j < counts[:, None])[..., None], out, last)
    return drop_flat_vertices(out, counts)


def drop_flat_vertices(vertices: np.ndarray, counts: np.ndarray,
                       rel_tol: float = FLAT_REL_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Padded CCW rings (N, K, 2) with their counts (N,), less the vertices whose turn is
    within ``rel_tol`` of straight (cross product of the edges in and out at most
    ``rel_tol`` times their lengths' product), in one pass over all rows, as
    :func:`~uncertain_objects.geometry.as_polygon` drops them; a row keeps at least
    three vertices. Shapely's hull keeps such vertices (points along a slight arc, as
    a swept footprint's), and every polygon check would otherwise drop them one
    polygon at a time.
    """
    n, k = vertices.shape[:2]
    if n == 0:
        return vertices, counts
    j = np.arange(k)[None, :]
    c = counts[:, None]
    nxt = np.where(j + 1 < c, j + 1, 0)
    prv = np.where(j >= 1, j - 1, c - 1)
    v = vertices
    e = np.take_along_axis(v, nxt[..., None], axis=1) - v
    e_in = v - np.take_along_axis(v, prv[..., None], axis=1)
    cross = e_in[..., 0] * e[..., 1] - e_in[..., 1] * e[..., 0]
    tol = rel_tol * np.sqrt((e_in * e_in).sum(axis=2) * (e * e).sum(axis=2))
    flat = (j < c) & ~(cross > tol)
    flat &= (counts - flat.sum(axis=1) >= 3)[:, None]
    if not flat.any():
        return vertices, counts
    keep = (j < c) & ~flat
    order = np.argsort(~keep, axis=1, kind="stable")
    v = np.take_along_axis(v, order[..., None], axis=1)
    new = keep.sum(axis=1)
    last = np.take_along_axis(v, (new - 1)[:, None, None], axis=1)
    return np.where((j < new[:, None])[..., None], v, last), new

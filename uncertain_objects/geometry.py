"""Convex polygon normalisation, exact 2-D signed distance and batched intersection tests.

Every polygon the library checks goes through :func:`as_polygon` first: a ``Hull``
(anything with a ``.vertices`` attribute), a shapely ``Polygon`` or a ``(K, 2)`` array of
vertices becomes a ``(K, 2)`` float64 array of the vertices of a convex polygon in
counter-clockwise order, without repeated or collinear vertices. Coordinates are in
metres in whatever 2-D frame the caller uses (the sensor frame in this library).

The signed distance is computed here, not taken from python-fcl: for two convex
polygons it is the exact Euclidean distance when they are apart and minus the
penetration depth (the length of the minimum translation that separates them) when
they overlap. Both follow from the edge normals of the two polygons (the separating
axis theorem): in 2-D the Minkowski difference of two convex polygons has only their
edge normals as face normals, so the smallest overlap over those axes is the exact
penetration depth.
"""

from __future__ import annotations

import numpy as np

from uncertain_objects.polygons import FLAT_REL_TOL

# Relative tolerance for collinearity and convexity tests, scaled by the polygon size.
_REL_TOL = FLAT_REL_TOL


def _is_hull(obj: object) -> bool:
    """Whether obj is a confidence hull (imported late: hull.py builds on this module)."""
    if getattr(obj, "vertices", None) is None:
        return False
    from uncertain_objects.hull import Hull

    return isinstance(obj, Hull)


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _to_vertex_array(obj: object, name: str) -> np.ndarray:
    """Raw vertices of a shapely Polygon, an object with ``.vertices`` or an array-like."""
    vertices = getattr(obj, "vertices", None)
    if vertices is not None and not callable(vertices):
        obj = vertices
    geom_type = getattr(obj, "geom_type", None)
    if geom_type is not None:
        if geom_type != "Polygon":
            raise ValueError(f"{name} must be a convex Polygon, got a shapely {geom_type}")
        if obj.is_empty:
            raise ValueError(f"{name} is an empty polygon: {_describe(obj)}")
        if len(obj.interiors) > 0:
            raise ValueError(f"{name} must be a convex polygon without holes, got {obj.wkt}")
        coords = np.asarray(obj.exterior.coords, dtype=np.float64)[:, :2]
        return coords[:-1] if len(coords) > 1 else coords
    try:
        return np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a Hull, a shapely Polygon or (K, 2) vertices, got {_describe(obj)}"
        ) from None


def as_polygon(obj: object, name: str = "polygon") -> np.ndarray:
    """Validate and normalise a convex polygon.

    Parameters
    ----------
    obj : Hull, shapely.Polygon or array_like, shape (K, 2)
        The polygon [m]. Vertices may be in either orientation and may repeat the first
        vertex at the end; repeated and collinear vertices are dropped. A ``Hull``'s
        vertices are counter-clockwise and convex by its contract and are only checked
        for shape and finiteness.
    name : str
        Name used in error messages (for example ``"ego"``).

    Returns
    -------
    numpy.ndarray, shape (K, 2)
        Vertices of the convex polygon, counter-clockwise, float64, K >= 3.

    Raises
    ------
    ValueError
        If the input has the wrong shape, holds NaN or inf, has fewer than three distinct
        points, is collinear or of zero area, or is not convex in the order given.

    Examples
    --------
    >>> as_polygon([[0, 0], [0, 1], [1, 1], [1, 0]]).tolist()  # clockwise in, CCW out
    [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]
    """
    if _is_hull(obj):
        # A Hull's vertices are CCW, convex and free of repeats by its contract.
        v = np.asarray(obj.vertices, dtype=np.float64)
        if v.ndim == 2 and v.shape[1] == 2 and len(v) >= 3 and np.isfinite(v).all():
            return v
        raise ValueError(f"{name}.vertices must be finite with shape (K >= 3, 2), got {v!r}")
    v = _to_vertex_array(obj, name)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2), got shape {v.shape}")
    if not np.isfinite(v).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(v))[0])
        raise ValueError(f"{name} must be finite, got {v[idx]!r} at index {idx}")
    if len(v) < 3:
        raise ValueError(f"{name} is degenerate: a polygon needs >= 3 vertices, got {len(v)}")
    e = np.concatenate((v[1:], v[:1])) - v  # edge i runs from vertex i to vertex i + 1
    keep = (e != 0.0).any(axis=1)  # drop repeated vertices (cyclically)
    if not keep.all():
        v = v[keep]
        if len(v) < 3:
            raise ValueError(
                f"{name} is degenerate: fewer than 3 distinct vertices in {v.tolist()}"
            )
        e = np.concatenate((v[1:], v[:1])) - v
    scale = float(np.abs(e).max())
    area2 = float(np.sum(v[:, 0] * e[:, 1] - v[:, 1] * e[:, 0]))
    if abs(area2) <= _REL_TOL * scale * scale:
        raise ValueError(f"{name} is degenerate (collinear or zero area): {v.tolist()}")
    if area2 < 0:
        v = v[::-1]
        e = np.concatenate((v[1:], v[:1])) - v
    e_in = np.concatenate((e[-1:], e[:-1]))
    # Turn at each vertex: cross(incoming edge, outgoing edge) >= 0 for a convex CCW polygon.
    cross = e_in[:, 0] * e[:, 1] - e_in[:, 1] * e[:, 0]
    tol = _REL_TOL * np.sqrt((e_in * e_in).sum(axis=1) * (e * e).sum(axis=1))
    if (cross < -tol).any():
        raise ValueError(f"{name} must be a convex polygon, got vertices {v.tolist()}")
    corner = cross > tol
    if not corner.all():  # drop collinear vertices
        v = v[corner]
        e = e[corner]
    # Only left turns, yet not convex if it winds more than once (a star): the outgoing
    # edge directions of a convex polygon wrap around exactly once.
    angles = np.arctan2(e[:, 1], e[:, 0])
    if np.count_nonzero(np.concatenate((angles[1:], angles[:1])) < angles) > 1:
        raise ValueError(f"{name} must be a simple convex polygon, got vertices {v.tolist()}")
    return np.ascontiguousarray(v, dtype=np.float64)


def as_polygons(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch fast path of :func:`as_polygon` for polygons of one vertex count.

    Parameters
    ----------
    v : array_like, shape (N, K, 2)
        Candidate polygons [m], either orientation.

    Returns
    -------
    polygons : numpy.ndarray, shape (N, K, 2)
        Row i equals ``as_polygon(v[i])`` wherever ``ok[i]``.
    ok : numpy.ndarray of bool, shape (N,)
        Rows that are finite, strictly convex (no repeated or collinear vertices) and
        wind once, with a margin over :func:`as_polygon`'s tolerances so that both
        decide alike; the other rows must go through :func:`as_polygon`, which
        normalises them or says what is wrong.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 3 or v.shape[2] != 2:
        raise ValueError(f"polygons must have shape (N, K, 2), got shape {v.shape}")
    n, k = v.shape[:2]
    if n == 0 or k < 3:
        return v, np.zeros(n, dtype=bool)
    finite = np.isfinite(v).all(axis=(1, 2))
    if not finite.all():
        v = np.where(finite[:, None, None], v, 0.0)
    e = np.concatenate((v[:, 1:], v[:, :1]), axis=1) - v
    scale = np.abs(e).max(axis=(1, 2))
    area2 = (v[..., 0] * e[..., 1] - v[..., 1] * e[..., 0]).sum(axis=1)
    ok = finite & (np.abs(area2) > 4.0 * _REL_TOL * scale * scale)
    cw = area2 < 0
    if cw.any():
        v = np.where(cw[:, None, None], v[:, ::-1], v)
        e = np.concatenate((v[:, 1:], v[:, :1]), axis=1) - v
    e_in = np.concatenate((e[:, -1:], e[:, :-1]), axis=1)
    cross = e_in[..., 0] * e[..., 1] - e_in[..., 1] * e[..., 0]
    e2 = e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1]  # not .sum(axis=2): slow for 2
    e2_in = np.concatenate((e2[:, -1:], e2[:, :-1]), axis=1)
    tol = _REL_TOL * np.sqrt(e2_in * e2)
    # Strict corners (no repeated vertex either: a zero edge gives cross = tol = 0).
    ok &= (cross > 4.0 * tol).all(axis=1) & (tol > 0).all(axis=1)
    angles = np.arctan2(e[..., 1], e[..., 0])
    turns = np.count_nonzero(np.concatenate((angles[:, 1:], angles[:, :1]), axis=1) < angles,
                             axis=1)
    ok &= turns <= 1
    return np.ascontiguousarray(v), ok


def convex_hull_points(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of a 2-D point set (Andrew's monotone chain).

    Parameters
    ----------
    points : array_like, shape (M, 2)
        Points [m], any order; M >= 3 and not all collinear.

    Returns
    -------
    numpy.ndarray, shape (K, 2)
        Hull vertices, counter-clockwise, without collinear vertices.
    """
    p = np.unique(np.asarray(points, dtype=np.float64), axis=0)  # sorted by x, then y
    if len(p) < 3:
        raise ValueError(f"points are degenerate: fewer than 3 distinct points in {p.tolist()}")

    def half(seq: np.ndarray) -> list:
        out: list = []
        for q in seq:
            while len(out) >= 2:
                o, a = out[-2], out[-1]
                if (a[0] - o[0]) * (q[1] - o[1]) - (a[1] - o[1]) * (q[0] - o[0]) > 0:
                    break
                out.pop()
            out.append(q)
        return out

    lower = half(p)
    upper = half(p[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    return as_polygon(hull, "points")


def edge_normals(v: np.ndarray) -> np.ndarray:
    """Unit outward normals of the edges of CCW polygons.

    Parameters
    ----------
    v : numpy.ndarray, shape (..., K, 2)
        Counter-clockwise vertices; edge i runs from vertex i to vertex i + 1.

    Returns
    -------
    numpy.ndarray, shape (..., K, 2)
    """
    e = np.roll(v, -1, axis=-2) - v
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _point_segment_distance(points: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Distance from each point (M, 2) to the boundary segments of polygon v (K, 2): (M, K)."""
    a = v
    b = np.roll(v, -1, axis=0)
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("mkd,kd->mk", ap, ab) / np.einsum("kd,kd->k", ab, ab), 0.0, 1.0)
    d = ap - t[..., None] * ab[None, :, :]
    return np.sqrt(np.einsum("mkd,mkd->mk", d, d))


def max_separation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest gap between two CCW convex polygons over both polygons' edge normals [m].

    Positive: the polygons are apart (a lower bound of their distance). Zero: touching.
    Negative: they overlap by minus this value along the best axis, which for convex
    polygons is exactly the penetration depth.
    """
    na = edge_normals(a)
    nb = edge_normals(b)
    # Axes of a: gap = min over b of n.b - max over a of n.a (the edge's own offset).
    gap_a = (na @ b.T).min(axis=1) - np.einsum("kd,kd->k", na, a)
    gap_b = (nb @ a.T).min(axis=1) - np.einsum("kd,kd->k", nb, b)
    return float(max(gap_a.max(), gap_b.max()))


def signed_distance(a: object, b: object) -> float:
    """Signed 2-D distance between two convex polygons [m].

    Parameters
    ----------
    a, b : Hull, shapely.Polygon or array_like, shape (K, 2)
        Convex polygons [m], same frame.

    Returns
    -------
    float
        The Euclidean distance when the polygons are apart, 0 when they touch, and minus
        the penetration depth (the shortest translation that separates them) when they
        overlap.

    Examples
    --------
    >>> sq = [[0, 0], [1, 0], [1, 1], [0, 1]]
    >>> signed_distance(sq, [[0, 3], [1, 3], [1, 4], [0, 4]])
    2.0
    >>> signed_distance(sq, [[0.75, 0], [1.75, 0], [1.75, 1], [0.75, 1]])
    -0.25
    """
    pa = as_polygon(a, "a")
    pb = as_polygon(b, "b")
    sep = max_separation(pa, pb)
    if sep < 0.0:
        return sep
    d = min(_point_segment_distance(pa, pb).min(), _point_segment_distance(pb, pa).min())
    return float(d)


def _running_extrema(xs: np.ndarray, ys: np.ndarray, nx, ny) -> tuple[np.ndarray, np.ndarray]:
    """Min and max over vertices of ``x nx + y ny``; xs, ys (M, N) vertex-major."""
    lo = hi = xs[0] * nx + ys[0] * ny
    for m in range(1, len(xs)):
        v = xs[m] * nx + ys[m] * ny
        lo = np.minimum(lo, v)
        hi = np.maximum(hi, v)
    return lo, hi


def intersects_many(poly: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Separating-axis test of one convex polygon against many, all at once.

    Parameters
    ----------
    poly : numpy.ndarray, shape (K, 2)
        A normalised convex polygon (see :func:`as_polygon`) [m].
    others : numpy.ndarray, shape (N, M, 2)
        N convex polygons with M vertices each, in either orientation (for example
        sampled footprint corners) [m].

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        True where the polygons meet (touching counts as meeting).

    Notes
    -----
    Works on vertex-major (M, N) coordinate rows so every operation is a long
    contiguous vector operation; the cost is O(N (K + M) (K + M)) with small constants.
    """
    poly = np.asarray(poly, dtype=np.float64)
    others = np.asarray(others, dtype=np.float64)
    if others.ndim != 3 or others.shape[2] != 2:
        raise ValueError(f"others must have shape (N, M, 2), got {others.shape}")
    n, m_count = others.shape[:2]
    if n == 0:
        return np.zeros(0, dtype=bool)
    xs = np.ascontiguousarray(others[:, :, 0].T)
    ys = np.ascontiguousarray(others[:, :, 1].T)
    separated = np.zeros(n, dtype=bool)
    # Axes of poly: its edge normals; poly's own extent along each is a constant.
    e = np.roll(poly, -1, axis=0) - poly
    normals = np.column_stack([e[:, 1], -e[:, 0]])
    proj = poly @ normals.T  # (vertices, axes)
    p_lo, p_hi = proj.min(axis=0), proj.max(axis=0)
    for k in range(len(poly)):
        lo, hi = _running_extrema(xs, ys, normals[k, 0], normals[k, 1])
        separated |= (lo > p_hi[k]) | (hi < p_lo[k])
    # Axes of the others: edge normals, one (N,) vector pair per edge.
    px, py = poly[:, 0], poly[:, 1]
    for m in range(m_count):
        m2 = (m + 1) % m_count
        nx = ys[m2] - ys[m]
        ny = xs[m] - xs[m2]
        lo, hi = _running_extrema(xs, ys, nx, ny)
        if len(poly) <= 16:
            q_lo, q_hi = _running_extrema(px[:, None], py[:, None], nx, ny)
        else:
            q = np.outer(nx, px) + np.outer(ny, py)
            q_lo, q_hi = q.min(axis=1), q.max(axis=1)
        separated |= (q_lo > hi) | (q_hi < lo)
    return ~separated


def max_separation_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise :func:`max_separation` of polygon batches [m].

    Parameters
    ----------
    a : numpy.ndarray, shape (B, Ka, 2)
    b : numpy.ndarray, shape (B, Kb, 2)
        Counter-clockwise convex polygons; repeated vertices (zero-length edges, for
        example padding) are allowed and ignored as axes.

    Returns
    -------
    numpy.ndarray, shape (B,)
        Positive where row i's polygons are apart (a lower bound of their distance),
        zero or negative where they touch or overlap.

    Every axis is tested against both polygons' full extents along it (the maximum over
    all of p's vertices, not the edge's own offset), so the gap stays a lower bound of
    the distance even for the normal of a round-off-length edge, whose direction is
    arbitrary.
    """

    def gaps(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        nx, ny, ok = _unit_edge_normals(p)
        own = _extent_max(nx, ny, p)
        qx, qy = q[:, None, :, 0], q[:, None, :, 1]
        if q.shape[1] <= 8:  # running minimum: reductions over tiny axes are slow
            other = nx * qx[..., 0] + ny * qy[..., 0]
            for j in range(1, q.shape[1]):
                other = np.minimum(other, nx * qx[..., j] + ny * qy[..., j])
        else:
            other = (nx[..., None] * qx + ny[..., None] * qy).min(axis=2)
        return np.where(ok, other - own, -np.inf).max(axis=1)

    return np.maximum(gaps(a, b), gaps(b, a))


def _unit_edge_normals(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outward unit normals (nx, ny), each (B, K), of the edges of CCW rings p (B, K, 2),
    and a mask of the edges of non-zero length (their normals are left as (0, 0))."""
    e = np.concatenate((p[:, 1:], p[:, :1]), axis=1) - p
    nx, ny = e[..., 1], -e[..., 0]
    length = np.sqrt(nx * nx + ny * ny)
    ok = length > 0
    safe = np.where(ok, length, 1.0)
    return nx / safe, ny / safe, ok


def _extent_max(nx: np.ndarray, ny: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``max over p's vertices of n . v`` for axes (B, J) and polygons p (B, K, 2)."""
    px, py = p[:, None, :, 0], p[:, None, :, 1]
    if p.shape[1] <= 8:
        out = nx * px[..., 0] + ny * py[..., 0]
        for j in range(1, p.shape[1]):
            out = np.maximum(out, nx * px[..., j] + ny * py[..., j])
        return out
    return (nx[..., None] * px + ny[..., None] * py).max(axis=2)


def halfplane_separation(ego: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                         vertices: np.ndarray) -> np.ndarray:
    """Row-wise gap between convex polygons and convex sets given as half-planes [m].

    Parameters
    ----------
    ego : numpy.ndarray, shape (B, Ke, 2)
        Counter-clockwise convex polygons (repeated vertices, as padding, allowed).
    normals : numpy.ndarray, shape (B, K, 2)
        Unit outward normals of the other set's half-planes ``{x : n_j . x <= offset_j}``.
    offsets : numpy.ndarray, shape (B, K)
    vertices : numpy.ndarray, shape (B, K, 2)
        Points whose convex hull holds the other set (its vertices; repeats allowed).

    Returns
    -------
    numpy.ndarray, shape (B,)
        The largest gap over the half-planes' normals and the ego's edge normals: a
        lower bound of the distance where positive (every tested axis is a valid
        separating axis whatever its origin), the exact separation of the two polygons
        otherwise. Non-finite rows give NaN, which compares as not apart.
    """
    ex, ey = ego[:, None, :, 0], ego[:, None, :, 1]
    nx, ny = normals[..., 0], normals[..., 1]
    near = (nx[..., None] * ex + ny[..., None] * ey).min(axis=2)  # (B, K)
    gap_set = (near - offsets).max(axis=1)
    mx, my, ok = _unit_edge_normals(ego)
    own = _extent_max(mx, my, ego)
    vx, vy = vertices[:, None, :, 0], vertices[:, None, :, 1]
    other = (mx[..., None] * vx + my[..., None] * vy).min(axis=2)
    gap_ego = np.where(ok, other - own, -np.inf).max(axis=1)
    out = np.maximum(gap_set, gap_ego)
    finite = np.isfinite(offsets).all(axis=1) & np.isfinite(vertices).all(axis=(1, 2))
    return np.where(finite, out, np.nan)


def meet_many(a: np.ndarray, b: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """Row-wise separating-axis intersection test of polygon batches.

    Parameters
    ----------
    a : numpy.ndarray, shape (B, Ka, 2)
    b : numpy.ndarray, shape (B, Kb, 2)
        Counter-clockwise convex polygons [m]; repeated vertices (padding) are allowed.
    rtol : float
        Gaps up to ``rtol`` times the pair's coordinate scale count as touching.

    Returns
    -------
    numpy.ndarray of bool, shape (B,)
        True where row i's polygons overlap or touch. The same decision as
        ``max_separation_many(a, b) <= rtol * scale`` without normalising the axes.
    """
    scale = 1.0 + np.maximum(np.abs(a).max(axis=(1, 2)), np.abs(b).max(axis=(1, 2)))
    tol2 = (rtol * scale) ** 2
    # An edge vector carries round-off up to eps |v| per coordinate, which turns its
    # normal by up to 2 eps |v| / L for an edge of length L; along the turned normal the
    # polygon may reach past the edge's own offset by that angle times its diameter
    # (<= 2 sqrt(2) scale). Times |n| = L that is a constant per row: ``slack``, so that
    # round-off-length edges (support polygons where two lines meet in one vertex)
    # cannot separate.
    slack = 8.0 * np.finfo(float).eps * scale * scale

    def separated(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        e = np.concatenate((p[:, 1:], p[:, :1]), axis=1) - p
        nx, ny = e[..., 1], -e[..., 0]  # outward, not normalised
        own = nx * p[..., 0] + ny * p[..., 1]
        qx, qy = q[:, None, :, 0], q[:, None, :, 1]
        if q.shape[1] <= 8:
            gap = nx * qx[..., 0] + ny * qy[..., 0]
            for j in range(1, q.shape[1]):
                gap = np.minimum(gap, nx * qx[..., j] + ny * qy[..., j])
        else:
            gap = (nx[..., None] * qx + ny[..., None] * qy).min(axis=2)
        gap -= own + slack[:, None]
        # gap / |n| > tol, squared; zero-length edges (n = 0) never separate.
        return ((gap > 0) & (gap * gap > tol2[:, None] * (nx * nx + ny * ny))).any(axis=1)

    return ~(separated(a, b) | separated(b, a))


def swept_polygon(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Convex hull of two footprints: the area a convex body covers moving from a to b.

    Exact for a translation between the two poses; for a turn it is the convex hull of
    the two poses, which holds the body at both ends (callers sample densely enough that
    the heading changes little per step).
    """
    return convex_hull_points(np.vstack([a, b]))

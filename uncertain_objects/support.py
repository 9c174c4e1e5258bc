"""Support-function geometry shared by the hull methods: direction grids, circumscribed
polygons from support values, convex hulls, point-in-polygon tests. Sensor frame, metres.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

# Relative tolerance of containment tests (times the polygon's size scale).
CONTAINS_RTOL = 1e-9


def directions(phi0: np.ndarray, k: int) -> np.ndarray:
    """Normal angles (N, k) [rad]: ``phi0 + 2 pi j / k``, ascending; k a multiple of 4,
    so the faces of a box at heading phi0 are among them."""
    if k < 8 or k % 4:
        raise ValueError(f"n_directions must be a multiple of 4 and >= 8, got {k!r}")
    return np.asarray(phi0, dtype=np.float64)[:, None] + (2 * np.pi / k) * np.arange(k)


def rotating_box_support(psi, phi_c, delta, length, width) -> np.ndarray:
    """Support of the union of ``length x width`` boxes centred at 0, turned over
    ``[phi_c - delta, phi_c + delta]``, in normal directions ``psi``.

    A corner at angle ``phi + gamma`` (radius ``r = hypot(l, w) / 2``) has support
    ``r cos(psi - phi - gamma)``; maximised over the heading interval this is r when the
    interval reaches the peak, i.e. ``cos(psi - phi_c - gamma) >= cos(delta)``, and the
    value at an end of the interval otherwise. So the support is r when some corner
    peaks inside the interval, else the larger of the box's own support
    ``l/2 |cos a| + w/2 |sin a|`` at the two ends ``a = psi - phi_c -+ delta`` (closed
    form, no sampling of headings). Broadcasting: psi (N, K), the rest (N,).
    """
    a = psi - phi_c[:, None]
    ca, sa = np.cos(a), np.sin(a)
    hl, hw = (0.5 * length)[:, None], (0.5 * width)[:, None]
    r = np.hypot(hl, hw)
    cg, sg = hl / np.maximum(r, 1e-300), hw / np.maximum(r, 1e-300)
    cd, sd = np.cos(delta)[:, None], np.sin(delta)[:, None]
    peak = np.maximum(np.abs(ca * cg + sa * sg), np.abs(ca * cg - sa * sg)) >= cd
    c1, s1 = ca * cd + sa * sd, sa * cd - ca * sd  # a - delta
    c2, s2 = ca * cd - sa * sd, sa * cd + ca * sd  # a + delta
    ends = np.maximum(hl * np.abs(c1) + hw * np.abs(s1), hl * np.abs(c2) + hw * np.abs(s2))
    return np.where(peak, r, ends)


@lru_cache(maxsize=32)
def grid_tables(k: int) -> tuple[np.ndarray, np.ndarray]:
    """``cos`` and ``sin`` (k,) of the grid angles ``2 pi j / k`` relative to the anchor,
    exact at the quarter turns (k a multiple of 4), read-only."""
    a = (2 * np.pi / k) * np.arange(k)
    c, s = np.cos(a), np.sin(a)
    q = k // 4
    c[[0, q, 2 * q, 3 * q]] = [1.0, 0.0, -1.0, 0.0]
    s[[0, q, 2 * q, 3 * q]] = [0.0, 1.0, 0.0, -1.0]
    c.setflags(write=False)
    s.setflags(write=False)
    return c, s


@lru_cache(maxsize=32)
def _grid_line_tables(k: int):
    """Coefficients (k,) of the intersection of grid lines j and j + 1 in the anchor's
    frame: ``x = h_j a_x - h_{j+1} b_x``, ``y = h_{j+1} a_y - h_j b_y``."""
    c, s = grid_tables(k)
    c1, s1 = np.roll(c, -1), np.roll(s, -1)
    det = c * s1 - s * c1
    return s1 / det, s / det, c / det, c1 / det


def rotating_box_support_grid(k: int, offset, delta, length, width,
                              count: int | None = None) -> np.ndarray:
    """:func:`rotating_box_support` on the grid ``psi = phi0 + 2 pi j / k`` (N, k), with
    ``offset = phi0 - phi_c`` (N,): the same closed form, its angles by the addition
    theorem from per-object sines and cosines. ``count``: only the first count
    directions (N, count)."""
    c, s = grid_tables(k)
    if count is not None:
        c, s = c[:count], s[:count]
    hl, hw = 0.5 * length, 0.5 * width
    r = np.hypot(hl, hw)
    gam = np.arctan2(hw, hl)  # the corner's angle from the box axis
    cd = np.cos(delta)
    # a corner peaks in the interval: |cos(a -+ gamma)| >= cos(delta), a = grid + offset
    peak = None
    for g in (-gam, gam):
        ang = offset + g
        t = np.multiply.outer(np.cos(ang), c)
        t -= np.multiply.outer(np.sin(ang), s)
        np.abs(t, out=t)
        hit = t >= cd[:, None]
        peak = hit if peak is None else np.logical_or(peak, hit, out=peak)
    # else the box's own support at the two ends a -+ delta
    ends = None
    for e in (offset - delta, offset + delta):
        ce, se = np.cos(e), np.sin(e)
        u = np.multiply.outer(hl * ce, c)
        u -= np.multiply.outer(hl * se, s)
        np.abs(u, out=u)
        v = np.multiply.outer(hw * ce, s)
        v += np.multiply.outer(hw * se, c)
        np.abs(v, out=v)
        u += v
        ends = u if ends is None else np.maximum(ends, u, out=ends)
    np.copyto(ends, np.broadcast_to(r[:, None], ends.shape), where=peak)
    return ends


def polygon_from_grid_support(phi0, centre, h: np.ndarray) -> np.ndarray:
    """Vertices (N, k, 2) of the intersection of the half-planes
    ``n(psi_j) . (x - centre) <= h_j`` on the grid ``psi = phi0 + 2 pi j / k``.

    The same construction as :func:`polygon_from_support`, solved in the frame turned
    by phi0 about the centre (N, 2) and turned back, so the grid's sines and cosines are
    shared by all objects. Counter-clockwise.
    """
    return np.stack(grid_polygon_xy(phi0, centre, h), axis=-1)


def grid_polygon_xy(phi0, centre, h: np.ndarray, symmetric: bool = False):
    """:func:`polygon_from_grid_support` as the vertices' coordinates x, y (N, k).

    With ``symmetric``, h (N, k / 2) is the first half of a centrally symmetric support
    (``h_{j + k/2} = h_j``): the ring is then symmetric about the centre, vertex
    ``j + k/2`` the reflection of vertex j, and only half of it is solved.
    """
    m = h.shape[1]
    k = 2 * m if symmetric else m
    a_x, b_x, a_y, b_y = (t[:m] for t in _grid_line_tables(k))
    h1 = np.empty(h.shape)
    h1[:, :-1] = h[:, 1:]
    h1[:, -1] = h[:, 0]  # with symmetric: h_{k/2} = h_0
    xl = h * a_x
    xl -= h1 * b_x
    yl = np.multiply(h1, a_y, out=h1)
    yl -= h * b_y
    c0, s0 = np.cos(phi0)[:, None], np.sin(phi0)[:, None]
    rx = c0 * xl
    rx -= s0 * yl
    ry = np.multiply(s0, xl, out=xl)
    ry += c0 * yl
    cx, cy = centre[:, 0, None], centre[:, 1, None]
    if not symmetric:
        rx += cx
        ry += cy
        return rx, ry
    x, y = np.empty((len(h), k)), np.empty((len(h), k))
    np.add(cx, rx, out=x[:, :m])
    np.subtract(cx, rx, out=x[:, m:])
    np.add(cy, ry, out=y[:, :m])
    np.subtract(cy, ry, out=y[:, m:])
    return x, y


def polygon_from_support(psi: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Vertices (N, K, 2) of the intersection of half-planes ``n(psi_j) . x <= h_j``.

    ``psi`` (N, K) ascending, consecutive gaps below pi, each half-plane tangent to
    one convex set (support values), so consecutive lines meet at the vertices
    (zero-length edges give repeated vertices). Counter-clockwise.
    """
    c0, s0 = np.cos(psi), np.sin(psi)
    c1, s1 = np.roll(c0, -1, axis=1), np.roll(s0, -1, axis=1)
    h1 = np.roll(h, -1, axis=1)
    det = c0 * s1 - s0 * c1
    x = (h * s1 - h1 * s0) / det
    y = (c0 * h1 - c1 * h) / det
    return np.stack([x, y], axis=-1)


def distinct_vertices(v: np.ndarray) -> np.ndarray:
    """Mask (N, K) of the vertices of closed rings (N, K, 2) that differ from their
    predecessor by more than ``1e-12`` times the ring's size (the rest are the repeated
    vertices of zero-length support-polygon edges)."""
    return distinct_xy(v[:, :, 0], v[:, :, 1])


def distinct_xy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`distinct_vertices` of rings given by their coordinates x, y (N, K)."""
    scale = np.maximum(np.maximum(np.abs(x).max(axis=1), np.abs(y).max(axis=1)), 1.0)
    d = np.empty(x.shape)
    np.subtract(x[:, 1:], x[:, :-1], out=d[:, 1:])
    np.subtract(x[:, :1], x[:, -1:], out=d[:, :1])
    np.abs(d, out=d)
    e = np.empty(y.shape)
    np.subtract(y[:, 1:], y[:, :-1], out=e[:, 1:])
    np.subtract(y[:, :1], y[:, -1:], out=e[:, :1])
    np.abs(e, out=e)
    np.maximum(d, e, out=d)
    keep = d > (1e-12 * scale)[:, None]
    keep[~keep.any(axis=1), 0] = True
    return keep


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (K, 2), counter-clockwise, of points (M, 2) (monotone chain; robust to
    duplicate and collinear points, which it drops)."""
    pts = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def polygon_area(v: np.ndarray) -> float:
    """Signed area [m^2] of a ring (K, 2) (positive: counter-clockwise); computed on the
    ring scaled to unit size, so that rings near float range give their area (or inf),
    not NaN."""
    scale = float(np.abs(v).max()) if v.size else 0.0
    if not 0.0 < scale < np.inf:
        return 0.0 if scale == 0.0 else float("nan")
    x, y = v[:, 0] / scale, v[:, 1] / scale
    unit = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    with np.errstate(over="ignore"):
        return float(unit * scale * scale)


def points_in_convex(v: np.ndarray, points: np.ndarray, rtol: float = CONTAINS_RTOL) -> np.ndarray:
    """Whether points (..., 2) lie in the convex counter-clockwise polygon v (K, 2),
    boundary included within ``rtol`` times the polygon's size."""
    e = np.roll(v, -1, axis=0) - v  # (K, 2)
    scale = max(1.0, float(np.abs(v).max()))
    norm = np.hypot(e[:, 0], e[:, 1])
    ok = norm > 0
    e, v0, norm = e[ok], v[ok], norm[ok]
    p = np.asarray(points, dtype=np.float64)[..., None, :]
    cr = e[:, 0] * (p[..., 1] - v0[:, 1]) - e[:, 1] * (p[..., 0] - v0[:, 0])
    return (cr >= -rtol * scale * norm).all(axis=-1)

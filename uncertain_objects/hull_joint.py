"""The ``joint`` confidence hull: a product region with proven coverage, vectorised.

For level p the parameter groups with non-zero variance (position, extent, heading;
``g`` of them) each get ``p^(1/g)`` by default, or any fixed shares of ``log p``
(``weights``); a zero-variance group is a single point and needs no share. The rule is
fixed per object and non-decreasing in p, so the hulls nest and bisection over p is
valid:

- position: the Mahalanobis ellipse of (x, y) at ``chi2_2 = -2 ln(1 - p_pos)``;
- extent: in general the box ``|log l - mu_l| <= z sigma_l``, ``|log w - mu_w| <= z
  sigma_w`` with ``z = Phi^-1((1 + sqrt(p_ext)) / 2)`` (two slabs, each holding
  ``sqrt(p_ext)``); when log l and log w are uncorrelated with each other and with
  every other parameter, the one-sided bounds ``z = Phi^-1(sqrt(p_ext))`` (exact
  product). Only the upper corner ``(l_u, w_u)`` matters: a smaller box with the same
  centre and heading lies inside a larger one. Extents are never capped: where a set
  reaches beyond float range, :func:`joint_rings` refuses with a ValueError naming the
  field, and the bound counts the hull as meeting every ego (``docs/design.md``);
- heading: in general the Mahalanobis ellipse of ``(sin 2phi, cos 2phi)`` at
  ``-2 ln(1 - p_rot)``, whose rays from the origin span the tangent interval (solved
  without inverting the covariance: a ray along unit d meets the ellipse iff
  ``d' (tr(M) I - M) d <= 0`` with ``M = m m' - r^2 S``, so singular covariances need
  no special case); the origin inside, or within ``1e-12`` relative, gives every
  rotation. When the heading pair is uncorrelated with every other parameter, the
  exact interval of the projected normal centred on the mean angle (its mass from the
  bivariate normal CDF of the wedge, via Owen's T, counted as its value minus a bound
  on its numerical error; the smallest point of a fine grid
  that holds the target, found by Newton's method and verified on the grid, see
  :func:`~uncertain_objects.heading_wedge.wedge_half_width`) is used.

What is proven is the construction; its floating-point evaluation is charged for
round-off where it matters (the heading masses carry an error bound, the bound's
separation tests a relative margin of 1e-12), with Owen's T's own accuracy taken from a
comparison with mpmath (see :mod:`uncertain_objects.heading_wedge`), not from a proof.

All sets are symmetric and convex about the mean except the one-sided and wedge sets,
which are used only for groups independent of the rest; by the Gaussian correlation
inequality (Royen 2014) the product of the group probabilities is a lower bound on the
joint one for any covariance. The hull is the Minkowski sum of the position ellipse and
the union of the ``l_u x w_u`` box over the heading interval, circumscribed by the
half-planes of its support function in K directions anchored at the mean heading (the
box's face normals among them, so zero variance gives the box itself). Circumscribing
only adds area, so coverage is kept. The directions are evenly spaced from the anchor,
so :func:`joint_vertices` works in each object's frame turned by the mean heading, with
the grid's sines and cosines shared by all objects (the same support values as
:func:`joint_support`, to round-off).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from uncertain_objects.heading_wedge import wedge_half_width
from uncertain_objects.support import (
    directions,
    distinct_xy,
    grid_polygon_xy,
    grid_tables,
    rotating_box_support,
    rotating_box_support_grid,
)

ORIGIN_EPS = 1e-12
DEFAULT_DIRECTIONS = 64
_BLOCK = 256  # objects per block of the (N, K) stage


def independent_groups(cov: np.ndarray):
    """Per object: (extents independent of the rest and of each other, heading pair
    independent of the rest), from exact zeros in the covariance (N, 6, 6)."""
    ext = (~(cov[:, 2:4, [0, 1, 4, 5]] != 0).any(axis=(1, 2))) & (cov[:, 2, 3] == 0)
    rot = ~(cov[:, 4:6, :4] != 0).any(axis=(1, 2))
    return ext, rot


def ellipse_heading_interval(m: np.ndarray, S: np.ndarray, r2: np.ndarray):
    """Heading interval (phi_c, delta) [rad] of the rays from the origin through the
    ellipse ``(v - m)' S^+ (v - m) <= r2`` in the (cos 2phi, sin 2phi) plane.

    m (N, 2) as (cos, sin); S (N, 2, 2); r2 (N,). delta = pi/2 means every rotation.
    """
    M = m[:, :, None] * m[:, None, :] - r2[:, None, None] * S
    a, b, c = M[:, 0, 0], M[:, 0, 1], M[:, 1, 1]
    half_tr = 0.5 * (a + c)
    disc = np.hypot(0.5 * (a - c), b)
    mu1, mu2 = half_tr + disc, half_tr - disc
    ang = 0.5 * np.arctan2(2 * b, a - c)  # axis of mu1
    flip = np.cos(ang) * m[:, 0] + np.sin(ang) * m[:, 1] < 0
    theta_c = np.where(flip, ang + np.pi, ang)
    scale = np.einsum("ni,ni->n", m, m) + r2 * (S[:, 0, 0] + S[:, 1, 1])
    full = mu1 <= ORIGIN_EPS * scale
    dtheta = np.arctan2(np.sqrt(np.maximum(-mu2, 0.0)), np.sqrt(np.maximum(mu1, 0.0)))
    delta = np.where(full, 0.5 * np.pi, 0.5 * dtheta)
    phi_c = np.where(full, 0.5 * np.arctan2(m[:, 1], m[:, 0]), 0.5 * theta_c)
    return phi_c, delta


def group_shares(cov: np.ndarray, weights=None) -> np.ndarray:
    """Each group's share (N, 3) of ``log p`` (position, extent, heading): ``weights``
    (N, 3) or (3,), non-negative, renormalised over the groups with non-zero variance;
    by default equal shares (``p^(1/g)`` each). Any shares summing to 1 give a product
    of group probabilities p, a lower bound on the joint coverage by the Gaussian
    correlation inequality (``docs/design.md``). A zero-variance group needs no share
    (its set is a point at any level): it is given 1, which keeps its quantiles finite."""
    d = np.diagonal(cov, axis1=1, axis2=2)
    active = np.stack([(d[:, :2] > 0).any(1), (d[:, 2:4] > 0).any(1), (d[:, 4:] > 0).any(1)],
                      axis=1)
    if weights is None:
        w = np.ones((len(cov), 3))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape not in ((3,), (len(cov), 3)) or not (np.isfinite(w).all() and (w >= 0).all()):
            raise ValueError(f"weights must be non-negative finite shares of shape (3,) or "
                             f"({len(cov)}, 3), got {weights!r}")
        w = np.broadcast_to(w, (len(cov), 3))
    w = np.where(active, w, 0.0)
    total = w.sum(axis=1, keepdims=True)
    return np.where(active & (total > 0), w / np.where(total > 0, total, 1.0), 1.0)


def joint_sets(mean: np.ndarray, cov: np.ndarray, p: np.ndarray, weights=None):
    """The joint hull's sets at levels p (N,): a dict of (N,) arrays and the x-y
    covariance: chi2 (position), l_u, w_u [m], phi_c, delta [rad]. ``weights``: the
    groups' shares of the level, see :func:`group_shares` (default equal)."""
    lp = np.log(p)[:, None] * group_shares(cov, weights)  # (N, 3): log of each group's p
    return group_sets(mean, cov, lp)


def group_sets(mean: np.ndarray, cov: np.ndarray, lp: np.ndarray):
    """The sets of :func:`joint_sets` at given group levels: ``lp`` (N, 3) the log of
    each group's level (position, extent, heading). Any levels whose product is p give
    sets holding every group at once with probability >= p (``docs/design.md``)."""
    with np.errstate(divide="ignore"):
        chi2 = -2.0 * np.log(-np.expm1(lp[:, 0]))
    l_u, w_u = extent_sets(mean, cov, lp[:, 1])
    phi_c, delta = heading_sets(mean, cov, lp[:, 2])
    return dict(chi2=chi2, l_u=l_u, w_u=w_u, phi_c=phi_c, delta=delta)


def extent_sets(mean: np.ndarray, cov: np.ndarray, lp_ext: np.ndarray):
    """The extent set's upper corner ``(l_u, w_u)`` (N,) [m] at levels ``exp(lp_ext)``:
    one-sided bounds where log l and log w are independent of each other and of the
    rest, else two slabs (module docstring); inf beyond float range."""
    q6 = -np.expm1(0.5 * lp_ext)
    ext_ind, _ = independent_groups(cov)
    z = -ndtri(np.where(ext_ind, q6, 0.5 * q6))
    sd_l = np.sqrt(np.maximum(cov[:, 2, 2], 0.0))
    sd_w = np.sqrt(np.maximum(cov[:, 3, 3], 0.0))
    with np.errstate(over="ignore"):  # beyond float range: inf, refused by joint_rings
        return np.exp(mean[:, 2] + z * sd_l), np.exp(mean[:, 3] + z * sd_w)


def heading_sets(mean: np.ndarray, cov: np.ndarray, lp_rot: np.ndarray):
    """The heading interval ``(phi_c, delta)`` (N,) [rad] at levels ``exp(lp_rot)``: the
    exact wedge where the heading pair is independent of the rest, else the rays
    through the Mahalanobis ellipse (module docstring)."""
    with np.errstate(divide="ignore"):
        log1m = np.log(-np.expm1(lp_rot))
    _, rot_ind = independent_groups(cov)
    m = mean[:, [5, 4]]
    S = cov[:, [5, 4]][:, :, [5, 4]]
    phi_c, delta = np.empty(len(mean)), np.empty(len(mean))
    for sel, exact in ((np.flatnonzero(rot_ind), True), (np.flatnonzero(~rot_ind), False)):
        if not sel.size:
            continue
        if exact:  # 1 - p_rot = exp(log1m)
            phi_c[sel], delta[sel] = wedge_half_width(m[sel], S[sel], np.exp(log1m[sel]))
        else:
            phi_c[sel], delta[sel] = ellipse_heading_interval(m[sel], S[sel],
                                                              -2.0 * log1m[sel])
    return phi_c, delta


def joint_support(mean: np.ndarray, cov: np.ndarray, p: np.ndarray, psi: np.ndarray):
    """Support values h (N, K) of the joint hulls at levels p (N,) in normal angles psi."""
    s = joint_sets(mean, cov, p)
    c, t = np.cos(psi), np.sin(psi)
    centre = c * mean[:, 0, None] + t * mean[:, 1, None]
    quad = (c * c * cov[:, 0, 0, None] + 2.0 * c * t * cov[:, 0, 1, None]
            + t * t * cov[:, 1, 1, None])
    spread = np.sqrt(s["chi2"][:, None] * np.maximum(quad, 0.0))
    return centre + spread + rotating_box_support(psi, s["phi_c"], s["delta"], s["l_u"],
                                                  s["w_u"])


def hull_directions(mean: np.ndarray, n_directions: int = DEFAULT_DIRECTIONS) -> np.ndarray:
    """The joint hull's normal angles (N, K), anchored at the mean heading."""
    return directions(mean_heading(mean), n_directions)


def mean_heading(mean: np.ndarray) -> np.ndarray:
    """The mean heading ``atan2(sin 2phi, cos 2phi) / 2`` (N,) [rad]: the grid anchor."""
    return 0.5 * np.arctan2(mean[:, 4], mean[:, 5])


def joint_vertices(mean: np.ndarray, cov: np.ndarray, p, n_directions: int = DEFAULT_DIRECTIONS):
    """Vertices (N, K, 2) of the joint hulls at level(s) p (scalar or (N,)).

    The polygon of :func:`joint_support` on :func:`hull_directions`, computed in each
    object's frame turned by the mean heading about the mean position: the grid's
    sines and cosines are shared, the position term is the rotated x-y covariance's
    quadratic form, and no angle is evaluated per direction.
    """
    return joint_rings(mean, cov, p, n_directions, distinct=False)[0]


def _split_candidates(step: int = 10) -> np.ndarray:
    """Shares (C, 3) of log p on the simplex in steps of 1/step, every group positive,
    and the equal split."""
    w = [(a, b, step - a - b) for a in range(1, step) for b in range(1, step - a)]
    return np.vstack([np.full(3, 1 / 3), np.asarray(w, dtype=np.float64) / step])


SPLIT_CANDIDATES = _split_candidates()


def area_split(mean: np.ndarray, cov: np.ndarray, p, n_directions: int = DEFAULT_DIRECTIONS,
               candidates: np.ndarray = SPLIT_CANDIDATES) -> np.ndarray:
    """The shares (N, 3) of log p, among ``candidates`` (C, 3), whose joint hull has the
    least area, per object. The choice depends on the object's mean, covariance and p
    only, so the hull it gives holds the footprint with probability >= p as the equal
    split's does (the Gaussian correlation inequality holds for every split,
    ``docs/design.md``); unlike the equal split, the choice may change with p, so hulls of
    different levels need not nest."""
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), (mean.shape[0],))
    n, c = len(mean), len(candidates)
    phi0, h, _ = joint_grid_support(np.repeat(mean, c, 0), np.repeat(cov, c, 0),
                                    np.repeat(p, c), n_directions,
                                    weights=np.tile(candidates, (n, 1)))
    with np.errstate(over="ignore", invalid="ignore"):
        x, y = grid_polygon_xy(phi0, np.repeat(mean[:, :2], c, 0), h, symmetric=True)
        area = 0.5 * np.abs((x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(1))
    area = np.where(np.isfinite(area), area, np.inf).reshape(n, c)
    return candidates[np.argmin(area, axis=1)]  # the equal split (first) on ties


def joint_rings(mean: np.ndarray, cov: np.ndarray, p, n_directions: int = DEFAULT_DIRECTIONS,
                distinct: bool = True, weights=None):
    """:func:`joint_vertices` (N, K, 2) and, with ``distinct``, the mask (N, K) of
    :func:`~uncertain_objects.support.distinct_vertices` (else None), computed block by
    block while the vertices are at hand; ``weights`` as :func:`group_shares`.

    Raises ValueError, naming the box and the field, where a hull reaches beyond float
    range (no finite hull could hold the footprint with the proven probability).
    """
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), (mean.shape[0],))
    phi0, h, s = joint_grid_support(mean, cov, p, n_directions, weights)
    _refuse_unbounded(mean, cov, p, h, s)
    out = np.empty((len(mean), n_directions, 2))
    keep = np.empty((len(mean), n_directions), dtype=bool) if distinct else None
    for i in range(0, len(mean), _BLOCK):
        b = slice(i, i + _BLOCK)
        with np.errstate(over="ignore", invalid="ignore"):  # refused below
            x, y = grid_polygon_xy(phi0[b], mean[b, :2], h[b], symmetric=True)
        out[b, :, 0], out[b, :, 1] = x, y
        if distinct:
            keep[b] = distinct_xy(x, y)
    if not np.isfinite(out).all():
        _refuse_unbounded(mean, cov, p, np.where(np.isfinite(out).all(axis=(1, 2))[:, None],
                                                 h, np.inf), s)
    return out, keep


def _refuse_unbounded(mean, cov, p, h, s) -> None:
    """ValueError naming the first box whose hull is not finite, and the field."""
    bad = ~np.isfinite(h).all(axis=1)
    if not bad.any():
        return
    i = int(np.argmax(bad))
    if not np.isfinite(s["l_u"][i]):
        field, what = "mean[2] (log l) or cov[2, 2]", f"l_u = {s['l_u'][i]!r} m"
    elif not np.isfinite(s["w_u"][i]):
        field, what = "mean[3] (log w) or cov[3, 3]", f"w_u = {s['w_u'][i]!r} m"
    else:
        field, what = "cov[0:2, 0:2] (position) or mean[0:2]", "the position ellipse"
    raise ValueError(f"box {i}: its joint hull at p={float(p[i])!r} reaches beyond float "
                     f"range ({what}): {field} too large for a finite hull, got "
                     f"mean={mean[i].tolist()!r}, diag(cov)={np.diagonal(cov[i]).tolist()!r}")


def joint_grid_support(mean: np.ndarray, cov: np.ndarray, p,
                       n_directions: int = DEFAULT_DIRECTIONS, weights=None):
    """The joint hulls' support on the first half of their direction grid.

    Returns ``phi0`` (N,) the grid anchor (:func:`mean_heading`), ``h`` (N, K / 2) the
    support values relative to the mean position in the directions ``phi0 + 2 pi j /
    K``, j < K / 2 (the support is centrally symmetric: ``h_{j + K/2} = h_j``), and the
    sets of :func:`joint_sets` (``weights``: the groups' shares of the level). Values
    beyond float range are inf (not refused here).

    Computed in each object's frame turned by the mean heading: the grid's sines and
    cosines are shared, the position term is the rotated x-y covariance's quadratic
    form, and no angle is evaluated per direction.
    """
    if n_directions < 8 or n_directions % 4:
        raise ValueError(f"n_directions must be a multiple of 4 and >= 8, got "
                         f"{n_directions!r}")
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), (mean.shape[0],))
    s = joint_sets(mean, cov, p, weights)
    phi0 = mean_heading(mean)
    c, t = grid_tables(n_directions)
    # x-y covariance in the turned frame, times chi2: n' Sigma n for n = (c, t)
    c0, s0 = np.cos(phi0), np.sin(phi0)
    sxx, sxy, syy = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    cc, ss, cs = c0 * c0, s0 * s0, c0 * s0
    chi2 = s["chi2"]
    with np.errstate(over="ignore", invalid="ignore"):
        a_xx = chi2 * (cc * sxx + 2.0 * cs * sxy + ss * syy)
        a_yy = chi2 * (ss * sxx - 2.0 * cs * sxy + cc * syy)
        a_xy = chi2 * (cs * (syy - sxx) + (cc - ss) * sxy)
    offset = phi0 - s["phi_c"]
    # Both sets are centrally symmetric, so is the support (h(psi + pi) = h(psi)): the
    # first half of the directions gives the ring. In blocks of objects, so that the
    # (block, K) temporaries stay small and in cache.
    half = n_directions // 2
    c, t = c[:half], t[:half]
    h = np.empty((len(mean), half))
    for i in range(0, len(mean), _BLOCK):
        b = slice(i, i + _BLOCK)
        with np.errstate(over="ignore", invalid="ignore"):
            quad = np.multiply.outer(a_xx[b], c * c)
            quad += np.multiply.outer(2.0 * a_xy[b], c * t)
            quad += np.multiply.outer(a_yy[b], t * t)
            np.maximum(quad, 0.0, out=quad)
            hb = np.sqrt(quad, out=quad)
            hb += _half_box_support(n_directions, offset[b], s["delta"][b], s["l_u"][b],
                                    s["w_u"][b])
        h[b] = hb
    h[np.isnan(h)] = np.inf
    return phi0, h, s


def joint_halfplanes(mean: np.ndarray, cov: np.ndarray, p,
                     n_directions: int = DEFAULT_DIRECTIONS, weights=None):
    """The joint hulls as half-planes and vertices, for exact separation tests.

    Returns unit outward normals (N, K, 2), offsets (N, K) (the hull is ``{x : n_j . x
    <= offset_j}``, each line tangent to the set) and the vertices (N, K, 2) of
    :func:`joint_vertices` (repeated where edges have zero length: the normals come from
    the grid, never from vertex differences). Rows beyond float range hold inf or NaN.
    """
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), (mean.shape[0],))
    phi0, h, _ = joint_grid_support(mean, cov, p, n_directions, weights)
    c, t = grid_tables(n_directions)
    c0, s0 = np.cos(phi0)[:, None], np.sin(phi0)[:, None]
    nx, ny = c0 * c - s0 * t, s0 * c + c0 * t
    full = np.concatenate([h, h], axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        offsets = full + nx * mean[:, 0, None] + ny * mean[:, 1, None]
        x, y = grid_polygon_xy(phi0, mean[:, :2], h, symmetric=True)
    return np.stack([nx, ny], axis=-1), offsets, np.stack([x, y], axis=-1)


def _half_box_support(k: int, offset, delta, length, width) -> np.ndarray:
    """The rotating-box support on the first half of the grid (N, k / 2). Where every
    heading interval is centred on the anchor (offset 0), the support is also symmetric
    about the anchor (h(-psi) = h(psi)), so a quarter of the grid and its reflection
    give it."""
    half, quarter = k // 2, k // 4
    if (offset != 0).any():
        return rotating_box_support_grid(k, offset, delta, length, width, count=half)
    part = rotating_box_support_grid(k, offset, delta, length, width, count=quarter + 1)
    return np.concatenate([part, part[:, quarter - 1:0:-1]], axis=1)

"""The ``joint`` confidence hull: a product region with proven coverage, vectorised.

For level p the parameter groups with non-zero variance (position, extent, heading;
``g`` of them) each get ``p^(1/g)``; a zero-variance group is a single point and needs
no share. The rule is fixed per object and non-decreasing in p, so the hulls nest and
bisection over p is valid:

- position: the Mahalanobis ellipse of (x, y) at ``chi2_2 = -2 ln(1 - p_pos)``;
- extent: in general the box ``|log l - mu_l| <= z sigma_l``, ``|log w - mu_w| <= z
  sigma_w`` with ``z = Phi^-1((1 + sqrt(p_ext)) / 2)`` (two slabs, each holding
  ``sqrt(p_ext)``); when log l and log w are uncorrelated with each other and with
  every other parameter, the one-sided bounds ``z = Phi^-1(sqrt(p_ext))`` (exact
  product). Only the upper corner ``(l_u, w_u)`` matters: a smaller box with the same
  centre and heading lies inside a larger one. Extents are capped at ``MAX_EXTENT``;
- heading: in general the Mahalanobis ellipse of ``(sin 2phi, cos 2phi)`` at
  ``-2 ln(1 - p_rot)``, whose rays from the origin span the tangent interval (solved
  without inverting the covariance: a ray along unit d meets the ellipse iff
  ``d' (tr(M) I - M) d <= 0`` with ``M = m m' - r^2 S``, so singular covariances need
  no special case); the origin inside, or within ``1e-12`` relative, gives every
  rotation. When the heading pair is uncorrelated with every other parameter, the
  exact interval of the projected normal centred on the mean angle (its mass from the
  bivariate normal CDF of the wedge, via Owen's T; the smallest point of a fine grid
  that holds the target, found by Newton's method and verified on the grid, see
  :func:`~uncertain_objects.heading_wedge.wedge_half_width`) is used.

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

MAX_EXTENT = 1e6  # [m] cap on l_u, w_u, so huge log-variances give a finite hull
ORIGIN_EPS = 1e-12
DEFAULT_DIRECTIONS = 64
_BLOCK = 256  # objects per block of the (N, K) stage


def active_groups(cov: np.ndarray) -> np.ndarray:
    """How many of the groups position, extent, heading have non-zero variance (N,)."""
    d = np.diagonal(cov, axis1=1, axis2=2)
    return (d[:, :2] > 0).any(1).astype(int) + (d[:, 2:4] > 0).any(1) + (d[:, 4:] > 0).any(1)


def split_level(p: np.ndarray, groups: np.ndarray):
    """``log(1 - p^(1/g))`` and ``1 - p^(1/(2g))`` for levels p (N,) split over g groups
    (N,) (g = 0 is taken as 1), without cancellation."""
    lp = np.log(p) / np.maximum(groups, 1)
    return np.log(-np.expm1(lp)), -np.expm1(lp / 2.0)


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


def joint_sets(mean: np.ndarray, cov: np.ndarray, p: np.ndarray):
    """The joint hull's sets at levels p (N,): a dict of (N,) arrays and the x-y
    covariance: chi2 (position), l_u, w_u [m], phi_c, delta [rad]."""
    log1m, q6 = split_level(p, active_groups(cov))
    chi2 = -2.0 * log1m
    ext_ind, rot_ind = independent_groups(cov)
    z = -ndtri(np.where(ext_ind, q6, 0.5 * q6))
    sd_l = np.sqrt(np.maximum(cov[:, 2, 2], 0.0))
    sd_w = np.sqrt(np.maximum(cov[:, 3, 3], 0.0))
    cap = np.log(MAX_EXTENT)
    l_u = np.exp(np.minimum(mean[:, 2] + z * sd_l, cap))
    w_u = np.exp(np.minimum(mean[:, 3] + z * sd_w, cap))
    m = mean[:, [5, 4]]
    S = cov[:, [5, 4]][:, :, [5, 4]]
    phi_c, delta = np.empty(len(mean)), np.empty(len(mean))
    for sel, exact in ((np.flatnonzero(rot_ind), True), (np.flatnonzero(~rot_ind), False)):
        if not sel.size:
            continue
        if exact:  # 1 - p_rot = exp(log1m)
            phi_c[sel], delta[sel] = wedge_half_width(m[sel], S[sel], np.exp(log1m[sel]))
        else:
            phi_c[sel], delta[sel] = ellipse_heading_interval(m[sel], S[sel], chi2[sel])
    return dict(chi2=chi2, l_u=l_u, w_u=w_u, phi_c=phi_c, delta=delta)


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


def joint_rings(mean: np.ndarray, cov: np.ndarray, p, n_directions: int = DEFAULT_DIRECTIONS,
                distinct: bool = True):
    """:func:`joint_vertices` (N, K, 2) and, with ``distinct``, the mask (N, K) of
    :func:`~uncertain_objects.support.distinct_vertices` (else None), computed block by
    block while the vertices are at hand."""
    if n_directions < 8 or n_directions % 4:
        raise ValueError(f"n_directions must be a multiple of 4 and >= 8, got "
                         f"{n_directions!r}")
    p = np.broadcast_to(np.asarray(p, dtype=np.float64), (mean.shape[0],))
    s = joint_sets(mean, cov, p)
    phi0 = mean_heading(mean)
    c, t = grid_tables(n_directions)
    # x-y covariance in the turned frame, times chi2: n' Sigma n for n = (c, t)
    c0, s0 = np.cos(phi0), np.sin(phi0)
    sxx, sxy, syy = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    cc, ss, cs = c0 * c0, s0 * s0, c0 * s0
    chi2 = s["chi2"]
    a_xx = chi2 * (cc * sxx + 2.0 * cs * sxy + ss * syy)
    a_yy = chi2 * (ss * sxx - 2.0 * cs * sxy + cc * syy)
    a_xy = chi2 * (cs * (syy - sxx) + (cc - ss) * sxy)
    offset = phi0 - s["phi_c"]
    out = np.empty((len(mean), n_directions, 2))
    keep = np.empty((len(mean), n_directions), dtype=bool) if distinct else None
    # Both sets are centrally symmetric, so is the support (h(psi + pi) = h(psi)): the
    # first half of the directions gives the ring. In blocks of objects, so that the
    # (block, K) temporaries stay small and in cache.
    half = n_directions // 2
    c, t = c[:half], t[:half]
    for i in range(0, len(mean), _BLOCK):
        b = slice(i, i + _BLOCK)
        quad = np.multiply.outer(a_xx[b], c * c)
        quad += np.multiply.outer(2.0 * a_xy[b], c * t)
        quad += np.multiply.outer(a_yy[b], t * t)
        np.maximum(quad, 0.0, out=quad)
        h = np.sqrt(quad, out=quad)
        h += _half_box_support(n_directions, offset[b], s["delta"][b], s["l_u"][b],
                               s["w_u"][b])
        x, y = grid_polygon_xy(phi0[b], mean[b, :2], h, symmetric=True)
        out[b, :, 0], out[b, :, 1] = x, y
        if distinct:
            keep[b] = distinct_xy(x, y)
    return out, keep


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

"""A tighter collision-probability bound: group levels and sets chosen per (ego, object).

The bound of :mod:`uncertain_objects.probability` rests on one fact: if every footprint
whose parameters lie in a set A misses the ego, then ``P(collision) <= 1 - P(A)``. The
joint hull's A is a product of group sets (position, extent, heading), whose
probability is at least the product of the group levels by the Gaussian correlation
inequality; that holds for *any* levels whose product is p and for any symmetric
convex set of each group, not only for the equal split and the position ellipse. Both
may be chosen per pair, as a function of the ego and the object's mean and covariance
only (never of a sample), and the least of the bounds so obtained is a bound too
(``docs/design.md``, collision-probability bound).

Per pair this module tries:

- extent and heading sets (:func:`~uncertain_objects.hull_joint.extent_sets`, the
  joint hull's; heading intervals from
  :func:`~uncertain_objects.heading_wedge.certified_intervals` where the heading pair
  is independent of the rest, each charged the tail its certified mass leaves, else
  the ellipse's rays) at tails ``t_ext``, ``t_rot`` on a grid below the reference bound
  (the equal split's): ``ref 2^-k``, k < 9, on both axes, refined by ``2^(j/4)``,
  ``|j| <= 3``, around the best point;
- for the position, in each direction n kept (the hull's 64 grid directions and the
  ego's edge normals, ranked at tails of a quarter of the reference, the best 8 kept:
  any direction is a valid test), the strip ``|n . (x - mu)| <= z sigma_n``
  (``sigma_n^2 = n' Sigma_xy n`` plus its round-off bound; symmetric and convex, tail
  ``2 Phi(-z)``), or, where the position is uncorrelated with the extents and the
  heading (exactly zero cross-covariance), the half-plane ``n . (x - mu) <= z sigma_n``
  (tail ``Phi(-z)``; the groups' probabilities then multiply exactly). Every footprint
  with its centre there and its extent and heading in their sets has support at most
  ``n . mu + z sigma_n + h_B(n)`` in direction n (``h_B`` the support of the box union
  over the heading interval, closed form), and the ego's nearest vertex lies at
  ``n . mu + d_n`` along n, so the ego is missed when ``z sigma_n < d_n - h_B(n)``: z is
  solved in closed form, less a relative margin of 1e-12 as in the hulls' tests. A grid
  point's bound is ``1 - (1 - T_pos)(1 - t_ext)(1 - t_rot)``.
- where the position is independent of the rest, a layer cake along the chain of
  nested extent-heading sets ``Q_k`` through the best point (its tails times ``2^j``,
  j from 12 down to -24, capped at 1/2): with ``H_k`` the best position half-plane for
  ``Q_k``, P(miss) >= ``sum_k P(Q_k \\ Q_{k-1}) P(H_k)``, which by Abel summation (the
  ``P(H_k)`` made non-increasing, a smaller half-plane being valid) is at least
  ``sum_k (1 - lambda_k)(P(H_k) - P(H_{k+1}))`` with ``lambda_k`` Q_k's charged tail:
  :func:`layered_bound`. It integrates the position tail over the extents and heading
  instead of charging their worst case once.

The position tails are charged ``1e-12`` relative for the normal CDF's round-off; the
heading tails carry their own error budget (:mod:`uncertain_objects.heading_wedge`);
every bound is non-decreasing in each tail, so the charges keep it an upper bound. The
pair's bound is the least found, never above the reference.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from uncertain_objects.geometry import edge_normals
from uncertain_objects.heading_wedge import certified_intervals
from uncertain_objects.hull_joint import (
    DEFAULT_DIRECTIONS,
    extent_sets,
    heading_sets,
    hull_directions,
    independent_groups,
)
from uncertain_objects.support import rotating_box_support

#: Tails of the extent and heading sets tried: the reference bound times 2^-k, k < 9.
COARSE_STEPS = 9
#: Refinement around the best coarse point: factors 2^(j / 4), |j| <= 3.
FINE_STEPS = 7
#: The layer-cake chain: the best point's tails times 2^j, j from CHAIN_UP down to
#: -CHAIN_DOWN (tails capped at 1/2).
CHAIN_UP, CHAIN_DOWN = 12, 24
#: Directions kept per pair after ranking all of them at the reference point.
KEPT_DIRECTIONS = 8
MARGIN = 1e-12  # relative separation margin, as the hulls' tests
CDF_RTOL = 1e-12  # charge on the position tail for the normal CDF's round-off
_QUAD_EPS = 8.0 * np.finfo(float).eps  # relative round-off of a quadratic form
_PAIRS_PER_BLOCK = 64


def _directions(egos: np.ndarray, mean: np.ndarray, n_directions: int):
    """Unit directions (B, D): the hull grid's and the egos' edge normals (a zero-length
    edge gives the grid's first direction again: any direction is a valid test)."""
    psi = hull_directions(mean, n_directions)
    gx, gy = np.cos(psi), np.sin(psi)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = edge_normals(egos)
    ok = np.isfinite(e).all(axis=-1)
    ex = np.where(ok, e[..., 0], gx[:, :1])
    ey = np.where(ok, e[..., 1], gy[:, :1])
    return np.concatenate([gx, ex], axis=1), np.concatenate([gy, ey], axis=1)


class _Pairs:
    """One block of pairs: per direction (B, D) the ego's clearance ``d`` from the mean
    position on the side the ego lies on, the position spread ``sigma`` and the normal
    angle ``psi``; the boxes; the scale of the separation margin."""

    def __init__(self, egos, mean, cov, n_directions):
        nx, ny = _directions(egos, mean, n_directions)
        px = egos[:, None, :, 0] - mean[:, 0, None, None]
        py = egos[:, None, :, 1] - mean[:, 1, None, None]
        proj = nx[..., None] * px + ny[..., None] * py  # (B, D, K)
        # the sets are symmetric about the mean, so the side the ego lies on is the one
        # tested: at most one of the two clearances is positive
        self.d = np.maximum(proj.min(axis=2), -proj.max(axis=2))
        sxx, sxy, syy = cov[:, 0, 0, None], cov[:, 0, 1, None], cov[:, 1, 1, None]
        quad = nx * nx * sxx + 2.0 * nx * ny * sxy + ny * ny * syy
        # a spread computed small by cancellation would overstate z: its round-off bound
        # is added (a larger spread only loosens the bound)
        err = _QUAD_EPS * (nx * nx * np.abs(sxx) + 2.0 * np.abs(nx * ny * sxy)
                           + ny * ny * np.abs(syy))
        self.sigma = np.sqrt(np.maximum(quad, 0.0) + err)
        self.psi = np.arctan2(ny, nx)
        self.mean, self.cov = mean, cov
        self.scale = 1.0 + np.maximum(np.abs(egos).max(axis=(1, 2)),
                                      np.abs(mean[:, :2]).max(axis=1))
        self.active_e = (np.diagonal(cov, axis1=1, axis2=2)[:, 2:4] > 0).any(axis=1)
        self.active_r = (np.diagonal(cov, axis1=1, axis2=2)[:, 4:] > 0).any(axis=1)
        # position uncorrelated with the rest: one-sided half-planes, exact product
        self.one_sided = ~(cov[:, 0:2, 2:6] != 0).any(axis=(1, 2))
        self.rot_ind = independent_groups(cov)[1]

    def keep(self, order: np.ndarray) -> None:
        """Keep the directions ``order`` (B, M) only (a subset is still a valid test)."""
        rows = np.arange(len(order))[:, None]
        self.d, self.sigma, self.psi = (a[rows, order] for a in (self.d, self.sigma,
                                                                 self.psi))

    def ext(self, t: np.ndarray):
        """Extent corners (B, G) at tails t (B, G) (0 or any: a zero-variance group's
        point); a tail above 1/2 is taken at 1/2 (a larger set, charged its own tail)."""
        b, g = t.shape
        rows = np.repeat(np.arange(b), g)
        lp = np.log1p(-np.clip(t, 0.0, 0.5)).ravel()
        lp = np.where(np.repeat(self.active_e, g), lp, np.log(0.5))
        l_u, w_u = extent_sets(self.mean[rows], self.cov[rows], lp)
        return l_u.reshape(b, g), w_u.reshape(b, g)

    def rot(self, t: np.ndarray):
        """Heading intervals (B, G) for tails t (B, G) and the tails they hold for sure
        (B, G): the exact projected-normal intervals where the heading pair is
        independent of the rest (the half-width from the normal approximation, its
        mass certified, :func:`~uncertain_objects.heading_wedge.certified_intervals`),
        the ellipse's rays otherwise (tails exact); a group of zero variance is a point
        (tail 0), evaluated once. Along a row the intervals are nested."""
        b, g = t.shape
        phi_c, delta, tail = np.empty((b, g)), np.empty((b, g)), np.zeros((b, g))
        tt = np.clip(t, 1e-300, 0.5)
        exact = self.active_r & self.rot_ind
        idx = np.flatnonzero(exact)
        if idx.size:
            m = self.mean[idx][:, [5, 4]]
            S = self.cov[idx][:, [5, 4]][:, :, [5, 4]]
            pc, delta[idx], tail[idx] = certified_intervals(m, S, tt[idx])
            phi_c[idx] = pc[:, None]
        for act, cols in ((self.active_r & ~self.rot_ind, g), (~self.active_r, 1)):
            idx = np.flatnonzero(act)
            if not idx.size:
                continue
            rows = np.repeat(idx, cols)
            tr = tt[idx, :cols].ravel() if cols == g else np.full(len(rows), 0.5)
            pc, de = heading_sets(self.mean[rows], self.cov[rows], np.log1p(-tr))
            phi_c[idx], delta[idx] = pc.reshape(-1, cols), de.reshape(-1, cols)
            if cols == g:
                tail[idx] = tt[idx]
        return phi_c, delta, tail

    def position_tail(self, l_u, w_u, phi_c, delta):
        """The least position tail (...,) over the kept directions for boxes of the sets
        given (each (B, ...)), and the direction's z."""
        shape = l_u.shape
        b = shape[0]
        m = int(np.prod(shape[1:], dtype=int))
        rows = np.repeat(np.arange(b), m)
        with np.errstate(over="ignore", invalid="ignore"):
            h = rotating_box_support(self.psi[rows], phi_c.ravel(), delta.ravel(),
                                     l_u.ravel(), w_u.ravel())
            gap = self.d[rows] - h - MARGIN * np.maximum(self.scale[rows, None],
                                                         np.abs(h).max(axis=1)[:, None])
            gap = np.where(np.isfinite(gap), gap, -np.inf)
            sg = self.sigma[rows]
            z = np.where(sg > 0, gap / np.where(sg > 0, sg, 1.0),
                         np.where(gap > 0, np.inf, -np.inf))
        one = self.one_sided[rows]
        zmax = z.max(axis=1)
        tail = np.where(one, ndtr(-zmax), np.minimum(1.0, 2.0 * ndtr(-zmax)))
        return np.minimum(1.0, tail * (1.0 + CDF_RTOL)).reshape(shape), z

    def product_bound(self, te, tr):
        """``1 - (1 - T_pos)(1 - t_ext)(1 - t_rot)`` (B, Ge, Gr) on the grid te (B, Ge) x
        tr (B, Gr)."""
        l_u, w_u = self.ext(te)
        phi_c, delta, tr = self.rot(tr)
        ge, gr = te.shape[1], tr.shape[1]
        grid = (np.repeat(l_u[:, :, None], gr, 2), np.repeat(w_u[:, :, None], gr, 2),
                np.repeat(phi_c[:, None, :], ge, 1), np.repeat(delta[:, None, :], ge, 1))
        tail, _ = self.position_tail(*grid)
        with np.errstate(divide="ignore"):
            log_in = (np.log1p(-tail) + np.log1p(-np.minimum(te, 1.0))[:, :, None]
                      + np.log1p(-np.minimum(tr, 1.0))[:, None, :])
        return -np.expm1(log_in)

    def layered_bound(self, te, tr):
        """The layer-cake bound (B,) on the chain of points (te, tr) (B, L), tails
        non-increasing along it (position one-sided; module docstring)."""
        l_u, w_u = self.ext(te)
        phi_c, delta, tr = self.rot(tr)
        # a set holds at least what any set inside it holds for sure
        tr = np.minimum.accumulate(tr, axis=1)
        tail, _ = self.position_tail(l_u, w_u, phi_c, delta)
        with np.errstate(divide="ignore"):
            rest = -np.expm1(np.log1p(-te) + np.log1p(-tr))
        return layered_bound(tail, rest)


def layered_bound(tail: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """``tau_1 + sum_k lambda_k (tau_{k+1} - tau_k) + lambda_L (1 - tau_L)`` (B,): the
    collision bound of a chain of L nested extent-heading sets Q_k, ``rest`` (B, L)
    their tails ``lambda_k`` (non-increasing), and of half-planes H_k of the position
    (independent of the rest), ``tail`` (B, L) their tails ``tau_k``, every footprint in
    ``H_k x Q_k`` missing the ego (module docstring). The tails are first made
    non-decreasing along the chain (a smaller half-plane is a valid one). Non-decreasing
    in every tail, so tails rounded up give an upper bound."""
    tau = np.maximum.accumulate(tail, axis=1)
    inner = (rest[:, :-1] * np.diff(tau, axis=1)).sum(axis=1)
    return np.minimum(1.0, tau[:, 0] + inner + rest[:, -1] * (1.0 - tau[:, -1]))


def split_bounds(egos: np.ndarray, mean: np.ndarray, cov: np.ndarray, reference: np.ndarray,
                 n_directions: int = DEFAULT_DIRECTIONS) -> np.ndarray:
    """Bounds (B,) for padded CCW egos (B, K, 2) and boxes (B, 6), (B, 6, 6), each the
    least over the group levels and position sets tried (module docstring) and the
    ``reference`` bound (B,), itself a valid bound (the equal split's). Pairs whose
    reference is 1 (the ego meets the median box or the smallest hull) or the least
    bound reported (1e-12) keep it."""
    out = np.array(reference, dtype=np.float64, copy=True)
    todo = np.flatnonzero((out < 1.0) & (out > 1e-12))
    coarse = 2.0 ** -np.arange(COARSE_STEPS, dtype=np.float64)
    fine = 2.0 ** ((np.arange(FINE_STEPS) - FINE_STEPS // 2) / 4.0)
    chain = 2.0 ** np.arange(CHAIN_UP, -CHAIN_DOWN - 1, -1, dtype=np.float64)
    for i in range(0, len(todo), _PAIRS_PER_BLOCK):
        idx = todo[i:i + _PAIRS_PER_BLOCK]
        pr = _Pairs(egos[idx], mean[idx], cov[idx], n_directions)
        ref = out[idx]
        rows = np.arange(len(idx))
        base_e = np.where(pr.active_e, ref, 0.0)
        base_r = np.where(pr.active_r, ref, 0.0)
        # rank the directions at tails of a quarter of the reference each
        l_u, w_u = pr.ext(0.25 * base_e[:, None])
        phi_c, delta, _ = pr.rot(0.25 * base_r[:, None])
        _, z = pr.position_tail(l_u, w_u, phi_c, delta)
        kept = min(KEPT_DIRECTIONS, z.shape[1])
        pr.keep(np.argpartition(-z, kept - 1, axis=1)[:, :kept])
        te, tr = base_e[:, None] * coarse, base_r[:, None] * coarse
        bnd = pr.product_bound(te, tr).reshape(len(idx), -1)
        k = bnd.argmin(axis=1)
        best = bnd[rows, k]
        te_b, tr_b = te[rows, k // COARSE_STEPS], tr[rows, k % COARSE_STEPS]
        te_f = np.minimum(te_b[:, None] * fine, ref[:, None])
        tr_f = np.minimum(tr_b[:, None] * fine, ref[:, None])
        bnd = pr.product_bound(te_f, tr_f).reshape(len(idx), -1)
        k = bnd.argmin(axis=1)
        better = bnd[rows, k] < best
        best = np.minimum(best, bnd[rows, k])
        te_b = np.where(better, te_f[rows, k // FINE_STEPS], te_b)
        tr_b = np.where(better, tr_f[rows, k % FINE_STEPS], tr_b)
        # the layer-cake chain through the best point, where the position is independent
        lay = np.flatnonzero(pr.one_sided & ((te_b > 0) | (tr_b > 0)))
        if lay.size:
            sub = _Pairs.__new__(_Pairs)
            sub.__dict__.update({key: (val[lay] if isinstance(val, np.ndarray) else val)
                                 for key, val in pr.__dict__.items()})
            te_c = np.minimum(0.5, te_b[lay, None] * chain)
            tr_c = np.minimum(0.5, tr_b[lay, None] * chain)
            best[lay] = np.minimum(best[lay], sub.layered_bound(te_c, tr_c))
        out[idx] = np.minimum(ref, best)
    return out

"""Exact heading intervals of a projected normal, vectorised.

The heading pair ``v = (cos 2phi, sin 2phi) ~ N(m, S)`` gives the angle
``theta = atan2(sin, cos) = 2 phi``. The probability that theta lies in the interval
``[alpha, beta]`` of width at most pi is the probability of a wedge, the intersection
of two half-planes through the origin, which is a bivariate normal orthant
probability; it is evaluated in closed form with Owen's T function (exact to round-off,
for singular S too). Wider intervals are one minus the complementary wedge.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri, owens_t

_H_CLIP = 40.0  # |h| beyond which Phi(h) is 0 or 1 in float64
_RHO_CLIP = 1.0 - 1e-15
_BISECTION_STEPS = 32
_SECANT_STEPS = 9
_MASS_ROUNDOFF = 1e-14


def bivariate_normal_cdf(h: np.ndarray, k: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """``P(Z1 <= h, Z2 <= k)`` for standard normals with correlation rho (Owen's T)."""
    h = np.clip(h, -_H_CLIP, _H_CLIP)
    k = np.clip(k, -_H_CLIP, _H_CLIP)
    rho = np.clip(rho, -_RHO_CLIP, _RHO_CLIP)
    sq = np.sqrt(1.0 - rho * rho)
    nh, nk = k - rho * h, h - rho * k
    with np.errstate(divide="ignore", invalid="ignore"):
        ah = np.where(h == 0, np.where(nh >= 0, np.inf, -np.inf), nh / (h * sq))
        ak = np.where(k == 0, np.where(nk >= 0, np.inf, -np.inf), nk / (k * sq))
    hk = h * k
    ind = (hk < 0) | ((hk == 0) & (h + k < 0))
    out = 0.5 * ndtr(h) + 0.5 * ndtr(k) - owens_t(h, ah) - owens_t(k, ak) - 0.5 * ind
    return np.clip(out, 0.0, 1.0)


def _halfplane_stats(m, S, u):
    """Mean and std of ``u . v`` for normals u (N, 2)."""
    mean = np.einsum("ni,ni->n", u, m)
    var = np.einsum("ni,nij,nj->n", u, S, u)
    return mean, np.sqrt(np.maximum(var, 0.0))


def centred_interval_mass(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray,
                          half: np.ndarray) -> np.ndarray:
    """``P(|wrap(theta - theta_c)| <= half)`` for ``v ~ N(m, S)``; half in [0, pi]."""
    wide = half > 0.5 * np.pi
    # a wedge of width <= pi: the interval itself, or its complement when wider
    w = np.where(wide, np.pi - half, half)
    centre = np.where(wide, theta_c + np.pi, theta_c)
    a, b = centre - w, centre + w
    u1 = np.stack([-np.sin(a), np.cos(a)], axis=-1)  # v left of direction a
    u2 = np.stack([np.sin(b), -np.cos(b)], axis=-1)  # v right of direction b
    m1, s1 = _halfplane_stats(m, S, u1)
    m2, s2 = _halfplane_stats(m, S, u2)
    c12 = np.einsum("ni,nij,nj->n", u1, S, u2)
    tiny = 1e-300
    # a deterministic half-plane statistic on the boundary (round-off) counts as inside
    edge = -1e-12 * np.hypot(m[:, 0], m[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = np.where(s1 > tiny, m1 / s1, np.where(m1 >= edge, _H_CLIP, -_H_CLIP))
        h2 = np.where(s2 > tiny, m2 / s2, np.where(m2 >= edge, _H_CLIP, -_H_CLIP))
        rho = np.where((s1 > tiny) & (s2 > tiny), c12 / (s1 * s2), 0.0)
    # P(U1 >= 0, U2 >= 0) = Phi2(m1/s1, m2/s2; rho)
    mass = bivariate_normal_cdf(h1, h2, rho)
    return np.where(wide, 1.0 - mass, mass)


def wedge_half_width(m: np.ndarray, S: np.ndarray, one_minus_p: np.ndarray):
    """The heading interval centred on the mean angle holding ``1 - one_minus_p``.

    Parameters
    ----------
    m : (N, 2) mean of (cos 2phi, sin 2phi); S : (N, 2, 2) its covariance.
    one_minus_p : (N,) the mass allowed outside.

    Returns
    -------
    phi_c, delta : (N,) [rad], the interval ``[phi_c - delta, phi_c + delta]`` of phi;
    ``delta = pi/2`` is every rotation.

    The half-width of theta is the smallest point of the grid ``j pi / 2^32`` whose mass
    reaches the target (what a 32-step bisection over ``[0, pi]`` returns): it holds at
    least the target and is non-decreasing in the level (up to round-off of the mass,
    ``1e-14``), which keeps the hulls nested. It is found by a safeguarded secant
    iteration on the normal-quantile scale, started from the normal approximation,
    snapped to the grid and checked on both neighbours; objects that fail the check
    fall back to bisection.
    """
    n = len(m)
    theta_c = np.arctan2(m[:, 1], m[:, 0])
    target = 1.0 - one_minus_p
    step = np.pi / 2.0 ** _BISECTION_STEPS

    def f(i, x):
        return centred_interval_mass(m[i], S[i], theta_c[i], x) - target[i]

    z_target = -ndtri(0.5 * one_minus_p)

    def g(x):
        # the mass on the normal-quantile scale: close to linear in x, so secant
        # steps converge fast even where the mass saturates
        outside = 1.0 - centred_interval_mass(m, S, theta_c, x)
        return -ndtri(np.clip(0.5 * outside, 1e-300, 0.5)) - z_target

    allidx = np.arange(n)
    point = f(allidx, np.zeros(n)) >= 0
    # secant iteration from the normal approximation, safeguarded by a bracket
    # [a, b] with f(a) < 0 <= f(b)
    a, b = np.zeros(n), np.full(n, np.pi)
    r = np.hypot(m[:, 0], m[:, 1])
    tang = np.stack([-np.sin(theta_c), np.cos(theta_c)], axis=-1)
    sd = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", tang, S, tang), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = -ndtri(0.5 * one_minus_p) * sd / r
    x = np.clip(np.where(np.isfinite(x), x, 0.5 * np.pi), 1e-9, np.pi * (1 - 1e-9))
    x_prev, f_prev = None, None
    best, f_best = x, np.full(n, np.inf)
    for _ in range(_SECANT_STEPS):
        fx = g(x)
        closer = np.abs(fx) < f_best
        best, f_best = np.where(closer, x, best), np.where(closer, np.abs(fx), f_best)
        pos = fx >= 0
        b = np.where(pos, np.minimum(b, x), b)
        a = np.where(pos, a, np.maximum(a, x))
        if x_prev is None:
            nxt = np.where(pos, x * 0.98, x * 1.02)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                nxt = x - fx * (x - x_prev) / (fx - f_prev)
        x_prev, f_prev = x, fx
        bad = ~np.isfinite(nxt) | (nxt <= a) | (nxt >= b)
        x = np.where(bad, 0.5 * (a + b), nxt)
    j = np.ceil(best / step)
    hi, lo = j * step, (j - 1) * step
    # the grid point below must fall short of the target, up to round-off of the mass
    ok = (f(allidx, hi) >= 0) & ((j <= 0) | (f(allidx, np.maximum(lo, 0.0)) < _MASS_ROUNDOFF))
    fail = np.flatnonzero(~ok & ~point)
    if fail.size:
        blo, bhi = np.zeros(fail.size), np.full(fail.size, np.pi)
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (blo + bhi)
            good = f(fail, mid) >= 0
            bhi, blo = np.where(good, mid, bhi), np.where(good, blo, mid)
        hi[fail] = bhi
    hi = np.where(point, 0.0, hi)
    full = hi >= np.pi * (1 - 1e-9)
    return 0.5 * theta_c, np.where(full, 0.5 * np.pi, 0.5 * hi)

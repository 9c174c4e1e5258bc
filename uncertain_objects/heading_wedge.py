"""Exact heading intervals of a projected normal, vectorised.

The heading pair ``v = (cos 2phi, sin 2phi) ~ N(m, S)`` gives the angle
``theta = atan2(sin, cos) = 2 phi``. The probability that theta lies in the interval
``[alpha, beta]`` of width at most pi is the probability of a wedge, the intersection
of two half-planes through the origin, which is a bivariate normal orthant
probability; it is evaluated in closed form with Owen's T function (exact to round-off,
for singular S too). Wider intervals are one minus the complementary wedge.

Masses are evaluated in the frame of the interval's centre, where the two half-plane
statistics of a half-width w need only ``sin w`` and ``cos w`` and three rotated
covariance entries, so each evaluation costs a few operations per object.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri, owens_t

_H_CLIP = 40.0  # |h| beyond which Phi(h) is 0 or 1 in float64
_RHO_CLIP = 1.0 - 1e-15
_BISECTION_STEPS = 32
_NEWTON_STEPS = 24
_MASS_ROUNDOFF = 1e-14
_OVERLAP_MAX = 1e-15  # bound on P(v_r < 0) for the Owen's-T-free mass bounds
_TINY = 1e-300
_SQRT_2PI = np.sqrt(2.0 * np.pi)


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


def _rotate(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray):
    """Mean (radial, tangential) and covariance entries (rr, tt, rt) of ``v ~ N(m, S)``
    in the frame whose first axis points along theta_c."""
    ct, st = np.cos(theta_c), np.sin(theta_c)
    sxx, syy = S[:, 0, 0], S[:, 1, 1]
    sxy = 0.5 * (S[:, 0, 1] + S[:, 1, 0])
    cc, ss, cs = ct * ct, st * st, ct * st
    srr = cc * sxx + 2.0 * cs * sxy + ss * syy
    stt = ss * sxx - 2.0 * cs * sxy + cc * syy
    srt = cs * (syy - sxx) + (cc - ss) * sxy
    mr = ct * m[:, 0] + st * m[:, 1]
    mt = ct * m[:, 1] - st * m[:, 0]
    return mr, mt, srr, stt, srt


def _half_plane_stats(mr, mt, srr, stt, srt, edge, half):
    """Standardised half-plane statistics (h1, h2, rho) of the wedge of half-width half
    about the centre (or of its complement where half > pi/2, flagged by ``wide``): the
    wedge's mass is ``P(U1 >= 0, U2 >= 0) = Phi2(h1, h2; rho)``."""
    wide = half > 0.5 * np.pi
    # a wedge of width <= pi: the interval itself, or its complement when wider (the
    # complement is centred on theta_c + pi: the mean flips sign, the covariance stays)
    w = np.where(wide, np.pi - half, half)
    sgn = np.where(wide, -1.0, 1.0)
    sw, cw = np.sin(w), np.cos(w)
    # half-plane normals u1 = (sin w, cos w), u2 = (sin w, -cos w) in the centre's frame
    a = sgn * mr * sw
    b = sgn * mt * cw
    m1, m2 = a + b, a - b
    q_rr, q_tt, q_rt = sw * sw * srr, cw * cw * stt, 2.0 * sw * cw * srt
    v1 = q_rr + q_tt + q_rt
    v2 = q_rr + q_tt - q_rt
    s1, s2 = np.sqrt(np.maximum(v1, 0.0)), np.sqrt(np.maximum(v2, 0.0))
    c12 = q_rr - q_tt
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = np.where(s1 > _TINY, m1 / s1, np.where(m1 >= edge, _H_CLIP, -_H_CLIP))
        h2 = np.where(s2 > _TINY, m2 / s2, np.where(m2 >= edge, _H_CLIP, -_H_CLIP))
        rho = np.where((s1 > _TINY) & (s2 > _TINY), c12 / (s1 * s2), 0.0)
    return h1, h2, rho, wide


def _mass(mr, mt, srr, stt, srt, edge, half):
    """``P(|theta - theta_c| <= half)`` from the rotated moments (see :func:`_rotate`);
    half in [0, pi]. ``edge`` (<= 0): a deterministic half-plane statistic at or above it
    counts as inside (round-off on the boundary)."""
    h1, h2, rho, wide = _half_plane_stats(mr, mt, srr, stt, srt, edge, half)
    mass = bivariate_normal_cdf(h1, h2, rho)
    return np.where(wide, 1.0 - mass, mass)


def centred_interval_mass(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray,
                          half: np.ndarray) -> np.ndarray:
    """``P(|wrap(theta - theta_c)| <= half)`` for ``v ~ N(m, S)``; half in [0, pi]."""
    mr, mt, srr, stt, srt = _rotate(m, S, theta_c)
    edge = -1e-12 * np.hypot(m[:, 0], m[:, 1])
    return _mass(mr, mt, srr, stt, srt, edge, half)


def _end_density(r, srr, stt, srt, x):
    """``d/dx P(|theta| <= x)``: the angle density of ``N((r, 0), S)`` at +x plus at -x,
    S given by its entries (rr, tt, rt); finite for singular S where the angle has a
    density, NaN or inf where it has none (callers guard the step)."""
    c, s = np.cos(x), np.sin(x)
    det = np.maximum(srr * stt - srt * srt, 0.0)
    rd = np.sqrt(det)
    out = 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        big_c = r * r * stt / det
        for sg in (1.0, -1.0):
            # A, B of u' S^-1 u and u' S^-1 m for u = (c, sg s), times det
            a = stt * c * c - sg * 2.0 * srt * c * s + srr * s * s
            b = r * (stt * c - sg * srt * s)
            first = np.where(rd > 0, rd / a * np.exp(-0.5 * big_c), 0.0)
            t = np.where(rd > 0, b / (np.sqrt(a) * rd), np.sign(b) * np.inf)
            second = b / a * np.sqrt(2.0 * np.pi / a) * ndtr(t) * np.exp(
                -0.5 * r * r * s * s / a)
            out = out + (first + second) / (2.0 * np.pi)
    return out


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
    ``1e-14``), which keeps the hulls nested. It is found by a safeguarded Newton
    iteration on the normal-quantile scale (the derivative is the closed-form angle
    density at the interval's ends; a secant or bisection step where it is not
    finite), started from the normal approximation; each object leaves the iteration
    once its step falls far below the grid spacing. The result is snapped to the grid
    and checked on both neighbours, the only evaluations the guarantee rests on;
    objects that fail the check move one grid point and are checked again, and any
    still failing fall back to bisection. Where ``P(v_r < 0) <= 1e-15`` (the radial
    component almost surely positive) the check uses the mass's bounds from the two
    half-plane tails, ``1 - t1 - t2 <= mass <= 1 - t1 - t2 + P(v_r < 0)``, without Owen's
    T: the lower bound must reach the target at the grid point, the upper bound must
    fall short one below; the exact mass decides wherever the bounds do not.
    """
    n = len(m)
    theta_c = np.arctan2(m[:, 1], m[:, 0])
    r = np.hypot(m[:, 0], m[:, 1])
    # the interval is centred on the mean direction itself: radial mean r, tangential 0
    _, _, srr, stt, srt = _rotate(m, S, theta_c)
    edge = -1e-12 * r
    target = 1.0 - one_minus_p
    step = np.pi / 2.0 ** _BISECTION_STEPS
    zeros = np.zeros(n)

    def f(i, x):
        return _mass(r[i], zeros[i], srr[i], stt[i], srt[i], edge[i], x) - target[i]

    # Where the radial component is almost surely positive, a wedge's mass has tight
    # bounds without Owen's T: with tails t_k = P(U_k < 0) = Phi(-h_k),
    # 1 - t1 - t2 <= mass <= 1 - t1 - t2 + P(U1 < 0, U2 < 0), and U1 + U2 = 2 sin(w) v_r,
    # so the last term is at most P(v_r < 0) = Phi(-r / sd_r) (0 < w <= pi/2).
    with np.errstate(divide="ignore", invalid="ignore"):
        overlap = ndtr(-r / np.sqrt(np.maximum(srr, 0.0)))
    tight = overlap <= _OVERLAP_MAX  # NaN (r = 0 = sd_r) is not

    def f_bounds(i, x):
        """Lower and upper bounds (each (len(i),)) of the mass minus the target."""
        fast = tight[i] & (x > 0) & (x <= 0.5 * np.pi)
        lo_f, hi_f = np.empty(i.size), np.empty(i.size)
        k = i[fast]
        if k.size:
            h1, h2, _, _ = _half_plane_stats(r[k], zeros[k], srr[k], stt[k], srt[k],
                                             edge[k], x[fast])
            lo_f[fast] = one_minus_p[k] - ndtr(-h1) - ndtr(-h2)
            hi_f[fast] = lo_f[fast] + overlap[k]
        if not fast.all():
            lo_f[~fast] = hi_f[~fast] = f(i[~fast], x[~fast])
        return lo_f, hi_f

    # At half-width 0 both half-plane statistics are (0, s) with s = sqrt(stt): where
    # s > 0 the mass is exactly 0 (h1 = h2 = 0, Owen's T(0, inf) = 1/4) and below any
    # positive target, so only a vanishing tangential variance or target can give a
    # single heading; those are evaluated.
    maybe = np.flatnonzero((stt <= 1e-200) | (target <= 1e-200))
    point = np.zeros(n, dtype=bool)
    if maybe.size:
        point[maybe] = f(maybe, np.zeros(maybe.size)) >= 0
    z_target = -ndtri(0.5 * one_minus_p)
    # start: each half-plane statistic's tail at q / 2 (the tails' overlap neglected),
    # r sin x = z sd(U_k), a quadratic in tan x for either side; the mean of the two
    # angles (without correlation: tan x = z sd_t / sqrt(r^2 - z^2 var_r))
    z2 = z_target * z_target
    quad_a = r * r - z2 * srr
    disc = np.sqrt(np.maximum(z2 * z2 * srt * srt + quad_a * z2 * stt, 0.0))
    x0 = 0.5 * (np.arctan2(disc + z2 * srt, quad_a) + np.arctan2(disc - z2 * srt, quad_a))
    x0 = np.clip(np.where(quad_a > 0, x0, 0.5 * np.pi), 1e-9, np.pi * (1 - 1e-9))

    def check(i, jj):
        """Whether grid point jj surely holds the target and the one below surely falls
        short (up to round-off of the mass): both in one evaluation. Also where each
        may have failed."""
        lo_f, hi_f = f_bounds(np.concatenate([i, i]),
                              np.concatenate([jj * step, np.maximum(jj - 1, 0.0) * step]))
        short = lo_f[:i.size] < 0
        over = (jj > 0) & (hi_f[i.size:] >= _MASS_ROUNDOFF)
        return ~short & ~over, short, over

    hi = np.zeros(n)
    todo = np.flatnonzero(~point)
    # Where the radial and tangential components are uncorrelated and the bounds are
    # tight, the start is the root of the lower bound itself: check it before iterating.
    j = np.maximum(np.ceil(x0 / step), 0.0)
    first = todo[tight[todo] & (np.abs(srt[todo]) <= 1e-12 * np.sqrt(srr[todo] * stt[todo]))]
    if first.size:
        ok, _, _ = check(first, j[first])
        hi[first[ok]] = j[first[ok]] * step
        todo = np.setdiff1d(todo, first[ok], assume_unique=True)
    if todo.size:
        j[todo] = np.maximum(np.ceil(_newton(todo, x0[todo], f_bounds, z_target, one_minus_p,
                                             step, r, srr, stt, srt) / step), 0.0)
    for attempt in range(2):
        if not todo.size:
            break
        jj = j[todo]
        ok, short, over = check(todo, jj)
        hi[todo[ok]] = jj[ok] * step
        if attempt == 0:  # one grid point on, where the iterate fell on the wrong side
            j[todo] = np.where(short, jj + 1, np.where(over, jj - 1, jj))
        todo = todo[~ok]
    if todo.size:
        blo, bhi = np.zeros(todo.size), np.full(todo.size, np.pi)
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (blo + bhi)
            good = f(todo, mid) >= 0
            bhi, blo = np.where(good, mid, bhi), np.where(good, blo, mid)
        hi[todo] = bhi
    full = hi >= np.pi * (1 - 1e-9)
    return 0.5 * theta_c, np.where(full, 0.5 * np.pi, 0.5 * hi)


def _newton(idx, x, f_bounds, z_target, one_minus_p, step, r, srr, stt, srt):
    """Safeguarded Newton iteration on ``g = -ndtri((1 - mass) / 2) - z_target`` (the
    mass's lower bound from ``f_bounds``) for the objects idx from x; returns the
    iterates (an object stops once its step is far below the grid spacing)."""
    best = x.copy()
    pos_in = np.arange(idx.size)
    lo_b, hi_b = np.zeros(idx.size), np.full(idx.size, np.pi)  # g(lo) < 0 <= g(hi)
    x_prev = g_prev = None
    for _ in range(_NEWTON_STEPS):
        if not idx.size:
            break
        fx, _ = f_bounds(idx, x)
        zq = -ndtri(np.clip(0.5 * (one_minus_p[idx] - fx), 1e-300, 0.5))
        g = zq - z_target[idx]
        pos = fx >= 0
        hi_b = np.where(pos, np.minimum(hi_b, x), hi_b)
        lo_b = np.where(pos, lo_b, np.maximum(lo_b, x))
        dens = _end_density(r[idx], srr[idx], stt[idx], srt[idx], x)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            # g' = mass' / (2 phi(zq))
            dg = dens * (0.5 * _SQRT_2PI) * np.exp(0.5 * zq * zq)
            nxt = x - g / dg
            if x_prev is not None:
                sec = x - g * (x - x_prev) / (g - g_prev)
                nxt = np.where(np.isfinite(nxt) & (dg > 0), nxt, sec)
        # converged: the step is far below the grid spacing (x is kept as it is)
        done = (np.abs(nxt - x) < 1e-2 * step) | (hi_b - lo_b < 1e-2 * step)
        bad = ~np.isfinite(nxt) | (nxt <= lo_b) | (nxt >= hi_b)
        nxt = np.where(done, x, np.where(bad, 0.5 * (lo_b + hi_b), nxt))
        best[pos_in] = nxt
        keep = ~done
        idx, pos_in, x, x_prev, g_prev = idx[keep], pos_in[keep], nxt[keep], x[keep], g[keep]
        lo_b, hi_b = lo_b[keep], hi_b[keep]
    return best

"""Exact heading intervals of a projected normal, vectorised, with an error budget.

The heading pair ``v = (cos 2phi, sin 2phi) ~ N(m, S)`` gives the angle
``theta = atan2(sin, cos) = 2 phi``. The probability that theta lies in the interval
``[alpha, beta]`` of width at most pi is the probability of a wedge, the intersection
of two half-planes through the origin, which is a bivariate normal orthant
probability; it is evaluated in closed form with Owen's T function (for singular S
too: the statistics come from a factor ``L L' = S``, never from differences of
squares). Wider intervals are one minus the complementary wedge; the interval of
half-width 0 (a single heading) is treated on its own, since two half-planes through
the origin then meet in a line, not a ray.

Every mass comes with a bound on its numerical error (see :func:`orthant_with_error`):
Owen's T and the normal CDF to ``CDF_ERROR`` (checked against mpmath in the tests), the
round-off of the standardised statistics and of the correlation propagated through the
CDF's derivatives (``|d Phi2 / d h| <= phi(h)``, ``|d Phi2 / d rho| <= 1 / (2 pi
sqrt(1 - rho^2))``). Correlations within ``1e-13`` of +-1 use the closed forms at +-1,
charged ``acos(|rho|) / (2 pi)``. The interval solver counts a mass only as its value
minus its error (``docs/design.md``, heading sets).

Masses are evaluated in the frame of the interval's centre, where the two half-plane
statistics of a half-width w need only ``sin w`` and ``cos w`` and the rotated factor
rows, so each evaluation costs a few operations per object.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri, owens_t

_H_CLIP = 40.0  # |h| beyond which Phi(h) is 0 or 1 in float64 (error < 1e-340)
_RHO_ONE = 1e-13  # 1 - |rho| below which the closed form at rho = +-1 is used
_BISECTION_STEPS = 32
_NEWTON_STEPS = 24
#: Bound on the absolute error of one evaluation of Owen's T / the normal CDF combination
#: in :func:`bivariate_normal_cdf` for exact inputs (scipy's owens_t is within 1e-16 of
#: mpmath over the tests' grid; the combination of four terms of size <= 1/2 adds a few
#: ulps); 100 times what was measured.
CDF_ERROR = 1e-14
_EPS = 8.0 * np.finfo(float).eps  # relative round-off of the rotated statistics
_OVERLAP_MAX = 1e-15  # bound on P(v_r < 0) for the Owen's-T-free mass bounds
_TINY = 1e-300
_SQRT_2PI = np.sqrt(2.0 * np.pi)


def _owen_sum(h, k, rho):
    """Owen's T form of ``Phi2(h, k; rho)`` for |rho| < 1 (h, k clipped)."""
    sq = np.sqrt((1.0 - rho) * (1.0 + rho))
    nh, nk = k - rho * h, h - rho * k
    with np.errstate(divide="ignore", invalid="ignore"):
        ah = np.where(h == 0, np.where(nh >= 0, np.inf, -np.inf), nh / (h * sq))
        ak = np.where(k == 0, np.where(nk >= 0, np.inf, -np.inf), nk / (k * sq))
    # h = k = 0: the limit along h = k, T(0, a) = atan(a) / (2 pi), so that the sum is
    # 1/4 + asin(rho) / (2 pi)
    both = (h == 0) & (k == 0)
    a0 = np.sqrt((1.0 - rho) / (1.0 + rho))
    ah = np.where(both, a0, ah)
    ak = np.where(both, a0, ak)
    # beta = 1/2 where h and k lie on different sides of 0 (h = 0 counts as >= 0); by the
    # signs, not by the product h k, which underflows for tiny h and k
    ind = (h < 0) != (k < 0)
    return 0.5 * ndtr(h) + 0.5 * ndtr(k) - owens_t(h, ah) - owens_t(k, ak) - 0.5 * ind


def bivariate_normal_cdf(h: np.ndarray, k: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """``P(Z1 <= h, Z2 <= k)`` for standard normals with correlation rho (Owen's T).

    Exact to :data:`CDF_ERROR` for |rho| <= 1 - 1e-13; closer to +-1 the closed forms
    ``Phi(min(h, k))`` and ``max(0, Phi(h) + Phi(k) - 1)`` at rho = +-1 (within
    ``acos(|rho|) / (2 pi)``). ``h = k = 0`` gives ``1/4 + asin(rho) / (2 pi)``.
    """
    return orthant_with_error(h, k, rho)[0]


def orthant_with_error(h, k, rho, dh=0.0, dk=0.0, drho=0.0):
    """``Phi2(h, k; rho)`` and a bound on its error, given bounds dh, dk, drho on the
    errors of the inputs (broadcast).

    The error is :data:`CDF_ERROR` plus ``phi*(h) dh + phi*(k) dk`` (phi* the largest
    normal density within the input's error interval) plus the change of asin over
    ``rho -+ drho`` over 2 pi (the correlation derivative's integral), plus
    ``acos(|rho|) / (2 pi)`` where the closed form at +-1 stands in.
    """
    h = np.clip(np.asarray(h, dtype=np.float64), -_H_CLIP, _H_CLIP)
    k = np.clip(np.asarray(k, dtype=np.float64), -_H_CLIP, _H_CLIP)
    rho = np.clip(np.asarray(rho, dtype=np.float64), -1.0, 1.0)
    one = 1.0 - np.abs(rho) <= _RHO_ONE
    inner = np.where(one, 0.0, rho)
    out = np.where(one, np.where(rho > 0, ndtr(np.minimum(h, k)),
                                 np.maximum(ndtr(h) + ndtr(k) - 1.0, 0.0)),
                   _owen_sum(h, k, inner))
    err = CDF_ERROR + np.where(one, np.arccos(np.minimum(np.abs(rho), 1.0)) / (2 * np.pi), 0.0)
    err = err + _shift_error(h, dh) + _shift_error(k, dk)
    drho = np.asarray(drho, dtype=np.float64)
    err = err + (np.arcsin(np.clip(rho + drho, -1, 1)) - np.arcsin(np.clip(rho - drho, -1, 1))
                 ) / (2 * np.pi)
    return np.clip(out, 0.0, 1.0), np.minimum(err, 1.0)


def _shift_error(x, dx):
    """Bound on ``|Phi(x') - Phi(x)|`` for ``|x' - x| <= dx``: dx times the largest
    normal density on the interval (the bound 1 once dx reaches 1)."""
    dx = np.asarray(dx, dtype=np.float64)
    near = np.maximum(np.abs(x) - dx, 0.0)
    return np.minimum(dx, 1.0) * np.exp(-0.5 * near * near) / _SQRT_2PI


def psd_factor_2x2(S: np.ndarray):
    """A factor L (N, 2, 2) with ``L L' = S`` for PSD 2x2 matrices S (N, 2, 2), and a
    bound dl (N,) on the error of its entries.

    The eigendecomposition in closed form (eigenvalues ``(a + c) / 2 -+ hypot((a - c) /
    2, b)``, the major axis at ``atan2(2 b, a - c) / 2``), negative eigenvalues
    (round-off) clipped to zero; diagonal S exactly (dl = 0). Otherwise the small
    eigenvalue is known only to ``4 eps (|a| + |c| + 2 |b|)``, so its column's length to
    ``dl`` = the square root of that where the eigenvalue is near 0, else that over twice
    its square root: a covariance singular to round-off may hide a spread of ``dl``.
    """
    a, c = S[:, 0, 0], S[:, 1, 1]
    b = 0.5 * (S[:, 0, 1] + S[:, 1, 0])
    mid, rad = 0.5 * (a + c), np.hypot(0.5 * (a - c), b)
    small_raw = mid - rad
    big = np.sqrt(np.maximum(mid + rad, 0.0))
    small = np.sqrt(np.maximum(small_raw, 0.0))
    ang = 0.5 * np.arctan2(b, 0.5 * (a - c))
    ca, sa = np.cos(ang), np.sin(ang)
    out = np.empty(S.shape)
    out[:, 0, 0], out[:, 1, 0] = ca * big, sa * big
    out[:, 0, 1], out[:, 1, 1] = -sa * small, ca * small
    diag = b == 0
    if diag.any():  # exact: the entries' square roots on the diagonal
        out[diag] = 0.0
        out[diag, 0, 0] = np.sqrt(np.maximum(a[diag], 0.0))
        out[diag, 1, 1] = np.sqrt(np.maximum(c[diag], 0.0))
    d_lam = 4.0 * np.finfo(float).eps * (np.abs(a) + np.abs(c) + 2.0 * np.abs(b))
    with np.errstate(divide="ignore", invalid="ignore"):
        dl = np.where(small_raw > d_lam, d_lam / (2.0 * np.sqrt(np.maximum(small_raw, _TINY))),
                      np.sqrt(d_lam))
    return out, np.where(diag, 0.0, dl)


def _rotate(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray):
    """Mean (radial, tangential), factor rows ``lr``, ``lt`` (each (N, 2)) of
    ``v ~ N(m, S)`` in the frame whose first axis points along theta_c (the radial
    component is ``mr + lr . z``, the tangential ``mt + lt . z``, z standard normal) and
    the factor's error bound dl (N,) (:func:`psd_factor_2x2`)."""
    ct, st = np.cos(theta_c), np.sin(theta_c)
    L, dl = psd_factor_2x2(S)
    lr = ct[:, None] * L[:, 0] + st[:, None] * L[:, 1]
    lt = ct[:, None] * L[:, 1] - st[:, None] * L[:, 0]
    mr = ct * m[:, 0] + st * m[:, 1]
    mt = ct * m[:, 1] - st * m[:, 0]
    return mr, mt, lr, lt, dl


def _moments(lr, lt):
    """Covariance entries (rr, tt, rt) from the factor rows."""
    return ((lr * lr).sum(1), (lt * lt).sum(1), (lr * lt).sum(1))


def _half_plane_stats(mr, mt, lr, lt, edge, half, dl=0.0):
    """Standardised half-plane statistics (h1, h2, rho) of the wedge of half-width half
    about the centre (or of its complement where half > pi/2, flagged by ``wide``), and
    bounds (dh1, dh2, drho) on their round-off: the wedge's mass is
    ``P(U1 >= 0, U2 >= 0) = Phi2(h1, h2; rho)``."""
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
    g1 = sw[:, None] * lr + cw[:, None] * lt
    g2 = sw[:, None] * lr - cw[:, None] * lt
    s1, s2 = np.hypot(g1[:, 0], g1[:, 1]), np.hypot(g2[:, 0], g2[:, 1])
    c12 = (g1 * g2).sum(1)
    # round-off bounds: of each mean and of each factor row combination
    dm = _EPS * (np.abs(a) + np.abs(b))
    dg = _EPS * (sw * np.hypot(lr[:, 0], lr[:, 1]) + cw * np.hypot(lt[:, 0], lt[:, 1]))
    dg = dg + 1.5 * dl * (sw + cw)  # the factor's own error (a hidden small spread)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        live1, live2 = s1 > _TINY, s2 > _TINY
        h1 = np.where(live1, m1 / s1, np.where(m1 >= edge, _H_CLIP, -_H_CLIP))
        h2 = np.where(live2, m2 / s2, np.where(m2 >= edge, _H_CLIP, -_H_CLIP))
        rho = np.where(live1 & live2, c12 / (s1 * s2), 0.0)
        dh1 = np.where(live1, (dm + np.abs(h1) * dg) / s1, 0.0)
        dh2 = np.where(live2, (dm + np.abs(h2) * dg) / s2, 0.0)
        drho = np.where(live1 & live2, _EPS + 2.0 * dg / s1 + 2.0 * dg / s2, 0.0)
    # a factor of rank one (a zero column): both statistics are multiples of one normal,
    # so rho is +-1 exactly
    rank1 = (((lr[:, 0] == 0) & (lt[:, 0] == 0)) | ((lr[:, 1] == 0) & (lt[:, 1] == 0))) & (
        np.asarray(dl) == 0)
    rho = np.where(rank1 & (rho != 0), np.sign(rho), rho)
    drho = np.where(rank1, 0.0, drho)
    dh1[np.isnan(dh1)] = np.inf
    dh2[np.isnan(dh2)] = np.inf
    drho[np.isnan(drho)] = 2.0
    return h1, h2, np.clip(rho, -1.0, 1.0), wide, (dh1, dh2, drho)


def _mass_with_error(mr, mt, lr, lt, edge, half, dl=0.0):
    """``P(|theta - theta_c| <= half)`` and a bound on its error from the rotated mean
    and factor rows and the factor's error bound dl (see :func:`_rotate`); half in [0,
    pi]. ``edge`` (<= 0): a deterministic half-plane statistic at or above it counts as
    inside."""
    h1, h2, rho, wide, (dh1, dh2, drho) = _half_plane_stats(mr, mt, lr, lt, edge, half, dl)
    mass, err = orthant_with_error(h1, h2, rho, dh1, dh2, drho)
    mass = np.where(wide, 1.0 - mass, mass)
    # half-width 0: the single heading theta_c, i.e. v on the ray along the centre. Only
    # without tangential spread does it carry mass: P(v_r >= 0) when v_t is 0 surely.
    zero = half <= 0.0
    if zero.any():
        sd_r = np.hypot(lr[:, 0], lr[:, 1])
        flat = (lt == 0).all(axis=1) & (mt == 0) & (np.asarray(dl) == 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ray = np.where(sd_r > 0, ndtr(mr / sd_r), (mr >= 0).astype(float))
        mass = np.where(zero, np.where(flat, ray, 0.0), mass)
        err = np.where(zero, np.where(flat, CDF_ERROR, 0.0), err)
    full = half >= np.pi
    return np.where(full, 1.0, mass), np.where(full, 0.0, err)


def _mass(mr, mt, lr, lt, edge, half, dl=0.0):
    """The mass of :func:`_mass_with_error` alone."""
    return _mass_with_error(mr, mt, lr, lt, edge, half, dl)[0]


def centred_interval_mass(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray,
                          half: np.ndarray) -> np.ndarray:
    """``P(|wrap(theta - theta_c)| <= half)`` for ``v ~ N(m, S)``; half in [0, pi]."""
    return centred_interval_mass_with_error(m, S, theta_c, half)[0]


def centred_interval_mass_with_error(m: np.ndarray, S: np.ndarray, theta_c: np.ndarray,
                                     half: np.ndarray):
    """:func:`centred_interval_mass` and a bound on its numerical error (N,) each."""
    mr, mt, lr, lt, dl = _rotate(m, S, theta_c)
    edge = -1e-12 * np.hypot(m[:, 0], m[:, 1])
    return _mass_with_error(mr, mt, lr, lt, edge, np.asarray(half, dtype=np.float64), dl)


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
    *minus its error bound* reaches the target (:func:`orthant_with_error`), so it holds
    at least the target whatever the round-off; where no interval short of the full
    turn can be certified (targets within the error bound of 1), every rotation. It is
    found by a safeguarded Newton iteration on the normal-quantile scale (the derivative
    is the closed-form angle density at the interval's ends; a secant or bisection step
    where it is not finite), started from the normal approximation; each object leaves
    the iteration once its step falls far below the grid spacing. The result is snapped
    to the grid and checked on both neighbours, the only evaluations the guarantee rests
    on; objects that fail the check move one grid point and are checked again, and any
    still failing fall back to bisection. Where ``P(v_r < 0) <= 1e-15`` (the radial
    component almost surely positive) the check first tries the mass's bounds from the
    two half-plane tails, ``1 - t1 - t2 <= mass <= 1 - t1 - t2 + P(v_r < 0)``, without
    Owen's T; the exact mass decides wherever the bounds do not. The mean at the origin
    (any S) is a centre of 0 and a mass of ``w / pi`` for isotropic S, as it should be.
    """
    n = len(m)
    theta_c = np.arctan2(m[:, 1], m[:, 0])
    r = np.hypot(m[:, 0], m[:, 1])
    # the interval is centred on the mean direction itself: radial mean r, tangential 0
    _, _, lr, lt, dl = _rotate(m, S, theta_c)
    srr, stt, srt = _moments(lr, lt)
    zeros = np.zeros(n)
    edge = -1e-12 * r
    target = 1.0 - one_minus_p

    def mass_err(i, x):
        return _mass_with_error(r[i], zeros[i], lr[i], lt[i], edge[i], x, dl[i])

    def f(i, x):
        """The certified mass (value minus error bound) minus the target."""
        mass, err = mass_err(i, x)
        return mass - err - target[i]

    # Where the radial component is almost surely positive, a wedge's mass has tight
    # bounds without Owen's T: with tails t_k = P(U_k < 0) = Phi(-h_k),
    # 1 - t1 - t2 <= mass <= 1 - t1 - t2 + P(U1 < 0, U2 < 0), and U1 + U2 = 2 sin(w) v_r,
    # so the last term is at most P(v_r < 0) = Phi(-r / sd_r) (0 < w <= pi/2).
    with np.errstate(divide="ignore", invalid="ignore"):
        overlap = ndtr(-r / np.sqrt(np.maximum(srr, 0.0)))
    tight = overlap <= _OVERLAP_MAX  # NaN (r = 0 = sd_r) is not

    def f_bounds(i, x):
        """Lower and upper bounds (each (len(i),)) of the certified mass minus the
        target: from the tails where they apply, else both the exact value."""
        fast = tight[i] & (x > 0) & (x <= 0.5 * np.pi)
        lo_f, hi_f = np.empty(i.size), np.empty(i.size)
        k = i[fast]
        if k.size:
            h1, h2, _, _, (dh1, dh2, _) = _half_plane_stats(r[k], zeros[k], lr[k], lt[k],
                                                            edge[k], x[fast], dl[k])
            tails = ndtr(-h1) + ndtr(-h2)
            err = 2.0 * CDF_ERROR + _shift_error(h1, dh1) + _shift_error(h2, dh2)
            lo_f[fast] = one_minus_p[k] - tails - err
            hi_f[fast] = one_minus_p[k] - tails + overlap[k] + err
        if not fast.all():
            lo_f[~fast] = hi_f[~fast] = f(i[~fast], x[~fast])
        return lo_f, hi_f

    def f_lower(i, x):
        """A lower bound of the certified mass minus the target, and whether it is
        known to be below 0 (the exact value computed where the bounds straddle 0)."""
        lo_f, hi_f = f_bounds(i, x)
        open_ = (lo_f < 0) & (hi_f >= 0) & (lo_f != hi_f)
        if open_.any():
            lo_f[open_] = f(i[open_], x[open_])
        return lo_f

    z_target = -ndtri(0.5 * one_minus_p)
    x0 = _start(r, srr, stt, srt, z_target)
    step = np.pi / 2.0 ** _BISECTION_STEPS

    def check(i, jj):
        """Whether grid point jj surely holds the target and the one below does not
        (certified): both in one evaluation; also where each failed."""
        lo_f = f_lower(np.concatenate([i, i]),
                       np.concatenate([jj * step, np.maximum(jj - 1, 0.0) * step]))
        short = lo_f[:i.size] < 0
        over = (jj > 0) & (lo_f[i.size:] >= 0)
        return ~short & ~over, short, over

    hi = np.zeros(n)
    # a single heading: only without tangential spread (or with a zero target)
    maybe = np.flatnonzero((stt <= 1e-200) | (target <= 0))
    point = np.zeros(n, dtype=bool)
    if maybe.size:
        point[maybe] = f(maybe, np.zeros(maybe.size)) >= 0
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
        # bisection on the certified mass; the upper end pi is the full turn, which
        # holds everything whether or not any smaller interval can be certified
        blo, bhi = np.zeros(todo.size), np.full(todo.size, np.pi)
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (blo + bhi)
            good = f(todo, mid) >= 0
            bhi, blo = np.where(good, mid, bhi), np.where(good, blo, mid)
        hi[todo] = bhi
    full = hi >= np.pi * (1 - 1e-9)
    return 0.5 * theta_c, np.where(full, 0.5 * np.pi, 0.5 * hi)


def _start(r, srr, stt, srt, z_target):
    """The normal approximation of the half-width (of theta) holding ``1 - q``, z_target
    ``= -ndtri(q / 2)``: each half-plane statistic's tail at q / 2 (the tails' overlap
    neglected), r sin x = z sd(U_k), a quadratic in tan x for either side; the mean of
    the two angles (without correlation: tan x = z sd_t / sqrt(r^2 - z^2 var_r))."""
    z2 = z_target * z_target
    quad_a = r * r - z2 * srr
    disc = np.sqrt(np.maximum(z2 * z2 * srt * srt + quad_a * z2 * stt, 0.0))
    x0 = 0.5 * (np.arctan2(disc + z2 * srt, quad_a) + np.arctan2(disc - z2 * srt, quad_a))
    return np.clip(np.where(quad_a > 0, x0, 0.5 * np.pi), 1e-9, np.pi * (1 - 1e-9))


def certified_intervals(m: np.ndarray, S: np.ndarray, one_minus_p: np.ndarray):
    """Heading intervals near those of :func:`wedge_half_width`, each with a certified
    tail, at one mass evaluation each (no search): the normal approximation of the
    half-width for ``one_minus_p`` (N, G), then the interval's mass minus its error
    bound (:func:`centred_interval_mass_with_error`). Half-widths are made
    non-decreasing along each row, and the returned tails ``1 - certified mass``
    (N, G), at least 0, are what the intervals hold for sure (not one_minus_p).
    Returns phi_c (N,), delta (N, G) [rad] (as :func:`wedge_half_width`) and the tails.
    """
    n, g = one_minus_p.shape
    theta_c = np.arctan2(m[:, 1], m[:, 0])
    r = np.hypot(m[:, 0], m[:, 1])
    _, _, lr, lt, dl = _rotate(m, S, theta_c)
    srr, stt, srt = _moments(lr, lt)
    rep = np.repeat(np.arange(n), g)
    q = np.clip(one_minus_p.ravel(), 1e-300, 1.0)
    half = _start(r[rep], srr[rep], stt[rep], srt[rep], -ndtri(0.5 * q))

    def tails(x):
        mass, err = _mass_with_error(r[rep], np.zeros(n * g), lr[rep], lt[rep],
                                     -1e-12 * r[rep], x, dl[rep])
        return np.clip(1.0 - (mass - err), 0.0, 1.0)

    # where the approximation is poor (wide spreads), the solver's interval instead
    # (not for tails that the error bounds themselves decide)
    poor = np.flatnonzero((tails(half) > 1.5 * q) & (q < 0.5) & (q > 1e3 * CDF_ERROR))
    if poor.size:
        half[poor] = 2.0 * wedge_half_width(m[rep[poor]], S[rep[poor]], q[poor])[1]
    half = np.maximum.accumulate(half.reshape(n, g), axis=1).ravel()
    return 0.5 * theta_c, 0.5 * half.reshape(n, g), tails(half).reshape(n, g)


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

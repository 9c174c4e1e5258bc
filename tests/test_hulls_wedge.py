"""Exact heading intervals (projected normal wedges) against Monte Carlo and scipy."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from uncertain_objects.heading_wedge import (
    bivariate_normal_cdf,
    centred_interval_mass,
    wedge_half_width,
)


def test_bivariate_cdf_against_scipy():
    rng = np.random.default_rng(0)
    h, k = rng.normal(size=(2, 40)) * 2
    rho = rng.uniform(-0.95, 0.95, 40)
    h[:5] = 0.0
    got = bivariate_normal_cdf(h, k, rho)
    ref = [multivariate_normal([0, 0], [[1, r], [r, 1]]).cdf([a, b]) for a, b, r in zip(h, k, rho)]
    np.testing.assert_allclose(got, ref, atol=1e-7)  # scipy's own integration tolerance


@pytest.mark.parametrize("case", range(6))
def test_interval_mass_against_monte_carlo(case):
    rng = np.random.default_rng(case)
    m = rng.normal(size=2) * rng.uniform(0, 1)
    a = rng.normal(size=(2, 2)) * 0.5
    S = a @ a.T
    if case == 0:
        S[1, :] = S[:, 1] = 0.0  # singular
    n = 200_000
    v = rng.multivariate_normal(m, S, n)
    th = np.arctan2(v[:, 1], v[:, 0])
    tc = np.arctan2(m[1], m[0])
    for half in [0.1, 1.0, 2.0, 3.0]:
        got = centred_interval_mass(m[None], S[None], np.array([tc]), np.array([half]))[0]
        mc = np.mean(np.abs(np.mod(th - tc + np.pi, 2 * np.pi) - np.pi) <= half)
        assert got == pytest.approx(mc, abs=4 * np.sqrt(0.25 / n))


def test_half_width_holds_target_and_is_monotone():
    rng = np.random.default_rng(4)
    m = rng.normal(size=(50, 2))
    a = rng.normal(size=(50, 2, 2)) * 0.3
    S = a @ np.swapaxes(a, 1, 2)
    prev = np.zeros(50)
    for q in [0.5, 0.2, 0.1, 0.05, 0.01]:
        phi_c, delta = wedge_half_width(m, S, np.full(50, q))
        mass = centred_interval_mass(m, S, 2 * phi_c, 2 * delta)
        assert (mass >= 1 - q - 1e-12).all()
        assert (delta >= prev).all()
        prev = delta
    # zero covariance: a single heading
    _, delta = wedge_half_width(m, np.zeros((50, 2, 2)), np.full(50, 0.05))
    assert (delta == 0).all()


# --- the fast solver against straightforward references ------------------------------

_STEP = np.pi / 2.0 ** 32  # the half-width grid of theta


def _reference_mass(m, S, theta_c, half):
    """The wedge mass straight from the definition: the two half-planes' normals in the
    sensor frame, their statistics by einsum, the bivariate normal orthant."""
    wide = half > 0.5 * np.pi
    w = np.where(wide, np.pi - half, half)
    centre = np.where(wide, theta_c + np.pi, theta_c)
    a, b = centre - w, centre + w
    u1 = np.stack([-np.sin(a), np.cos(a)], axis=-1)
    u2 = np.stack([np.sin(b), -np.cos(b)], axis=-1)
    m1, m2 = np.einsum("ni,ni->n", u1, m), np.einsum("ni,ni->n", u2, m)
    s1 = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", u1, S, u1), 0.0))
    s2 = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", u2, S, u2), 0.0))
    c12 = np.einsum("ni,nij,nj->n", u1, S, u2)
    edge = -1e-12 * np.hypot(m[:, 0], m[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = np.where(s1 > 1e-300, m1 / s1, np.where(m1 >= edge, 40.0, -40.0))
        h2 = np.where(s2 > 1e-300, m2 / s2, np.where(m2 >= edge, 40.0, -40.0))
        rho = np.where((s1 > 1e-300) & (s2 > 1e-300), c12 / (s1 * s2), 0.0)
    mass = bivariate_normal_cdf(h1, h2, rho)
    return np.where(wide, 1.0 - mass, mass)


def _reference_half_width(m, S, one_minus_p):
    """32-step bisection over [0, pi] of the reference mass (what the solver must find)."""
    tc = np.arctan2(m[:, 1], m[:, 0])
    lo, hi = np.zeros(len(m)), np.full(len(m), np.pi)
    point = _reference_mass(m, S, tc, lo) >= 1 - one_minus_p
    for _ in range(32):
        mid = 0.5 * (lo + hi)
        good = _reference_mass(m, S, tc, mid) >= 1 - one_minus_p
        hi, lo = np.where(good, mid, hi), np.where(good, lo, mid)
    hi = np.where(point, 0.0, hi)
    return 0.5 * tc, np.where(hi >= np.pi * (1 - 1e-9), 0.5 * np.pi, 0.5 * hi)


def _random_heading_pairs(seed, n):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, 2)) * rng.uniform(0.05, 1.5, (n, 1))
    a = rng.normal(size=(n, 2, 2)) * rng.uniform(1e-3, 0.5, (n, 1, 1))
    S = a @ np.swapaxes(a, 1, 2)
    S[: n // 8, 1, :] = S[: n // 8, :, 1] = 0.0  # singular
    # from_pose-like: wrapped-normal moments, axes along and across the mean
    k = slice(n // 8, n // 2)
    s = rng.uniform(0.01, 1.2, n)[k]
    mu = rng.uniform(-np.pi, np.pi, n)[k]
    aa = -np.expm1(-s ** 2)
    m[k] = (np.exp(-0.5 * s ** 2) * np.stack([np.cos(mu), np.sin(mu)])).T
    S[k, 0, 0] = aa * (np.sin(mu) ** 2 + 0.5 * aa * np.cos(2 * mu))
    S[k, 1, 1] = aa * (np.cos(mu) ** 2 - 0.5 * aa * np.cos(2 * mu))
    S[k, 0, 1] = S[k, 1, 0] = -0.5 * aa * (1 - aa) * np.sin(2 * mu)
    return m, S, rng.uniform(1e-6, 0.9, n)


@pytest.mark.parametrize("seed", range(3))
def test_interval_mass_matches_reference(seed):
    m, S, _ = _random_heading_pairs(seed, 400)
    rng = np.random.default_rng(seed + 10)
    tc = np.arctan2(m[:, 1], m[:, 0]) + rng.normal(0, 0.3, len(m))
    half = rng.uniform(0, np.pi, len(m))
    np.testing.assert_allclose(centred_interval_mass(m, S, tc, half),
                               _reference_mass(m, S, tc, half), rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_half_width_matches_bisection_reference(seed):
    m, S, q = _random_heading_pairs(seed, 300)
    phi_c, delta = wedge_half_width(m, S, q)
    ref_c, ref_d = _reference_half_width(m, S, q)
    np.testing.assert_array_equal(phi_c, ref_c)
    # the same grid point, up to round-off of the mass moving it by one below; above,
    # the charged error bound may move it a few points (never below the reference's)
    assert (ref_d - delta).max() <= 0.5 * _STEP * 1.001
    assert (delta - ref_d).max() <= 8 * _STEP
    full = delta == 0.5 * np.pi
    mass = _reference_mass(m, S, 2 * phi_c, 2 * delta)
    assert (full | (mass >= 1 - q - 1e-14)).all()
    assert not np.isnan(delta).any()


def test_mass_bounds_without_owens_t():
    # 1 - t1 - t2 <= mass <= 1 - t1 - t2 + P(v_r < 0) for half-widths in (0, pi/2]
    from scipy.special import ndtr

    from uncertain_objects.heading_wedge import _half_plane_stats, _mass, _rotate

    m, S, _ = _random_heading_pairs(7, 500)
    r = np.hypot(m[:, 0], m[:, 1])
    _, _, lr, lt, _ = _rotate(m, S, np.arctan2(m[:, 1], m[:, 0]))
    z = np.zeros(len(m))
    x = np.random.default_rng(7).uniform(1e-6, 0.5 * np.pi, len(m))
    h1, h2, _, _, _ = _half_plane_stats(r, z, lr, lt, -1e-12 * r, x)
    low = 1 - ndtr(-h1) - ndtr(-h2)
    with np.errstate(divide="ignore", invalid="ignore"):
        over = np.nan_to_num(ndtr(-r / np.sqrt(np.einsum("ni,ni->n", lr, lr))), nan=1.0)
    exact = _mass(r, z, lr, lt, -1e-12 * r, x)
    assert (low <= exact + 1e-15).all() and (exact <= low + over + 1e-15).all()


def test_zero_half_width_mass():
    # half-width 0 is a single heading: mass 0 with tangential spread, P(v_r >= 0)
    # without it (two half-planes through the origin meet in a line there, not a ray)
    from scipy.special import ndtr

    from uncertain_objects.heading_wedge import _mass, _rotate

    m, S, _ = _random_heading_pairs(3, 200)
    # radial-only covariances (the factor's tangential row exactly 0) on the first 20
    m[:20] = np.stack([np.linspace(1e-3, 0.7, 20), np.zeros(20)], 1)
    S[:20] = 0.0
    S[:20, 0, 0] = np.linspace(0.01, 2.0, 20)
    tc = np.arctan2(m[:, 1], m[:, 0])
    mr, mt, lr, lt, dl = _rotate(m, S, tc)
    z = np.zeros(len(m))
    mass0 = _mass(mr, z, lr, lt, -1e-12 * np.abs(mr), z, dl)
    flat = (lt == 0).all(axis=1)
    assert flat[:20].all() and not flat[20:].any()
    np.testing.assert_allclose(mass0[:20], ndtr(np.abs(m[:20, 0]) / np.sqrt(S[:20, 0, 0])),
                               rtol=1e-12)
    assert (mass0[20:] == 0.0).all()


def test_bivariate_cdf_against_mpmath_at_the_hard_points():
    """Owen's T form against mpmath's quadrature of the defining integral: h = k = 0
    (1/4 + asin(rho) / (2 pi)), tiny h and k of either sign, rho near +-1, big |h|; the
    error stays inside the budget CDF_ERROR (plus the closed form's charge near +-1)."""
    import mpmath as mp

    from uncertain_objects.heading_wedge import CDF_ERROR, orthant_with_error

    mp.mp.dps = 30

    def ref(h, k, rho):
        if rho in (1.0, -1.0):
            return mp.ncdf(min(h, k)) if rho > 0 else max(mp.mpf(0), mp.ncdf(h) + mp.ncdf(k) - 1)
        sq = mp.sqrt(1 - mp.mpf(rho) ** 2)
        f = lambda x: mp.npdf(x) * mp.ncdf((k - rho * x) / sq)  # noqa: E731
        x0 = k / rho if rho else mp.mpf(0)  # where the inner CDF jumps (width sq)
        cuts = sorted({min(h, c) for c in (mp.mpf(0), x0 - 20 * sq, x0, x0 + 20 * sq)})
        return mp.quad(f, [-mp.inf] + cuts + [h])

    pts = [(0.0, 0.0, r) for r in (-0.999, -0.5, 0.0, 0.5, 0.999)]
    pts += [(1e-200, -1e-200, 0.3), (-1e-200, 1e-200, -0.3), (1e-8, 1e-8, 0.7),
            (0.0, -1.0, 0.2), (-1.0, 0.0, 0.2), (0.0, 2.0, -0.6), (2.0, 0.3, 1.0 - 1e-9),
            (0.4, 0.4, 1.0 - 1e-14), (0.4, -0.4, -1.0 + 1e-14), (-6.0, 5.0, 0.3),
            (8.0, 8.0, -0.9), (1.3, -2.1, 1.0), (0.5, 0.5, -1.0)]
    for h, k, rho in pts:
        got, err = orthant_with_error(np.array([h]), np.array([k]), np.array([rho]))
        exact = float(ref(mp.mpf(h), mp.mpf(k), rho))
        assert abs(float(got[0]) - exact) <= err[0], (h, k, rho, got, exact, err)
        if abs(rho) < 1 - 1e-13:
            assert err[0] == CDF_ERROR
    assert orthant_with_error(np.zeros(1), np.zeros(1), np.full(1, 0.5))[0][0] == (
        pytest.approx(1 / 3, abs=1e-15))


def test_half_width_nested_in_level_against_reference():
    m, S, _ = _random_heading_pairs(11, 200)
    prev = np.zeros(len(m))
    for q in [0.5, 0.1, 0.01, 1e-4, 1e-7]:
        _, delta = wedge_half_width(m, S, np.full(len(m), q))
        assert (delta >= prev).all()
        prev = delta

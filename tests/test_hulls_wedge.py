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

"""Per-axis position scales: recovered where the errors differ by axis (where one shared
scale cannot be right), singular and zero variances, the covariance blocks, persistence,
and the harness's option."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from uncertain_objects.boxes import UncertainBoxes
from uncertain_objects.calibration import AXIS_GROUPS, GROUPS, Calibrator
from uncertain_objects.variance_scales import (
    expand_scales,
    fit_variance_scales,
    scale_covariances,
)

AX, AY = 4.0, 0.5  # true error variance over the reported one, along x and along y


def _anisotropic(n, rng):
    """Detections whose reported position covariance (correlated x-y, varied) is AX too
    small along x and 1 / AY too large along y: truth - mean ~ N(0, D C D) with
    D = diag(sqrt(AX), sqrt(AY)); extent and heading reported right."""
    mean = np.column_stack([rng.uniform(-40, 40, n), rng.uniform(-20, 20, n),
                            np.full(n, np.log(4.5)), np.full(n, np.log(1.9)),
                            np.zeros(n), np.ones(n)])
    cov = np.zeros((n, 6, 6))
    sx, sy = rng.uniform(0.2, 1.0, n), rng.uniform(0.1, 0.5, n)
    rho = rng.uniform(-0.6, 0.6, n)
    cov[:, 0, 0], cov[:, 1, 1] = sx ** 2, sy ** 2
    cov[:, 0, 1] = cov[:, 1, 0] = rho * sx * sy
    cov[:, 2, 2] = cov[:, 3, 3] = 0.03 ** 2
    cov[:, 4, 4] = cov[:, 5, 5] = 0.05 ** 2
    true = scale_covariances(cov, [AX, AY, 1.0, 1.0])
    truth = mean.copy()
    L = np.linalg.cholesky(true[:, :2, :2])
    truth[:, :2] += np.einsum("kij,kj->ki", L, rng.standard_normal((n, 2)))
    truth[:, 2:4] += rng.standard_normal((n, 2)) * 0.03
    return UncertainBoxes(mean, cov=cov, labels=["Car"] * n), truth


def test_per_axis_scales_recover_each_axis_where_one_scale_cannot():
    rng = np.random.default_rng(3)
    n = 4000
    boxes, truth = _anisotropic(n, rng)
    fit = fit_variance_scales(boxes.mean, boxes.cov, truth, per_axis=True)
    assert len(fit.scales) == 4 and fit.n_used[:2] == (n, n)
    for s, se, want in zip(fit.scales[:2], fit.scale_se[:2], (AX, AY)):
        assert se == pytest.approx(s * math.sqrt(2 / n))
        assert abs(s - want) < 4 * want * math.sqrt(2 / n), (s, want)  # 4 standard errors
    shared = fit_variance_scales(boxes.mean, boxes.cov, truth).scales[0]
    assert AY * 1.5 < shared < AX / 1.5  # one scale sits between the axes, right for neither


def test_zero_and_singular_axis_variances():
    rng = np.random.default_rng(5)
    boxes, truth = _anisotropic(600, rng)
    cov = boxes.cov.copy()
    cov[:200, 0, :] = cov[:200, :, 0] = 0.0  # x known exactly: no information on s_x
    fit = fit_variance_scales(boxes.mean, cov, truth, per_axis=True)
    assert fit.n_used[:2] == (400, 600)
    cov[:, 0, :] = cov[:, :, 0] = 0.0  # no detection informs s_x
    fit = fit_variance_scales(boxes.mean, cov, truth, per_axis=True)
    assert fit.scales[0] == 1.0 and fit.scale_se[0] == math.inf and fit.n_used[0] == 0
    assert fit.n_used[1] == 600 and np.isfinite(fit.scale_se[1])


def test_four_scales_scale_the_blocks_and_keep_psd():
    rng = np.random.default_rng(8)
    a = rng.standard_normal((6, 6))
    cov = a @ a.T
    s = np.array([4.0, 0.25, 2.0, 9.0])
    out = scale_covariances(cov, s)
    d = np.sqrt([4.0, 0.25, 2.0, 2.0, 9.0, 9.0])
    np.testing.assert_allclose(out, cov * d[:, None] * d[None, :], rtol=1e-15)
    assert out[0, 1] == pytest.approx(cov[0, 1] * 1.0)  # sqrt(4 * 0.25)
    assert np.linalg.eigvalsh(out).min() > -1e-12
    np.testing.assert_array_equal(expand_scales(np.ones((2, 4)) * [1, 2, 3, 4])[1],
                                  [1, 2, 3, 3, 4, 4])
    for bad in ([1.0, 2.0], [1.0, 0.0, 1.0, 1.0]):
        with pytest.raises(ValueError, match="scales"):
            scale_covariances(cov, bad)


def test_per_axis_calibrator_round_trips_and_older_files_still_load(tmp_path):
    rng = np.random.default_rng(9)
    boxes, truth = _anisotropic(800, rng)
    cal = Calibrator.fit(boxes, truth, p_levels=(0.9,), per_axis=True)
    assert cal.groups == AXIS_GROUPS and len(cal.scales("Car")) == 4
    assert set(cal.summary()["pooled"]["scales"]) == set(AXIS_GROUPS)
    path = tmp_path / "c.json"
    cal.save(path)
    assert Calibrator.load(path) == cal
    # the applied covariance is the per-axis one
    np.testing.assert_allclose(cal.apply(boxes).cov,
                               scale_covariances(boxes.cov, cal.scales("Car")))
    # a file whose classes disagree on the groups is refused
    d = json.loads(path.read_text())
    d["pooled"]["scales"] = d["pooled"]["scales"][1:]
    d["pooled"]["scale_se"] = d["pooled"]["scale_se"][1:]
    d["pooled"]["n_used"] = d["pooled"]["n_used"][1:]
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="scales must be 3"):
        Calibrator.load(path)
    shipped = Path(__file__).parents[1] / "detector" / "weights" / "l1_dropout.calib.json"
    old = Calibrator.load(shipped)  # a version 2 file: one position scale
    assert json.loads(shipped.read_text())["version"] == 2 and old.groups == GROUPS


def test_per_axis_calibrated_hulls_are_smaller_at_the_same_coverage():
    """Fresh detections of the same kind: both calibrators cover at nominal (conformal),
    the per-axis one with smaller hulls, since its shape is right."""
    rng = np.random.default_rng(11)
    fit_b, fit_t = _anisotropic(1500, rng)
    test_b, test_t = _anisotropic(1500, rng)
    from uncertain_objects.boxes import box_corners

    corners = box_corners(test_t[:, 0], test_t[:, 1],
                          0.5 * np.arctan2(test_t[:, 4], test_t[:, 5]),
                          np.exp(test_t[:, 2]), np.exp(test_t[:, 3]))
    areas, covered = [], []
    for per_axis in (False, True):
        cal = Calibrator.fit(fit_b, fit_t, p_levels=(0.9,), per_axis=per_axis)
        hulls = cal.hulls(test_b, 0.9)
        covered.append(float(np.mean([h.contains(c) for h, c in zip(hulls, corners)])))
        areas.append(float(np.median([h.area for h in hulls])))
    # coverage given the calibration set: Beta, sd about sqrt(p (1 - p) / (n + 2)); the
    # fresh set adds binomial noise p (1 - p) / n
    sd = math.sqrt(0.9 * 0.1 * (1 / 1502 + 1 / 1500))
    assert all(0.9 - 3 * sd <= c <= 0.9 + 1 / 1501 + 3 * sd for c in covered), covered
    assert areas[1] < 0.9 * areas[0], areas


def test_harness_option_reaches_both_calibrations():
    import argparse

    from sim_harness.cli import _base_config, add_arguments
    from sim_harness.horizon_calibration import calibration_key

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    cfg = _base_config(ap.parse_args(["--calibrate-per-axis"]), "cruise")
    assert cfg.calibration_per_axis is True
    assert calibration_key(cfg).calibration_per_axis is True
    assert _base_config(ap.parse_args([]), "cruise").calibration_per_axis is False

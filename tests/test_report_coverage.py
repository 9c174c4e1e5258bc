"""Hull coverage tables on synthetic detections whose truth is drawn from a known
distribution: right variances give nominal coverage, wrong ones do not, calibration
repairs them. Tolerances are 3 binomial standard errors of the sample size."""

import numpy as np
import pytest
from test_report_support import synthetic_boxes

from detector.report.coverage import coverage_cell, hull_coverage
from uncertain_objects import Calibrator


def _se(p, n):
    return np.sqrt(p * (1 - p) / n)


def test_coverage_cell_counts_and_skips_nan():
    c = coverage_cell(np.array([1.0, 0.0, np.nan, 1.0]), np.array([2.0, 4.0, 100.0, 3.0]))
    assert (c["n"], c["k"]) == (3, 2) and c["coverage"] == pytest.approx(2 / 3)
    assert c["mean_area_ratio"] == pytest.approx(3.0)
    assert c["ci95"][0] < 2 / 3 < c["ci95"][1]


def test_sampled_hulls_reach_nominal_on_right_variances():
    n = 120
    boxes, corners = synthetic_boxes(n, seed=11)
    r = hull_coverage(boxes, corners, p_levels=(0.9,), methods=("median", "joint", "sampled"),
                      max_mc=n)
    t = r["table"]
    cov_s = t["sampled"]["0.9"]["all"]["coverage"]
    # sampled picks the level with confidence 1 - delta over its default count: at most ~1
    # point above nominal, plus sampling error of n objects
    assert 0.9 - 3 * _se(0.9, n) <= cov_s <= 0.9 + 3 * _se(0.9, n) + 0.02
    assert t["joint"]["0.9"]["all"]["coverage"] >= 0.9 - 3 * _se(0.9, n)
    assert t["median"]["0.9"]["all"]["coverage"] < 0.1
    # the joint family is looser than the sampled level: larger hulls
    assert t["joint"]["0.9"]["all"]["mean_area_ratio"] > t["sampled"]["0.9"]["all"][
        "mean_area_ratio"]
    assert r["n_mc"] == n and sum(c["n"] for c in t["joint"]["0.9"]["by_distance"]) == n


def test_calibration_brings_under_reported_variances_to_nominal():
    # the detector reports a quarter of the true variance (std half the truth)
    cal_boxes, cal_corners = synthetic_boxes(500, seed=1, miscal=0.25)
    cal = Calibrator.fit(cal_boxes, cal_corners)
    assert cal.scales("Car")[0] == pytest.approx(4.0, rel=0.2)
    n = 600
    boxes, corners = synthetic_boxes(n, seed=2, miscal=0.25)
    r = hull_coverage(boxes, corners, p_levels=(0.9, 0.95), methods=("joint", "calibrated"),
                      calibrator=cal)
    for p in (0.9, 0.95):
        c = r["table"]["calibrated"][str(p)]["all"]["coverage"]
        # conformal: exact up to the calibration set's own finite-sample wiggle
        tol = 3 * np.sqrt(_se(p, n) ** 2 + _se(p, 500) ** 2)
        assert abs(c - p) <= tol, (p, c)
    assert r["table"]["joint"]["0.9"]["all"]["coverage"] < 0.9 - 3 * _se(0.9, n)
    curve = r["curve"]
    i = int(np.argmin(np.abs(np.array(curve["p"]) - 0.9)))
    assert abs(curve["calibrated"][i] - curve["p"][i]) <= 3 * np.sqrt(2) * _se(0.9, n) + 0.02


def test_bad_input_names_the_field():
    boxes, corners = synthetic_boxes(3, seed=0)
    with pytest.raises(ValueError, match="true_corners"):
        hull_coverage(boxes, corners[:2])
    with pytest.raises(ValueError, match="methods"):
        hull_coverage(boxes, corners, methods=("jiont",))
    with pytest.raises(ValueError, match="max_mc"):
        hull_coverage(boxes, corners, max_mc=0)

"""The paper's hull: percentile headings, zero variance, its coverage deficit."""

import numpy as np
import pytest
from catalogue import CATALOGUE

from uncertain_objects.boxes import UncertainBox
from uncertain_objects.hull import confidence_hull
from uncertain_objects.hull_paper import percentile_heading_range
from uncertain_objects.sampling import sample_footprints


def test_zero_variance_is_the_box():
    box = CATALOGUE["zero_variance"]
    v = confidence_hull(box, 0.95, method="paper").vertices
    d = np.linalg.norm(v[:, None, :] - box.corners()[None], axis=-1)
    assert len(v) == 4 and d.min(axis=1).max() < 1e-9


def test_percentile_headings_by_hand_beyond_45_degrees():
    # yaw 60 deg: 2 phi = 120 deg, cos 2phi < 0, where the seed's atan formula folds over
    yaw = np.deg2rad(60.0)
    mean = np.array([[0, 0, 1, 0.5, np.sin(2 * yaw), np.cos(2 * yaw)]])
    var = np.array([[0, 0, 0, 0, 0.01, 0.01]])
    z = 1.6448536269514722  # Phi^-1(0.95)
    lo, hi = percentile_heading_range(mean, var, 0.95)
    s = np.sin(2 * yaw) + np.array([-1, 1]) * 0.1 * z
    c = np.cos(2 * yaw) + np.array([-1, 1]) * 0.1 * z
    # by hand, in the second quadrant the smallest angle is at (s_hi, c_hi) and the
    # largest at (s_lo, c_lo)
    assert lo[0] == pytest.approx(0.5 * np.arctan2(s[1], c[1]))
    assert hi[0] == pytest.approx(0.5 * np.arctan2(s[0], c[0]))
    assert lo[0] < yaw < hi[0]
    # the seed's formula gives an interval that misses the true heading here
    seed = 0.5 * np.arctan(np.array([s[0] / c[1], s[1] / c[0]]))
    assert not (seed.min() <= yaw <= seed.max())
    assert np.all(seed < 0)


def test_percentile_box_holding_origin_gives_full_rotation():
    lo, hi = percentile_heading_range(np.array([[0, 0, 1, 0.5, 0.05, 0.05]]),
                                      np.array([[0, 0, 0, 0, 0.1, 0.1]]), 0.9)
    assert lo[0] == pytest.approx(-np.pi / 2) and hi[0] == pytest.approx(np.pi / 2)


def test_coverage_falls_below_p_for_a_typical_car():
    # each face bounded separately: the joint coverage is below p (the paper's deficit)
    box = UncertainBox.from_pose(10.0, 2.0, 0.3, 4.5, 1.9, std_x=0.4, std_y=0.25,
                                 std_yaw=0.1, std_length=0.4, std_width=0.15)
    n = 20_000
    fp = sample_footprints(box, n, rng=3)
    for p in [0.9, 0.95]:
        cov = confidence_hull(box, p, method="paper").contains(fp).mean()
        assert cov < p - 3 * np.sqrt(p * (1 - p) / n)


def test_seeded_reproducible_and_ccw():
    box = CATALOGUE["from_pose_car"]
    a = confidence_hull(box, 0.95, method="paper", rng=4)
    b = confidence_hull(box, 0.95, method="paper", rng=4)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert a.area > 0 and a.polygon.is_valid
    assert a.polygon.area == pytest.approx(a.area)

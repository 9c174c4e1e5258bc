"""sample_footprints: shapes, moments of the drawn footprints, degenerate covariances."""

import numpy as np
import pytest

from uncertain_objects.boxes import UncertainBox, UncertainBoxes
from uncertain_objects.sampling import sample_footprints


def test_zero_variance_gives_the_box():
    b = UncertainBox([1, 2, np.log(4), np.log(2), np.sin(0.6), np.cos(0.6)])
    s = sample_footprints(b, 7, rng=0)
    assert s.shape == (7, 4, 2)
    np.testing.assert_allclose(s, np.broadcast_to(b.corners(), s.shape), atol=1e-12)


def test_moments_of_centre_extent_and_heading():
    b = UncertainBox.from_pose(3.0, -1.0, 0.4, 4.0, 2.0, std_x=0.5, std_y=0.2, std_yaw=0.05,
                               std_length=0.2, std_width=0.1)
    n = 50_000
    s = sample_footprints(b, n, rng=11)
    centre = s.mean(axis=1)
    se = np.array([0.5, 0.2]) / np.sqrt(n)
    assert np.all(np.abs(centre.mean(0) - [3.0, -1.0]) < 4 * se)
    assert np.std(centre[:, 0]) == pytest.approx(0.5, rel=0.02)
    length = np.linalg.norm(s[:, 0] - s[:, 3], axis=1)  # front-right to rear-right
    width = np.linalg.norm(s[:, 0] - s[:, 1], axis=1)
    assert np.median(length) == pytest.approx(4.0, rel=0.01)
    assert np.std(length) == pytest.approx(0.2, rel=0.05)
    assert np.median(width) == pytest.approx(2.0, rel=0.01)
    d = s[:, 0] - s[:, 3]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    assert np.mean(yaw) == pytest.approx(0.4, abs=4 * 0.05 / np.sqrt(n) + 1e-3)
    # the sampled (sin, cos) pair is Gaussian, so the heading std is close to std_yaw
    assert np.std(yaw) == pytest.approx(0.05, rel=0.05)


def test_singular_covariance_and_batch():
    cov = np.zeros((6, 6))
    cov[0, 0] = cov[1, 1] = cov[0, 1] = cov[1, 0] = 1.0  # x = y + const
    b = UncertainBox([0, 5, 0, 0, 0, 1], cov=cov)
    s = sample_footprints(b, 1000, rng=1)
    c = s.mean(axis=1)
    np.testing.assert_allclose(c[:, 1] - c[:, 0], 5.0, atol=1e-9)
    bs = UncertainBoxes.from_list([b, b, b])
    sb = sample_footprints(bs, 10, rng=np.random.default_rng(2))
    assert sb.shape == (3, 10, 4, 2) and np.isfinite(sb).all()


def test_seeded_reproducible_and_bad_input():
    b = UncertainBox([0, 0, 1, 0.5, 0, 1], var=np.full(6, 0.1))
    np.testing.assert_array_equal(sample_footprints(b, 5, rng=3), sample_footprints(b, 5, rng=3))
    with pytest.raises(ValueError, match="n must"):
        sample_footprints(b, -1)
    with pytest.raises(ValueError, match="rng"):
        sample_footprints(b, 3, rng="seed")
    with pytest.raises(ValueError, match="box"):
        sample_footprints(np.zeros(6), 3)

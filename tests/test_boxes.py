"""UncertainBox / UncertainBoxes: canonical form, from_pose moments, transform, JSON, validation."""

import numpy as np
import pytest

from uncertain_objects.boxes import UncertainBox, UncertainBoxes, box_corners


def _mean(x=1.0, y=2.0, l=4.0, w=2.0, yaw=0.3):
    return np.array([x, y, np.log(l), np.log(w), np.sin(2 * yaw), np.cos(2 * yaw)])


def test_properties_and_corners_by_hand():
    b = UncertainBox(_mean(yaw=np.pi / 4))
    assert b.length == pytest.approx(4.0) and b.width == pytest.approx(2.0)
    assert b.yaw == pytest.approx(np.pi / 4)
    h = np.sqrt(0.5)
    # front-right corner: centre + 2 * (h, h) + 1 * (h, -h)
    np.testing.assert_allclose(b.corners()[0], [1 + 3 * h, 2 + h], atol=1e-12)
    c = b.corners()
    area2 = np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area2 / 2 == pytest.approx(8.0)  # positive: counter-clockwise


def test_yaw_from_off_circle_mean():
    b = UncertainBox([0, 0, 1, 0, 0.1 * np.sin(1.2), 0.1 * np.cos(1.2)])
    assert b.yaw == pytest.approx(0.6)


def test_canonical_swap_same_footprint_and_covariance():
    var = np.array([0.1, 0.2, 0.03, 0.04, 0.05, 0.06])
    cov = np.diag(var)
    cov[2, 4] = cov[4, 2] = 0.01
    cov[3, 5] = cov[5, 3] = -0.02
    b = UncertainBox(_mean(l=2.0, w=4.0, yaw=0.3), cov=cov)
    assert b.length == pytest.approx(4.0) and b.width == pytest.approx(2.0)
    assert np.mod(b.yaw - 0.3 - np.pi / 2, np.pi) == pytest.approx(0.0, abs=1e-12)
    # same footprint as the given one (as a point set)
    given = box_corners(1.0, 2.0, 0.3, 2.0, 4.0)
    got = b.corners()
    assert {tuple(np.round(p, 9)) for p in given} == {tuple(np.round(p, 9)) for p in got}
    # log l <-> log w swapped; (sin, cos) negated: cov(log l', sin') = cov(log w, -sin) = 0
    np.testing.assert_allclose(np.diag(b.cov), [0.1, 0.2, 0.04, 0.03, 0.05, 0.06])
    assert b.cov[3, 4] == pytest.approx(-0.01) and b.cov[2, 5] == pytest.approx(0.02)
    assert b.cov[2, 4] == 0.0


def test_zero_variance_default_and_var_diagonal():
    b = UncertainBox(_mean())
    assert np.all(b.cov == 0) and b.var.shape == (6,)
    b = UncertainBox(_mean(), var=[1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(b.cov, np.diag([1.0, 2, 3, 4, 5, 6]))


def test_from_pose_wrapped_normal_moments_against_monte_carlo():
    yaw, std_yaw = 0.7, 0.4
    b = UncertainBox.from_pose(1.0, 2.0, yaw, 4.0, 2.0, 0.1, 0.2, std_yaw, 0.4, 0.1)
    rng = np.random.default_rng(3)
    n = 400_000
    th = 2 * rng.normal(yaw, std_yaw, n)
    sc = np.stack([np.sin(th), np.cos(th)], 1)
    # sin/cos are bounded by 1: the standard error of a mean is <= 1/sqrt(n)
    np.testing.assert_allclose(b.mean[4:], sc.mean(0), atol=4 / np.sqrt(n))
    np.testing.assert_allclose(b.cov[4:, 4:], np.cov(sc.T), atol=4 / np.sqrt(n))
    assert b.yaw == pytest.approx(yaw)
    assert np.linalg.eigvalsh(b.cov[4:, 4:]).min() > 1e-4  # full rank, unlike linearised
    assert b.length == pytest.approx(4.0)  # the median
    assert b.cov[2, 2] == pytest.approx(np.log(1 + 0.1 ** 2))
    assert b.cov[0, 0] == pytest.approx(0.01) and b.cov[1, 1] == pytest.approx(0.04)


def test_from_pose_tiny_heading_std_no_cancellation():
    b = UncertainBox.from_pose(0, 0, 0.3, 4, 2, std_yaw=1e-7)
    # Var[theta] = 4e-14: Var of the heading pair's tangent component is s^2 = 4e-14
    assert np.trace(b.cov[4:, 4:]) == pytest.approx(4e-14, rel=1e-6)


def test_transform_by_hand():
    cov = np.diag([0.4, 0.1, 0.0, 0.0, 0.02, 0.0])
    b = UncertainBox(_mean(x=1.0, y=0.0, yaw=0.0), cov=cov)
    t = b.transform((2.0, 3.0, np.pi / 2))
    np.testing.assert_allclose([t.x, t.y], [2.0, 4.0], atol=1e-12)
    assert t.yaw == pytest.approx(np.pi / 2)
    # x-variance becomes y-variance; heading pair turned by pi: sin' = -sin, cos' = -cos
    np.testing.assert_allclose(np.diag(t.cov), [0.1, 0.4, 0, 0, 0.02, 0.0], atol=1e-12)
    np.testing.assert_allclose(t.mean[4:], [0.0, -1.0], atol=1e-12)
    # round trip
    back = t.transform((-3.0, 2.0, -np.pi / 2))
    np.testing.assert_allclose(back.mean, b.mean, atol=1e-12)
    np.testing.assert_allclose(back.cov, b.cov, atol=1e-12)


def test_transform_matches_transformed_samples():
    rng = np.random.default_rng(5)
    a = rng.standard_normal((6, 6)) * 0.1
    b = UncertainBox(_mean(yaw=0.4), cov=a @ a.T)
    t = b.transform((1.0, -2.0, 0.9))
    ys = rng.multivariate_normal(b.mean, b.cov, 200_000)
    th = 0.9
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    phi = 0.5 * np.arctan2(ys[:, 4], ys[:, 5])
    r = np.hypot(ys[:, 4], ys[:, 5])
    out = np.column_stack([ys[:, :2] @ R.T + [1.0, -2.0], ys[:, 2:4],
                           r * np.sin(2 * (phi + th)), r * np.cos(2 * (phi + th))])
    np.testing.assert_allclose(t.mean, out.mean(0), atol=5e-3)
    np.testing.assert_allclose(t.cov, np.cov(out.T), atol=5e-3)


def test_transform_variance_parts_and_json_class_probs():
    b = UncertainBox(_mean(yaw=0.0), var=[0.4, 0.1, 0.01, 0.02, 0.03, 0.0],
                     var_epistemic=[0.3, 0.1, 0.01, 0.02, 0.03, 0.0],
                     var_aleatoric=[0.1, 0.0, 0, 0, 0, 0], class_probs=[0.7, 0.2, 0.1])
    t = b.transform((0.0, 0.0, np.pi / 4))
    # at 45 degrees x and y variances mix half and half; the heading pair turns by 90
    np.testing.assert_allclose(t.var_epistemic, [0.2, 0.2, 0.01, 0.02, 0.0, 0.03],
                               atol=1e-12)
    np.testing.assert_allclose(t.var_aleatoric[:2], [0.05, 0.05], atol=1e-12)
    np.testing.assert_allclose(t.var, t.var_epistemic + t.var_aleatoric, atol=1e-12)
    bs = UncertainBoxes.from_list([b, b])
    back = UncertainBoxes.from_json(bs.to_json())
    np.testing.assert_array_equal(back.class_probs, bs.class_probs)
    np.testing.assert_array_equal(back.var_aleatoric, bs.var_aleatoric)


def test_batch_indexing_iteration_and_from_list():
    rng = np.random.default_rng(1)
    mean = np.column_stack([rng.normal(size=(5, 2)), np.log([4, 4, 2, 4, 4]),
                            np.log([2, 2, 3, 2, 2]), np.zeros(5), np.ones(5)])
    bs = UncertainBoxes(mean, var=rng.uniform(0, 0.1, (5, 6)), labels=list("abcde"),
                        scores=np.linspace(0.1, 0.5, 5), class_probs=rng.dirichlet([1, 1, 1], 5))
    assert len(bs) == 5 and bs.cov.shape == (5, 6, 6)
    one = bs[2]
    assert isinstance(one, UncertainBox) and one.label == "c" and one.score == pytest.approx(0.3)
    assert one.length == pytest.approx(3.0)  # canonicalised (given l=2, w=3)
    sub = bs[np.array([True, False, True, False, False])]
    assert isinstance(sub, UncertainBoxes) and sub.labels == ("a", "c")
    assert len(bs[1:4]) == 3 and bs[-1].label == "e"
    back = UncertainBoxes.from_list(list(bs))
    np.testing.assert_array_equal(back.cov, bs.cov)
    np.testing.assert_array_equal(back.class_probs, bs.class_probs)
    with pytest.raises(IndexError):
        bs[5]


def test_json_round_trip_exact_and_empty():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((3, 6, 6))
    bs = UncertainBoxes(rng.normal(size=(3, 6)), cov=a @ np.swapaxes(a, 1, 2) / 7,
                        labels=["Car", "Van", "Car"], scores=rng.uniform(size=3),
                        var_epistemic=rng.uniform(size=(3, 6)),
                        var_aleatoric=rng.uniform(size=(3, 6)))
    back = UncertainBoxes.from_json(bs.to_json())
    for f in ("mean", "cov", "scores", "var_epistemic", "var_aleatoric"):
        np.testing.assert_array_equal(getattr(back, f), getattr(bs, f))
    assert back.labels == bs.labels and back.class_probs is None
    empty = UncertainBoxes(np.zeros((0, 6)))
    assert len(empty) == 0 and len(UncertainBoxes.from_json(empty.to_json())) == 0
    assert len(UncertainBoxes.from_list([])) == 0
    with pytest.raises(ValueError, match="version"):
        UncertainBoxes.from_json(bs.to_json().replace('"version": 2', '"version": 99'))


def test_frozen_and_read_only():
    b = UncertainBox(_mean())
    with pytest.raises(AttributeError):
        b.label = "Van"
    with pytest.raises(ValueError):
        b.mean[0] = 3.0


def test_round_off_negative_eigenvalue_accepted():
    v = np.random.default_rng(0).standard_normal((6, 1))
    cov = v @ v.T  # rank one: eigenvalues of order -1e-16 from round-off
    cov[0, 0] -= 1e-15
    UncertainBox(_mean(), cov=cov)


@pytest.mark.parametrize("kwargs, field, value", [
    (dict(mean=[0, 0, 1, 1, 0]), "mean", "(6,)"),
    (dict(mean=[0, np.nan, 1, 1, 0, 1]), "mean", "nan"),
    (dict(mean=[0, 0, np.inf, 1, 0, 1]), "mean", "inf"),
    (dict(var=[0, 0, -0.1, 0, 0, 0]), "var", "-0.1"),
    (dict(var=[0, 0, 0.1]), "var", "(3,)"),
    (dict(var=[0, 0, 0, 0, np.nan, 0]), "var", "nan"),
    (dict(cov=np.diag([1.0, 1, 1, 1, 1, -0.5])), "cov", "-0.5"),
    (dict(cov=np.eye(5)), "cov", "(5, 5)"),
    (dict(var=np.ones(6), cov=np.eye(6)), "var", "not both"),
    (dict(var_epistemic=[-1.0, 0, 0, 0, 0, 0]), "var_epistemic", "-1.0"),
    (dict(score=np.nan), "score", "nan"),
])
def test_bad_input_names_field_and_value(kwargs, field, value):
    kwargs.setdefault("mean", _mean())
    with pytest.raises(ValueError, match=field) as exc:
        UncertainBox(**kwargs)
    assert value in str(exc.value)


def test_bad_batch_input():
    with pytest.raises(ValueError, match=r"var must have shape \(2, 6\)"):
        UncertainBoxes(np.zeros((2, 6)), var=np.zeros((3, 6)))
    with pytest.raises(ValueError, match="labels"):
        UncertainBoxes(np.zeros((2, 6)), labels=["Car"])
    cov = np.tile(np.eye(6), (2, 1, 1))
    cov[1, 0, 0] = -2.0
    with pytest.raises(ValueError, match="eigenvalue -2.0 in box 1"):
        UncertainBoxes(np.zeros((2, 6)), cov=cov)
    with pytest.raises(ValueError, match="length"):
        UncertainBox.from_pose(0, 0, 0, -4.0, 2.0)
    with pytest.raises(ValueError, match="std_yaw"):
        UncertainBox.from_pose(0, 0, 0, 4.0, 2.0, std_yaw=-0.1)
    with pytest.raises(ValueError, match="pose"):
        UncertainBox(_mean()).transform((1.0, 2.0))

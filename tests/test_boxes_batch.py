"""UncertainBoxes as the hand-over type: from_poses, heading, velocity, frame and origin,
selection, concatenation, transform, JSON version 2, reprs."""

import numpy as np
import pytest

from uncertain_objects import UncertainBox, UncertainBoxes, wrap_angle
from uncertain_objects.boxes import canonical_swap


def _poses(n=50, seed=3):
    rng = np.random.default_rng(seed)
    width = rng.uniform(0.4, 3, n)
    return dict(x=rng.uniform(-50, 50, n), y=rng.uniform(-20, 20, n),
                yaw=rng.uniform(-np.pi, np.pi, n), length=width + rng.uniform(0.1, 9, n),
                width=width), dict(
        std_x=rng.uniform(0, 1, n), std_y=rng.uniform(0, 1, n), std_yaw=rng.uniform(0, 0.5, n),
        std_length=rng.uniform(0, 1, n), std_width=rng.uniform(0, 0.5, n))


def test_from_poses_equals_from_pose_box_by_box():
    poses, stds = _poses()
    stds["std_x"][0] = stds["std_yaw"][1] = 0.0  # zero variances too
    poses["width"][2] = poses["length"][2] * 1.5  # a box given with l < w
    bs = UncertainBoxes.from_poses(**poses, **stds)
    for i in range(len(bs)):
        b = UncertainBox.from_pose(*(poses[k][i] for k in ("x", "y", "yaw", "length", "width")),
                                   *(stds[k][i] for k in ("std_x", "std_y", "std_yaw",
                                                          "std_length", "std_width")))
        np.testing.assert_array_equal(bs.mean[i], b.mean)
        np.testing.assert_array_equal(bs.cov[i], b.cov)
        assert bs.heading[i] == b.heading
    # the log-normal extent: median length, sigma_log^2 = log(1 + (std / length)^2)
    np.testing.assert_allclose(bs.mean[3:, 2], np.log(poses["length"][3:]), rtol=1e-15)
    np.testing.assert_allclose(bs.cov[3:, 2, 2],
                               np.log1p((stds["std_length"][3:] / poses["length"][3:]) ** 2))


def test_heading_is_the_direction_of_travel_in_half_open_range():
    yaw = np.array([0.0, np.pi, -np.pi, 3.0, -3.0, np.pi / 2, -np.pi / 2, 7.0])
    bs = UncertainBoxes.from_poses(np.zeros(8), 0.0, yaw, 4.0, 2.0)
    want = wrap_angle(yaw)
    np.testing.assert_allclose(np.cos(bs.heading - want), 1.0, atol=1e-12)
    assert np.all(bs.heading > -np.pi) and np.all(bs.heading <= np.pi)
    assert bs.heading[1] == bs.heading[2] == pytest.approx(np.pi)  # -pi -> pi
    # the axis stays folded, the heading does not
    np.testing.assert_allclose(bs.yaw[1], 0.0, atol=1e-12)
    # front-right corner comes first, front along the heading: an object facing -x
    # has its front corners at x < 0
    assert bs.corners()[1, 0, 0] == pytest.approx(-2.0)
    # without a heading: the axis itself
    plain = UncertainBoxes(bs.mean)
    np.testing.assert_allclose(plain.heading, plain.yaw)


def test_heading_survives_the_canonical_swap():
    """A box given with l < w facing +x: stored as (w, l) along +y, its heading turned
    by pi/2 with it, so the swapped box is the same footprint."""
    b = UncertainBoxes.from_poses([0.0], [0.0], [0.0], 2.0, 4.0)
    assert b.length[0] == pytest.approx(4.0) and b.heading[0] == pytest.approx(np.pi / 2)
    c = UncertainBoxes.from_poses([0.0], [0.0], [np.pi], 2.0, 4.0)
    assert c.heading[0] == pytest.approx(-np.pi / 2)
    import shapely
    assert shapely.Polygon(b.corners()[0]).symmetric_difference(
        shapely.box(-1.0, -2.0, 1.0, 2.0)).area < 1e-12


def test_canonical_swap_is_an_involution_on_the_mean_and_covariance():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((5, 6, 6))
    cov = a @ a.transpose(0, 2, 1)
    mean = rng.standard_normal((5, 6))
    mean[:, 3] = mean[:, 2] + 1.0  # all l < w
    swap, m, c = canonical_swap(mean, cov)
    assert swap.all() and (m[:, 2] > m[:, 3]).all()
    m2 = m.copy()
    m2[:, [2, 3]] = m2[:, [3, 2]]  # back to l < w
    swap2, m3, c3 = canonical_swap(m2, c)
    assert swap2.all()
    np.testing.assert_allclose(c3, cov)  # J J = I on the covariance
    np.testing.assert_allclose(m3[:, 4:], mean[:, 4:])  # (sin, cos) negated twice
    np.testing.assert_array_equal(m3[:, 2], mean[:, 3])


def test_transform_moves_heading_velocity_and_origin():
    bs = UncertainBoxes.from_poses([10.0, 0.0], [0.0, 5.0], [0.0, np.pi], 4.5, 1.9,
                                   std_x=0.3, velocity=[[10.0, 0.0], [-5.0, 1.0]],
                                   velocity_cov=np.tile(np.diag([1.0, 0.25]), (2, 1, 1)),
                                   ids=[4, 7])
    th = np.pi / 2
    road = bs.transform((100.0, -3.0, th), frame="road")
    assert road.frame == "road" and road.origin.tolist() == pytest.approx([100.0, -3.0])
    np.testing.assert_allclose(road.mean[0, :2], [100.0, 7.0], atol=1e-12)
    np.testing.assert_allclose(road.velocity, [[0.0, 10.0], [-1.0, -5.0]], atol=1e-12)
    np.testing.assert_allclose(road.velocity_cov[0], np.diag([0.25, 1.0]), atol=1e-12)
    np.testing.assert_allclose(np.cos(road.heading - [th, np.pi + th]), 1.0, atol=1e-12)
    np.testing.assert_allclose(road.distances(), bs.distances())  # from the sensor
    assert road.ids.tolist() == [4, 7]
    back = road.transform((3.0, 100.0, -th), frame="sensor")  # the inverse: -R(-th) t
    np.testing.assert_allclose(back.mean, bs.mean, atol=1e-12)
    np.testing.assert_allclose(back.origin, [0.0, 0.0], atol=1e-12)


def test_selection_concatenation_and_repr():
    bs = UncertainBoxes.from_poses(np.arange(4.0), 0.0, 0.0, 4.0, 2.0, labels=["Car", "Car",
                                   "Cyclist", "Car"], ids=[1, 2, 3, 4],
                                   velocity=np.ones((4, 2)), frame="road", origin=(5.0, 1.0))
    sub = bs[[0, 2]]
    assert sub.labels == ("Car", "Cyclist") and sub.ids.tolist() == [1, 3]
    assert sub.frame == "road" and sub.origin.tolist() == [5.0, 1.0]
    assert sub.velocity.shape == (2, 2)
    both = UncertainBoxes.concatenate([bs[:1], bs[1:0], bs[1:]])
    for f in ("mean", "cov", "heading", "velocity", "ids", "scores"):
        np.testing.assert_array_equal(getattr(both, f), getattr(bs, f))
    assert both.labels == bs.labels
    r = repr(bs)
    assert r == "UncertainBoxes(n=4, frame='road', labels={'Car': 3, 'Cyclist': 1}, " \
                "with velocity/ids)"
    assert len(repr(bs[0])) < 120 and "heading" in repr(bs[0])
    with pytest.raises(ValueError, match="frame"):
        UncertainBoxes.concatenate([bs, UncertainBoxes(bs.mean, ids=bs.ids,
                                                       velocity=bs.velocity)])
    with pytest.raises(ValueError, match="ids"):
        UncertainBoxes.concatenate([bs, bs.replace_arrays(ids=None)])


def test_json_version_2_round_trip_and_version_1_still_read():
    bs = UncertainBoxes.from_poses([1.0, 2.0], [0.0, 1.0], [0.1, -3.0], 4.0, 2.0, std_x=0.2,
                                   velocity=[[1.0, 0.0], [0.0, 1.0]], ids=[0, -1],
                                   frame="road", origin=(3.0, 4.0))
    back = UncertainBoxes.from_json(bs.to_json())
    for f in ("mean", "cov", "heading", "velocity", "ids", "origin"):
        np.testing.assert_array_equal(getattr(back, f), getattr(bs, f))
    assert back.frame == "road" and back.velocity_cov is None
    import json
    d = json.loads(bs.to_json())
    for k in ("heading", "velocity", "velocity_cov", "ids", "frame", "origin"):
        d.pop(k)
    d["version"] = 1
    old = UncertainBoxes.from_json(json.dumps(d))
    np.testing.assert_array_equal(old.mean, bs.mean)
    assert old.frame == "sensor" and old.velocity is None


@pytest.mark.parametrize("kwargs, match", [
    (dict(velocity=[[1.0, 2.0, 3.0]]), "velocity"),
    (dict(velocity_cov=[[[1.0, 0.0], [0.0, 1.0]]]), "velocity_cov needs velocity"),
    (dict(velocity=[[1.0, 0.0]], velocity_cov=[[[1.0, 0.0], [0.0, -1.0]]]), "semi-definite"),
    (dict(ids=[1.5]), "ids"),
    (dict(heading=[np.nan]), "heading"),
    (dict(frame=""), "frame"),
    (dict(origin=(0.0, 0.0, 1.0)), "origin"),
])
def test_bad_new_fields_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UncertainBoxes(np.array([[0.0, 0, 1, 0, 0, 1]]), **kwargs)


def test_from_poses_bad_input():
    with pytest.raises(ValueError, match="length must be positive"):
        UncertainBoxes.from_poses([0.0], [0.0], [0.0], [0.0], [1.0])
    with pytest.raises(ValueError, match="std_yaw must be non-negative"):
        UncertainBoxes.from_poses([0.0], [0.0], [0.0], 4.0, 2.0, std_yaw=-0.1)
    with pytest.raises(ValueError, match="not both"):
        UncertainBoxes.from_poses([0.0], [0.0], [0.0], 4.0, 2.0, std_length=0.1,
                                  std_log_length=0.1)
    with pytest.raises(ValueError, match="one shape"):
        UncertainBoxes.from_poses([0.0, 1.0], [0.0, 1.0, 2.0], 0.0, 4.0, 2.0)
    with pytest.raises(ValueError, match="x must be finite"):
        UncertainBoxes.from_poses([np.inf], [0.0], [0.0], 4.0, 2.0)
    assert len(UncertainBoxes.from_poses([], [], [], [], [])) == 0

"""check_trajectory: the planner's one call, against the chain it is built on and
against sampled futures of the objects."""

import numpy as np
import pytest

from uncertain_objects import (
    CollisionChecker,
    UncertainBoxes,
    check_trajectory,
    confidence_hulls,
    predict,
    rectangle_footprint,
    risk_bound,
)
from uncertain_objects.boxes import box_corners
from uncertain_objects.trajectory import ego_footprints

T = np.arange(9) * 0.25


def _cars():
    return UncertainBoxes.from_poses(
        [25.0, 40.0, 60.0], [0.0, 3.5, -3.5], [0.0, 0.0, np.pi], 4.5, 1.9, std_x=0.4,
        std_y=0.2, std_yaw=0.03, std_length=0.2, std_width=0.05,
        velocity=[[10.0, 0.0], [20.0, 0.0], [-15.0, 0.0]],
        velocity_cov=np.tile(np.diag([0.2, 0.02]), (3, 1, 1)))


def _poses(speed):
    return np.column_stack([speed * T, np.zeros_like(T), np.zeros_like(T)])


def test_equals_the_chain_it_is_built_on():
    cars = _cars()
    ego = ego_footprints(rectangle_footprint(4.5, 1.9), _poses(22.0))
    res = check_trajectory(ego, cars, T, p=0.9, process_noise=0.5)
    P = np.zeros((3, 4, 4))
    P[:, :2, :2] = cars.cov[:, :2, :2]
    P[:, 2:, 2:] = cars.velocity_cov
    preds = [predict(cars, P, t, 0.5) for t in T]
    hulls = [confidence_hulls(b, 0.9) for b in preds]
    by_step = CollisionChecker(hulls).query_trajectories(ego[None]).by_step[0]
    np.testing.assert_array_equal(res.collides, by_step)
    assert res.collides.any() and not res.collides[0]
    assert res.first_collision == int(np.argmax(by_step))
    assert res.risk == risk_bound(ego, preds, swept=False)
    for a, b in zip(res.hulls, hulls):
        np.testing.assert_array_equal(a.vertices, b.vertices)


def test_poses_move_the_body_footprint():
    fp = rectangle_footprint(4.0, 2.0)
    poses = np.array([[10.0, 1.0, np.pi / 2], [0.0, 0.0, 0.0]])
    out = ego_footprints(fp, poses)
    np.testing.assert_allclose(out[0], box_corners(10.0, 1.0, np.pi / 2, 4.0, 2.0), atol=1e-12)
    np.testing.assert_allclose(out[1], fp)


@pytest.mark.slow
def test_a_clear_plan_keeps_its_bound_under_sampled_futures():
    """Where check_trajectory finds no collision, the objects' sampled futures (positions
    and velocities drawn from their Gaussians, extents and headings too) meet the ego at
    a step at most as often as the plan's risk bound allows, within 3 standard errors."""
    cars = _cars()
    fp = rectangle_footprint(4.5, 1.9)
    res = check_trajectory(fp, cars, T, p=0.95, poses=_poses(12.0))
    assert not res.collides.any() and 0.0 < res.risk < 0.05
    rng = np.random.default_rng(12)
    n = 2000
    ego = ego_footprints(fp, _poses(12.0))
    import shapely
    ego_polys = [shapely.Polygon(e) for e in ego]
    hits = 0
    for _ in range(n):
        pos = cars.mean[:, :2] + rng.standard_normal((3, 2)) * np.sqrt(cars.var[:, :2])
        vel = cars.velocity + rng.standard_normal((3, 2)) * np.sqrt(
            np.diagonal(cars.velocity_cov, axis1=1, axis2=2))
        yaw = cars.heading + 0.03 * rng.standard_normal(3)
        length = np.exp(cars.mean[:, 2] + np.sqrt(cars.var[:, 2]) * rng.standard_normal(3))
        width = np.exp(cars.mean[:, 3] + np.sqrt(cars.var[:, 3]) * rng.standard_normal(3))
        hit = False
        for k, t in enumerate(T):
            xy = pos + t * vel
            for c in box_corners(xy[:, 0], xy[:, 1], yaw, length, width):
                if ego_polys[k].intersects(shapely.Polygon(c)):
                    hit = True
                    break
            if hit:
                break
        hits += hit
    rate = hits / n
    assert rate <= res.risk + 3 * np.sqrt(res.risk * (1 - res.risk) / n)


def test_no_objects_and_bad_input():
    empty = UncertainBoxes(np.zeros((0, 6)))
    res = check_trajectory(rectangle_footprint(4, 2), empty, T, poses=_poses(10.0))
    assert not res.collides.any() and res.first_collision == -1 and res.risk == 0.0
    cars = _cars()
    with pytest.raises(ValueError, match="velocity"):
        check_trajectory(rectangle_footprint(4, 2), cars.replace_arrays(velocity=None,
                         velocity_cov=None), T, poses=_poses(10.0))
    with pytest.raises(ValueError, match="footprints"):
        check_trajectory(rectangle_footprint(4, 2), cars, T[:3], poses=_poses(10.0))
    with pytest.raises(ValueError, match="times"):
        check_trajectory(rectangle_footprint(4, 2), cars, -T, poses=_poses(10.0))
    with pytest.raises(ValueError, match="poses"):
        check_trajectory(rectangle_footprint(4, 2), cars, T, poses=_poses(10.0)[:, :2])
    with pytest.raises(ValueError, match="UncertainBoxes"):
        check_trajectory(rectangle_footprint(4, 2), list(cars), T, poses=_poses(10.0))
    with pytest.raises(ValueError, match="method"):
        check_trajectory(rectangle_footprint(4, 2), cars, T, method="jiont", poses=_poses(10.0))

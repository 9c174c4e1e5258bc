"""The planner over the lattice: its candidate set, the driven lane changes, the IDM
follower, and plans on hand-built scenes."""

import numpy as np
import pytest
import shapely

from sim_harness.config import EnvConfig, PlannerConfig
from sim_harness.controller import rollout
from sim_harness.lattice import lateral_profile
from sim_harness.planner import Planner
from uncertain_objects import UncertainBoxes
from uncertain_objects.boxes import box_corners

LANES = np.array([0.0, -4.0, -8.0])


def _boxes(x, y, std=0.0):
    n = len(x)
    return UncertainBoxes.from_poses(x, y, np.zeros(n), 5.0, 2.0, std_x=std, std_y=std,
                                     std_yaw=0.01 if std else 0.0,
                                     std_log_length=0.02 if std else 0.0,
                                     std_log_width=0.02 if std else 0.0, frame="road")


def _predictions(planner, xy, v, std=0.0):
    return [_boxes((xy + t * v)[:, 0], (xy + t * v)[:, 1], std) for t in planner.check_times]


@pytest.fixture(scope="module")
def lattice():
    p = Planner(PlannerConfig(hull="joint", p=0.95, lattice=True), EnvConfig())
    p._ego_size = (5.0, 2.0)
    return p


def test_candidate_set_by_hand(lattice):
    """At 25 m/s in the middle lane: 16..30 m/s (15 speeds; 3 m/s^2 x 3.2 s below, the
    30 m/s limit above) x (keep + 2 lanes x 3 durations), the IDM follower, the
    comfortable and the hard stop."""
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    lane_idx, y_ref, v_ref, yaw_ref, _ = lattice.candidates(ego, LANES, None)
    assert len(lane_idx) == 15 * 7 + 3 and y_ref.shape == v_ref.shape == yaw_ref.shape
    assert sorted(set(np.round(v_ref[:-3, -1], 6))) == list(np.arange(16.0, 31.0))
    assert np.bincount(lane_idx).tolist() == [45, 15 + 3, 45]  # keep, IDM, 2 stops
    assert v_ref[-1, 0] == pytest.approx(25.0 - 5.0 * lattice.dt)  # brake_max
    # in the leftmost lane there is no lane to the left
    lane_idx, *_ = lattice.candidates(np.array([0.0, 0.0, 0.0, 25.0]), LANES, None)
    assert set(lane_idx.tolist()) == {0, 1}
    assert len(lane_idx) == 15 * 4 + 3


def test_lane_changes_are_driven_along_their_paths(lattice):
    """Each duration's rollout follows its minimum-jerk path to within 0.15 m (the heading
    fed forward; the same controller without it lags by more than 0.25 m) and ends
    further across the shorter the change."""
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    lane_idx, y_ref, v_ref, yaw_ref, _ = lattice.candidates(ego, LANES, None)
    times = lattice.dt * np.arange(1, lattice.K + 1)
    ends = []
    for d in (3.0, 4.0, 5.0):
        y, _, _ = lateral_profile(-4.0, d, times - 0.5 * lattice.dt)  # mid-step offsets
        rows = np.flatnonzero(np.all(np.isclose(y_ref, -4.0 + y), axis=1))
        assert rows.size == 15 and set(lane_idx[rows].tolist()) == {2}
        i = rows[np.argmin(np.abs(v_ref[rows, -1] - 25.0))]
        fed = rollout(ego, y_ref[i:i + 1], v_ref[i:i + 1], lattice.dt, lattice.env.substeps,
                      yaw_ref=yaw_ref[i:i + 1])
        plain = rollout(ego, y_ref[i:i + 1], v_ref[i:i + 1], lattice.dt, lattice.env.substeps)
        path = -4.0 + lateral_profile(-4.0, d, times)[0]  # at the steps' ends
        err = np.abs(fed.states[0, 1:, 1] - path).max()
        assert err < 0.15 < 0.25 < np.abs(plain.states[0, 1:, 1] - path).max()
        ends.append(fed.states[0, -1, 1])
    assert ends[0] < ends[1] < ends[2] < -4.0 - 2.0  # all past the lane line by 3.2 s


def test_idm_follower_brakes_behind_a_slow_lead_and_not_on_an_empty_road(lattice):
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    slow = _predictions(lattice, np.array([[30.0, -4.0]]), np.array([[15.0, 0.0]]))
    lane_idx, y_ref, v_ref, _, _ = lattice.candidates(ego, LANES, slow)
    idm = v_ref[-3]  # the follower comes before the two stops
    assert idm[-1] < 25.0 - 3.0 and np.all(np.diff(idm) <= 1e-9)
    # a car in the next lane is no lead
    beside = _predictions(lattice, np.array([[30.0, 0.0]]), np.array([[15.0, 0.0]]))
    _, _, v_ref, _, _ = lattice.candidates(ego, LANES, beside)
    assert v_ref[-3, -1] > 25.0


def test_lattice_plan_passes_a_slow_car_and_never_meets_it(lattice):
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy, vel = np.array([[40.0, -4.0]]), np.array([[12.0, 0.0]])
    preds = _predictions(lattice, xy, vel, std=0.3)
    plan = lattice.plan(ego, 5.0, 2.0, LANES, preds)
    assert plan.kind in ("smoothed", "candidate") and plan.lane != 1
    assert plan.blocked.any() and not plan.blocked.all()
    # the fastest lane change that is free, not a slower one for its smaller heading
    refs = lattice.candidates(ego, LANES, preds)
    assert refs.pace[plan.chosen] == 0.0 and refs.lane[plan.chosen] == plan.lane
    times = np.arange(plan.states.shape[0]) * lattice.dt
    for k, c in enumerate(box_corners(plan.states[:, 0], plan.states[:, 1],
                                      plan.states[:, 2], 5.0, 2.0)):
        car = shapely.box(40 + 12 * times[k] - 2.5, -5.0, 40 + 12 * times[k] + 2.5, -3.0)
        assert not shapely.Polygon(c).intersects(car)


@pytest.mark.parametrize("kw", [dict(speed_step=0.0), dict(speed_step=float("nan")),
                                dict(lane_change_durations=()),
                                dict(lane_change_durations=(3.0, -1.0))])
def test_lattice_config_errors(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        PlannerConfig(lattice=True, **kw)


def test_the_fastest_free_lane_change_is_taken(lattice):
    """A stopped car 80 m ahead in the ego's lane, every pace of the change left free:
    the 3 s change, not a slower one for the centimetres its smaller heading gains
    (without the pace cost the 4 s one wins here)."""
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    preds = _predictions(lattice, np.array([[80.0, -4.0]]), np.zeros((1, 2)), std=0.3)
    plan = lattice.plan(ego, 5.0, 2.0, LANES, preds)
    refs = lattice.candidates(ego, LANES, preds)
    free = np.flatnonzero(~plan.blocked)
    assert set(refs.pace[free].tolist()) == {0.0, 1.0, 2.0}
    assert plan.lane != 1 and refs.pace[plan.chosen] == 0.0

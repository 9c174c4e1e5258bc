"""Speed QP, swept polygons and the planner's choices on hand-built scenes."""

import numpy as np
import pytest
import shapely

from sim_harness.config import EnvConfig, PlannerConfig
from sim_harness.planner import Planner
from sim_harness.speed_qp import NO_GAP, SpeedQP
from uncertain_objects import Hulls, UncertainBoxes, confidence_hulls
from uncertain_objects.polygons import convex_hulls

LANES = np.array([0.0, -4.0, -8.0])


def test_qp_is_dpp_and_tracks_the_reference():
    qp = SpeedQP(10, 0.2, 2.0, 5.0)
    assert qp.problem.is_dpp()
    v = qp.solve(20.0, np.full(10, 20.0), np.full(10, NO_GAP))
    np.testing.assert_allclose(v, 20.0, atol=1e-3)
    v = qp.solve(20.0, np.full(10, 30.0), np.full(10, NO_GAP))
    assert np.all(np.diff(v) <= 2.0 * 0.2 + 1e-4) and v[-1] > 21.0


def test_qp_respects_the_gap():
    n, dt = 20, 0.2
    qp = SpeedQP(n, dt, 2.0, 5.0)
    s_max = np.full(n, 30.0)  # a stopped obstacle 30 m ahead (margins included)
    v = qp.solve(20.0, np.full(n, 20.0), s_max)
    a = np.diff(np.r_[20.0, v]) / dt
    s = 20.0 * qp.t + qp.M @ a
    # v0^2 / (2 * 5) = 40 m > 30 m would be needed at full braking from the start,
    # so the slack may be used; but the distance never exceeds the braking distance
    assert s.max() <= 40.0 + 1e-3 and a.min() >= -5.0 - 1e-4
    v = qp.solve(10.0, np.full(n, 20.0), s_max)  # feasible: 10 m/s needs 10 m to stop
    a = np.diff(np.r_[10.0, v]) / dt
    s = 10.0 * qp.t + qp.M @ a
    assert np.all(s <= 30.0 + 1e-3) and v.min() >= -1e-6


def test_qp_closed_form_is_the_solvers_optimum_and_only_serves_when_nothing_binds():
    """Random references the unconstrained minimiser meets (small changes, far gaps):
    the closed form serves them and equals the solver's optimum; a reference that needs
    more than the acceleration bound, or a gap that binds, goes to the solver."""
    n, dt = 16, 0.2
    qp = SpeedQP(n, dt, 2.0, 5.0)
    rng = np.random.default_rng(4)
    for _ in range(20):
        v0 = rng.uniform(5.0, 30.0)
        v_ref = v0 + np.cumsum(rng.uniform(-0.05, 0.05, n))
        s_max = np.where(rng.random(n) < 0.5, NO_GAP, v0 * qp.t + 50.0)
        before = qp.closed_form, qp.solves
        v = qp.solve(v0, v_ref, s_max)
        assert (qp.closed_form, qp.solves) == (before[0] + 1, before[1])
        np.testing.assert_allclose(v, qp._solve_qp(v0, v_ref, s_max), atol=1e-6)
    served = qp.closed_form
    v = qp.solve(20.0, np.full(n, 30.0), np.full(n, NO_GAP))  # would need a > 2 m/s^2
    assert qp.closed_form == served and np.all(np.diff(np.r_[20.0, v]) <= 2.0 * dt + 1e-4)
    v = qp.solve(20.0, np.full(n, 20.0), np.full(n, 30.0))  # the gap of the test above
    assert qp.closed_form == served and v[-1] < 15.0


def test_convex_hulls_ccw_and_area():
    sq = np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0.5]], float)
    verts, counts = convex_hulls([sq])
    assert counts.tolist() == [4]
    h = Hulls(verts, counts, p=0.5, method="joint")
    assert h.area[0] == pytest.approx(2.0)  # positive: counter-clockwise
    assert h.contains(np.array([[[1.0, 0.5], [2.0, 1.0]]])).tolist() == [True]
    assert h.contains(np.array([[[2.1, 0.5]]])).tolist() == [False]
    verts, counts = convex_hulls([np.zeros((3, 2))])  # degenerate: a small square
    assert Hulls(verts, counts, p=0.5, method="joint").area[0] > 0


def _boxes(x, y, std=0.0, length=5.0):
    n = len(x)
    return UncertainBoxes.from_poses(x, y, np.zeros(n), length, 2.0, std_x=std, std_y=std,
                                     std_yaw=0.01 if std else 0.0,
                                     std_log_length=0.02 if std else 0.0,
                                     std_log_width=0.02 if std else 0.0, frame="road")


def test_median_hull_is_the_box_and_calibrated_needs_a_calibrator():
    planner = Planner(PlannerConfig(hull="median", p=0.95), EnvConfig())
    (h,) = planner.hulls(_boxes([10.0], [1.0], length=4.0))
    assert shapely.Polygon(h.vertices).equals(shapely.box(8.0, 0.0, 12.0, 2.0))
    with pytest.raises(ValueError, match="calibrator"):
        Planner(PlannerConfig(hull="calibrated", p=0.95), EnvConfig())


def _predictions(planner, xy, v, std=0.0):
    """Predicted boxes at the check times of objects at xy moving at velocity v."""
    return [_boxes((xy + tj * v)[:, 0], (xy + tj * v)[:, 1], std)
            for tj in planner.check_times]


@pytest.fixture(scope="module")
def planner():
    return Planner(PlannerConfig(hull="joint", p=0.95), EnvConfig())


def test_empty_road_keeps_lane_and_speeds_up(planner):
    ego = np.array([0.0, -4.0, 0.0, 20.0])
    none = [UncertainBoxes(np.zeros((0, 6)), frame="road")] * (planner.J + 1)
    plan = planner.plan(ego, 5.0, 2.0, LANES, none)
    assert plan.kind in ("smoothed", "candidate") and plan.lane == 1
    assert plan.states[-1, 3] > 20.0 and abs(plan.states[-1, 1] + 4.0) < 0.1


def _ego_polys(states):
    from uncertain_objects.boxes import box_corners
    return box_corners(states[:, 0], states[:, 1], states[:, 2], 5.0, 2.0)


def test_slow_car_ahead_is_avoided(planner):
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy = np.array([[50.0, -4.0]])  # 45 m bumper gap, closing at 15 m/s
    vel = np.array([[10.0, 0.0]])
    preds = _predictions(planner, xy, vel, std=0.3)
    plan = planner.plan(ego, 5.0, 2.0, LANES, preds)
    assert plan.kind != "emergency"
    assert plan.blocked.any()  # keeping lane and speed is blocked
    assert 0.0 <= plan.risk < 0.05  # risk_bound scored the chosen candidate
    # the driven trajectory never meets the true car (independent check with shapely)
    times = np.arange(plan.states.shape[0]) * planner.dt
    for k, c in enumerate(_ego_polys(plan.states)):
        car = shapely.box(50 + 10 * times[k] - 2.5, -5.0, 50 + 10 * times[k] + 2.5, -3.0)
        assert not shapely.Polygon(c).intersects(car)


def test_all_lanes_blocked_means_emergency_braking(planner):
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy = np.array([[12.0, 0.0], [12.0, -4.0], [12.0, -8.0]])  # a stopped wall of cars
    preds = _predictions(planner, xy, np.zeros((3, 2)), std=0.2)
    plan = planner.plan(ego, 5.0, 2.0, LANES, preds)
    assert plan.kind == "emergency" and plan.blocked.all()
    assert plan.controls[0, 0] == pytest.approx(-5.0)


def test_blocked_share_compares_with_the_truth(planner):
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy = np.array([[20.0, 0.0]])  # a car in the left lane, reported very uncertain
    preds = _predictions(planner, xy, np.array([[25.0, 0.0]]), std=3.0)
    from uncertain_objects.boxes import box_corners
    t = planner.check_times
    truth = box_corners((20.0 + 25.0 * t)[:, None], np.zeros((t.size, 1)), 0.0, 5.0, 2.0)
    plan = planner.plan(ego, 5.0, 2.0, LANES, preds, true_corners=truth)
    assert plan.blocked_true is not None
    assert plan.blocked.sum() > plan.blocked_true.sum() and plan.hull_blocked_only
    assert not np.any(plan.blocked_true & ~plan.blocked)  # hulls hold the truth here


def test_planner_config_errors():
    with pytest.raises(ValueError, match="hull"):
        PlannerConfig(hull="jiont")
    with pytest.raises(ValueError, match="check_dt"):
        Planner(PlannerConfig(check_dt=0.3), EnvConfig())


def test_unavoidable_conflicts_beside_do_not_brake_but_cut_ins_do():
    """A car beside the ego in the next lane, at its speed, so uncertain that its hull
    reaches into the ego's lane: every candidate meets it (the stop too), braking cannot
    help. With the rule the ego keeps going; a car whose mean box enters the ego's lane
    band still blocks."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    plain = Planner(PlannerConfig(hull="joint", p=0.95), env)
    rule = Planner(PlannerConfig(hull="joint", p=0.95, ignore_unavoidable_beside=True), env)
    beside = _predictions(plain, np.array([[0.0, 0.0]]), np.array([[25.0, 0.0]]), std=0.8)
    p0 = plain.plan(ego, 5.0, 2.0, LANES, beside)
    assert p0.blocked.all() and p0.kind == "emergency"
    p1 = rule.plan(ego, 5.0, 2.0, LANES, beside)
    assert p1.kind in ("candidate", "smoothed") and not p1.blocked.all()
    assert p1.controls[0, 0] > -1.0  # no braking for the car beside
    assert p1.lane != 0  # and no lane change into it
    # the same car 1.5 m into the ego's lane (mean box inside the band): it blocks
    cut = _predictions(plain, np.array([[0.0, -2.5]]), np.array([[25.0, 0.0]]), std=0.8)
    p2 = rule.plan(ego, 5.0, 2.0, LANES, cut)
    stay = np.flatnonzero(np.abs(p2.candidates[:, -1, 1] + 4.0) < 1.0)  # lane-keeping ones
    assert p2.blocked[stay].all()


def test_hard_horizon_blocks_only_early_conflicts():
    """A stopped car 95 m ahead: at 25 m/s the keep-speed candidate meets it after about
    3 s, beyond a 1.6 s hard horizon, so it is not blocked there, only charged; with the
    whole horizon hard it is blocked."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    full = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,)), env)
    hard = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,),
                                 hard_horizon_s=1.6), env)
    assert hard.n_hard == 4 and full.n_hard == full.J
    preds = _predictions(full, np.array([[95.0, -4.0]]), np.zeros((1, 2)), std=0.2)
    pf = full.plan(ego, 5.0, 2.0, LANES, preds)
    ph = hard.plan(ego, 5.0, 2.0, LANES, preds)
    keep = 0  # the first candidate: the current lane at the current speed
    assert pf.conflicts[keep, hard.n_hard:].any() and not pf.conflicts[keep, :4].any()
    assert pf.blocked[keep] and not ph.blocked[keep]
    with pytest.raises(ValueError, match="hard_horizon_s"):
        PlannerConfig(hard_horizon_s=0.0)


def test_fallback_profile_commits_then_brakes_to_a_stop():
    from sim_harness.controller import fallback_profile
    v = np.array([[20.0] * 10, [0.0] + [1.0] * 9, np.linspace(20.0, 2.0, 10)])
    out = fallback_profile(v, 3, 0.2, 5.0)
    np.testing.assert_array_equal(out[:, :3], v[:, :3])  # the committed steps as planned
    np.testing.assert_allclose(out[0, 3:], [19.0, 18.0, 17.0, 16.0, 15.0, 14.0, 13.0])
    assert np.all(out <= v) and np.all(out >= 0.0)  # never faster than planned, no reverse
    np.testing.assert_allclose(out[2, 3:], v[2, 3:])  # a candidate braking harder stays
    np.testing.assert_array_equal(fallback_profile(v, 10, 0.2, 5.0), v)  # commit = horizon
    slow = fallback_profile(np.full((1, 6), 1.0), 1, 0.5, 5.0)
    np.testing.assert_array_equal(slow[0, 1:], 0.0)  # stops, stays stopped
    for commit, decel in ((0, 5.0), (11, 5.0), (3, 0.0)):
        with pytest.raises(ValueError, match="commit|decel"):
            fallback_profile(v, commit, 0.2, decel)


def test_contingency_checks_let_a_far_obstacle_be_braked_for_later():
    """A stopped car 95 m ahead of an ego at 25 m/s: holding speed for the whole horizon
    meets it (the footprint reaches a 0.8 s headway ahead), so the plain planner blocks
    that candidate; holding for 0.8 s and then braking at 5 m/s^2 stays clear (front
    at 78.5 m at 3.2 s, the car's rear at 92.5 m), so with contingency checks it is free
    and driven. At 60 m even the fallback meets the car."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    cfg = PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,))
    plain = Planner(cfg, env)
    cont = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,),
                                 contingency_s=0.8), env)
    assert cont.commit == 4
    keep = 0  # the current lane at the current speed
    preds = _predictions(plain, np.array([[95.0, -4.0]]), np.zeros((1, 2)), std=0.2)
    p0, p1 = plain.plan(ego, 5.0, 2.0, LANES, preds), cont.plan(ego, 5.0, 2.0, LANES, preds)
    assert p0.blocked[keep] and not p1.blocked[keep]
    # what was checked is the fallback: 0.8 s at 25 m/s, then 5 m/s^2 of braking
    v = p1.candidates[keep, :, 3]
    np.testing.assert_allclose(v[:5], 25.0, atol=0.05)
    np.testing.assert_allclose(np.diff(v[5:]), -5.0 * env.dt, atol=0.05)
    # the driven plan holds its speed through the commit
    assert p1.kind in ("candidate", "smoothed") and p1.lane == 1
    np.testing.assert_allclose(p1.states[:5, 3], 25.0, atol=0.5)
    near = _predictions(plain, np.array([[60.0, -4.0]]), np.zeros((1, 2)), std=0.2)
    assert cont.plan(ego, 5.0, 2.0, LANES, near).blocked[keep]


def test_contingency_settings_are_checked():
    from sim_harness.config import SimConfig
    with pytest.raises(ValueError, match="contingency_s"):
        PlannerConfig(contingency_s=0.0)
    with pytest.raises(ValueError, match="contingency_s"):
        PlannerConfig(contingency_s=4.0)  # beyond the 3.2 s horizon
    for bad in (0.2, 0.5):  # shorter than the 0.4 s replanning interval; off the step
        with pytest.raises(ValueError, match="contingency_s"):
            SimConfig(planner=PlannerConfig(contingency_s=bad))
        with pytest.raises(ValueError, match="contingency_s"):
            Planner(PlannerConfig(contingency_s=bad), EnvConfig())
    assert SimConfig(planner=PlannerConfig(contingency_s=0.8)).planner.contingency_s == 0.8


def test_contingency_qp_gaps_come_from_the_committed_steps_only():
    """The speed QP's travel bounds: without contingency checks every step behind a car
    ahead has a gap; with them only the committed steps do (the fallback keeps the
    rest clear)."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    plain = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,)), env)
    cont = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,),
                                 contingency_s=0.8), env)
    preds = _predictions(plain, np.array([[95.0, -4.0]]), np.zeros((1, 2)), std=0.2)
    lane_idx, y_ref, v_ref, _, _ = plain.candidates(ego, LANES)
    from sim_harness.controller import rollout
    ro = rollout(ego, y_ref[:1], v_ref[:1], plain.dt, env.substeps, length=5.0)
    hulls = [plain.hulls(b) for b in preds]
    obstacles = plain.object_swept(hulls)
    g_plain = plain._gaps(ro.states[0], 5.0, 2.0, obstacles, ego[0])
    g_cont = cont._gaps(ro.states[0], 5.0, 2.0, obstacles, ego[0])
    assert np.all(g_plain < NO_GAP)  # the car bounds every step
    np.testing.assert_array_equal(g_cont[:cont.commit], g_plain[:cont.commit])
    assert np.all(g_cont[cont.commit:] == NO_GAP)


def test_lane_value_moves_out_from_behind_a_slow_lead():
    # A lead 17 m ahead at the ego's 10 m/s, a car at the same speed 15 m ahead in the
    # right lane, the left lane free. Faster candidates close in on the lead before they
    # leave its lane, so within the horizon keeping the lane makes as much progress as
    # changing at the same speed: without a value for the end lane the ego stays; with
    # it, the free left lane is worth more than both.
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 10.0])
    xy = np.array([[17.0, -4.0], [15.0, -8.0]])
    vel = np.array([[10.0, 0.0], [10.0, 0.0]])
    myopic = Planner(PlannerConfig(hull="joint", p=0.95), env)
    preds = _predictions(myopic, xy, vel, std=0.2)
    assert myopic.plan(ego, 5.0, 2.0, LANES, preds).lane == 1
    valued = Planner(PlannerConfig(hull="joint", p=0.95, lane_value_s=3.0), env)
    assert valued.plan(ego, 5.0, 2.0, LANES, preds).lane == 0


def test_lane_values_follow_the_nearest_lead_ahead():
    planner = Planner(PlannerConfig(hull="median", lane_value_s=2.0, max_speed=30.0),
                      EnvConfig())
    xy = np.array([[60.0, -4.0], [40.0, -4.0], [10.0, 0.0], [-5.0, -8.0]])
    vel = np.array([[20.0, 0.0], [5.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    preds = _predictions(planner, xy, vel)
    t = planner.cfg.horizon_s
    x_end = np.array([20.0, 20.0, 20.0, 60.0])
    v = planner.lane_values(x_end, np.array([1, 0, 2, 1]), LANES, preds, 5.0)
    # lane 1: the 5 m/s car is the nearest lead (its rear at 40 + 5 t - 2.5, the ego's
    # front at 22.5), reached at 5 m/s; lane 0: the stopped car is behind the end
    # position, so the lane is free (30 m/s for 2 s); lane 2: only a car behind; the
    # last candidate ends ahead of both lane-1 cars' ends but behind the 20 m/s one's
    # (60 + 20 t), which it follows at 20 m/s
    want = [40.0 + 5.0 * t - 2.5 - 22.5 + 5.0 * 2.0, 60.0, 60.0,
            min(60.0, 60.0 + 20.0 * t - 2.5 - 62.5 + 20.0 * 2.0)]
    np.testing.assert_allclose(v, want)
    # a lead already overlapping the end position counts as a gap of 0
    v = planner.lane_values(np.array([39.0 + 5.0 * t]), np.array([1]), LANES, preds, 5.0)
    np.testing.assert_allclose(v, [5.0 * 2.0])


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_lane_value_must_be_finite_and_not_negative(bad):
    with pytest.raises(ValueError, match="lane_value_s"):
        PlannerConfig(lane_value_s=bad)


def test_emergency_under_contingency_brakes_hard_not_comfortably():
    """A stopped wall of cars across the road 57 m ahead of an ego at 25 m/s: with
    contingency checks every candidate's fallback meets it, and the slowest lane-keeping
    candidate (comfortable braking towards 20 m/s for the 0.8 s commit, then full
    braking) first meets it in the same check interval as the hard stop. The tie goes to
    the candidate that travels least, so the ego brakes at full deceleration now;
    driving the other, replanned before its fallback begins, it would brake at the
    comfortable 3 m/s^2 all the way into the wall."""
    cont = Planner(PlannerConfig(hull="joint", p=0.95, contingency_s=0.8), EnvConfig())
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy = np.array([[57.0, 0.0], [57.0, -4.0], [57.0, -8.0]])
    plan = cont.plan(ego, 5.0, 2.0, LANES, _predictions(cont, xy, np.zeros((3, 2)), std=0.2))
    assert plan.kind == "emergency" and plan.blocked.all()
    first = np.argmax(plan.conflicts, axis=1)
    assert first[0] == first[-1] == first.max()  # a tie, after at least 1.2 s
    assert first[-1] * cont.cfg.check_dt >= 1.2
    assert plan.chosen == len(plan.blocked) - 1  # the hard stop, the last candidate
    np.testing.assert_allclose(plan.controls[:4, 0], -5.0)


def test_brake_max_is_bounded_by_the_actuator_and_the_comfortable_rate():
    from sim_harness.config import ACCEL_RANGE
    assert PlannerConfig(brake_max=-ACCEL_RANGE[0]).brake_max == 8.0
    for bad in (8.5, 2.0):  # beyond the actuator; gentler than comfortable braking
        with pytest.raises(ValueError, match="brake_max"):
            PlannerConfig(brake_max=bad)


def test_reach_is_a_headway_or_under_contingency_the_fallbacks_stopping_distance():
    env = EnvConfig()
    plain = Planner(PlannerConfig(hull="joint", p=0.95), env)
    cont = Planner(PlannerConfig(hull="joint", p=0.95, contingency_s=0.8, brake_max=8.0), env)
    m = cont.check_every * env.substeps  # fine steps per check interval
    n = cont.K * env.substeps + 1
    v = np.full((1, n), 20.0)
    np.testing.assert_allclose(plain.reach(v), 0.8 * 20.0)
    r = cont.reach(v)[0]
    # every step of the fallback is checked itself: only the last interval reaches ahead,
    # by what a fallback at 20 m/s still needs to stop at 8 m/s^2 (25 m)
    np.testing.assert_array_equal(r[:(cont.J - 1) * m], 0.0)
    np.testing.assert_allclose(r[(cont.J - 1) * m:], 20.0 ** 2 / 16.0)
    assert np.all(cont.reach(np.zeros((1, n))) == 0.0)


def test_contingency_lets_the_ego_follow_a_lead_at_its_own_speed():
    """A lead 15 m ahead at the ego's 25 m/s: a 0.8 s headway (20 m) blocks keeping the
    speed; with contingency checks braking at 8 m/s^2 after 0.8 s keeps clear of a lead
    forecast at constant speed, so the ego keeps its speed."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    cfg = PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,), brake_max=8.0)
    plain = Planner(cfg, env)
    cont = Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,), brake_max=8.0,
                                 contingency_s=0.8), env)
    keep = 0
    lead = _predictions(plain, np.array([[20.0, -4.0]]), np.array([[25.0, 0.0]]), std=0.05)
    assert plain.plan(ego, 5.0, 2.0, LANES, lead).blocked[keep]
    assert not cont.plan(ego, 5.0, 2.0, LANES, lead).blocked[keep]


def test_a_lane_change_once_begun_is_kept():
    """An ego 1.5 m into a change from the lane at -4 m to the one at -8 m, on an empty
    road: the lane nearest it is still the old one, so a planner that charges the lane-
    change cost for leaving the nearest lane steers back; one that remembers where its
    last plan was going (``target_lane``) charges it for leaving that lane, and goes on."""
    ego = np.array([0.0, -5.5, 0.0, 20.0])
    none = [UncertainBoxes(np.zeros((0, 6)), frame="road")] * 9
    fresh = Planner(PlannerConfig(hull="joint", p=0.95), EnvConfig())
    assert fresh.target_lane is None
    assert fresh.plan(ego, 5.0, 2.0, LANES, none).lane == 1
    assert fresh.target_lane == 1
    going = Planner(PlannerConfig(hull="joint", p=0.95), EnvConfig())
    going.target_lane = 2
    plan = going.plan(ego, 5.0, 2.0, LANES, none)
    assert plan.lane == 2 and plan.states[-1, 1] < -7.5
    # a remembered lane that is no neighbour of the nearest one is not held
    far = Planner(PlannerConfig(hull="joint", p=0.95), EnvConfig())
    far.target_lane = 2
    assert far.plan(np.array([0.0, 0.2, 0.0, 20.0]), 5.0, 2.0, LANES, none).lane == 0


def test_forward_only_cuts_the_backward_tail_and_keeps_the_footprint():
    """A stopped car (true footprint x in [17.5, 22.5]) whose hull now reaches 1 m around
    it and whose forecast hulls reach 25 m behind it: clipped to ahead of the hull now's
    rear (x >= 16.5), the later hulls lose the tail, keep the footprint, and are
    smaller; an object already ahead of its hull now is left as it was."""
    from sim_harness.check_sets import forward_only

    def box(x0, x1, y0, y1):
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    now = Hulls(np.array([box(16.5, 23.5, -5.0, -3.0), box(40.0, 46.0, -1.0, 1.0)]),
                [4, 4], 0.95, "joint")
    later = Hulls(np.array([box(-2.5, 30.0, -6.0, -2.0), box(50.0, 60.0, -1.5, 1.5)]),
                  [4, 4], 0.95, "joint")
    out = forward_only([now, later, later])
    assert out[0] is now
    for h in out[1:]:
        assert h.bounds[0][0, 0] == pytest.approx(16.5)
        assert h.area[0] == pytest.approx((30.0 - 16.5) * 4.0)
        np.testing.assert_array_equal(h.vertices[1], later.vertices[1])
        foot = np.array([[[17.5, -5.0], [22.5, -5.0], [22.5, -3.0], [17.5, -3.0]],
                         [[52.0, -1.0], [57.0, -1.0], [57.0, 1.0], [52.0, 1.0]]])
        assert h.contains(foot).all()


def test_lead_brake_keeps_the_responsibility_sensitive_gap():
    """A lead at the ego's 25 m/s, contingency after 0.8 s at 8 m/s^2. Forecast at
    constant speed, a 15 m bumper gap is clear; if the lead may brake at 8 m/s^2 too,
    the ego needs its commit travel, 25 m/s x 0.8 s = 20 m: 15 m is blocked, 25 m clear
    (its fallback front then stops 5 m short of the lead's rear, by hand)."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])

    def cfg(**kw):
        return PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,), brake_max=8.0,
                             contingency_s=0.8, **kw)

    cv, rss = Planner(cfg(), env), Planner(cfg(lead_brake=8.0), env)
    keep = 0
    for gap, blocked in ((15.0, True), (25.0, False)):
        lead = _predictions(cv, np.array([[gap + 5.0, -4.0]]), np.array([[25.0, 0.0]]),
                            std=0.05)
        assert not cv.plan(ego, 5.0, 2.0, LANES, lead).blocked[keep]
        assert rss.plan(ego, 5.0, 2.0, LANES, lead).blocked[keep] == blocked, gap


def test_standstill_gap_keeps_the_ego_that_far_behind():
    """A lead 6 m ahead (bumper to bumper) at the ego's 10 m/s, no time headway. Swept
    over a 0.4 s check interval both move 4 m, so the checks need more than 4 m plus the
    standstill gap: keeping the speed is clear with no gap or one of 1.5 m, blocked with
    2.5 m; the reach is the gap at every speed, plus the headway."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 10.0])
    keep = 0
    for gap, blocked in ((0.0, False), (1.5, False), (2.5, True)):
        pl = Planner(PlannerConfig(hull="median", p=0.95, speed_deltas=(0.0,),
                                   headway_s=0.0, standstill_gap=gap), env)
        lead = _predictions(pl, np.array([[11.0, -4.0]]), np.array([[10.0, 0.0]]))
        assert pl.plan(ego, 5.0, 2.0, LANES, lead).blocked[keep] == blocked, gap
    pl = Planner(PlannerConfig(hull="median", p=0.95, standstill_gap=3.0), env)
    np.testing.assert_allclose(pl.reach(np.array([[0.0, 10.0, -1.0]])), [[3.0, 11.0, 3.0]])
    with pytest.raises(ValueError, match="standstill_gap"):
        PlannerConfig(standstill_gap=-1.0)
    with pytest.raises(ValueError, match="standstill_gap"):
        PlannerConfig(standstill_gap=float("nan"))


def test_standstill_gap_fades_linearly_with_speed():
    """The set-up above with a 2.5 m gap that fades to none at a given speed: at the
    ego's 10 m/s the gap is 2.5 (1 - 10 / V), clear below the 2 m boundary (V = 40:
    1.875 m; V = 5: none) and blocked above it (V = 100: 2.25 m). The reach: the full gap
    at standstill, half at V / 2, none from V on."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 10.0])
    for speed, blocked in ((5.0, False), (40.0, False), (100.0, True)):
        pl = Planner(PlannerConfig(hull="median", p=0.95, speed_deltas=(0.0,), headway_s=0.0,
                                   standstill_gap=2.5, standstill_gap_speed=speed), env)
        lead = _predictions(pl, np.array([[11.0, -4.0]]), np.array([[10.0, 0.0]]))
        assert pl.plan(ego, 5.0, 2.0, LANES, lead).blocked[0] == blocked, speed
    pl = Planner(PlannerConfig(hull="median", p=0.95, headway_s=0.0, standstill_gap=3.0,
                               standstill_gap_speed=6.0), env)
    np.testing.assert_allclose(pl.reach(np.array([[0.0, 3.0, 6.0, 30.0, -1.0]])),
                               [[3.0, 1.5, 0.0, 0.0, 3.0]])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="standstill_gap_speed"):
            PlannerConfig(standstill_gap_speed=bad)


def test_braking_envelope_stretches_back_by_the_braking_shortfall():
    """Hulls of a lead at 20 m/s forecast at constant speed and of a stopped car: braking
    at 8 m/s^2 the lead falls 20 - 16 = 4 m short after 1 s and 60 - 25 = 35 m after 3 s
    (stopped at 2.5 s), so its hulls reach that much further back; the stopped car's
    are left as they were, and so is the hull now."""
    from sim_harness.check_sets import braking_envelope

    times = np.array([0.0, 1.0, 3.0])
    x = np.array([[10.0, 40.0], [30.0, 40.0], [70.0, 40.0]])  # lead, stopped car
    preds = [UncertainBoxes.from_poses(xi, [0.0, -4.0], [0.0, 0.0], 5.0, 2.0,
                                       velocity=[[20.0, 0.0], [0.0, 0.0]], frame="road")
             for xi in x]
    hulls = [confidence_hulls(b, 0.9, "median") for b in preds]
    out = braking_envelope(hulls, x, np.array([20.0, 0.0]), times, 8.0)
    assert out[0] is hulls[0]
    for j, short in ((1, 4.0), (2, 35.0)):
        lo, hi = out[j].bounds
        assert lo[0, 0] == pytest.approx(x[j, 0] - 2.5 - short)
        assert hi[0, 0] == pytest.approx(x[j, 0] + 2.5)
        assert out[j].area[0] == pytest.approx((5.0 + short) * 2.0)
        np.testing.assert_allclose(out[j].vertices[1, :4], hulls[j].vertices[1, :4])
    # a forecast braking at 10 m/s^2 (travel 15 m in 1 s, 20 m by 3 s) is already
    # shorter than braking at 8 (16 m, 25 m): not stretched
    hard = [UncertainBoxes.from_poses([xi], [0.0], [0.0], 5.0, 2.0, velocity=[[20.0, 0.0]],
                                      frame="road") for xi in (10.0, 25.0, 30.0)]
    hh = [confidence_hulls(b, 0.9, "median") for b in hard]
    for a, b in zip(braking_envelope(hh, np.array([[10.0], [25.0], [30.0]]), np.array([20.0]),
                                     times, 8.0), hh):
        np.testing.assert_allclose(a.vertices[0, :4], b.vertices[0, :4])


def test_lead_brake_needs_contingency_and_a_positive_rate():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="lead_brake"):
            PlannerConfig(contingency_s=0.8, lead_brake=bad)
    with pytest.raises(ValueError, match="contingency"):
        PlannerConfig(lead_brake=8.0)
    assert PlannerConfig(contingency_s=0.8, lead_brake=8.0).lead_brake == 8.0


def test_a_stopped_ego_behind_a_stopped_car_pulls_out():
    """The ego stands 1.4 m behind a stopped car, the lanes beside it free. Leaving the
    lane is collision-free, but the speed QP keeps a 2 m gap to any car in the ego's
    band, which the ego cannot leave without moving: the smoothed profile stands still
    and, taken every plan, held the ego there for good. A smoothed profile that stalls
    where its candidate moves is not taken: the ego moves off."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 0.0])
    cfg = PlannerConfig(hull="joint", p=0.95, brake_max=8.0, contingency_s=0.8)
    planner = Planner(cfg, env)
    wall = _predictions(planner, np.array([[6.4, -4.0]]), np.array([[0.0, 0.0]]), std=0.05)
    plan = planner.plan(ego, 5.0, 2.0, LANES, wall)
    assert plan.kind == "candidate" and plan.controls[0, 0] > 0.0  # it moves off
    # not stalled: a QP profile that moves is still taken
    free = _predictions(planner, np.array([[60.0, -4.0]]), np.array([[0.0, 0.0]]), std=0.05)
    assert Planner(cfg, env).plan(ego, 5.0, 2.0, LANES, free).kind == "smoothed"


def test_fallback_brake_keeps_a_reserve_for_the_hard_stop():
    """A stopped car whose rear is 63.5 m ahead of the ego's front, the ego at 25 m/s,
    0.8 s commit. Keeping the speed and then braking at 8 m/s^2 stops 59.1 m on: clear;
    braking at 6 m/s^2 needs 72.1 m: blocked with a 6 m/s^2 fallback. The hard stop
    brakes at brake_max = 8 from now (39.1 m) and stays clear either way."""
    env = EnvConfig()
    ego = np.array([0.0, -4.0, 0.0, 25.0])

    def planner(**kw):
        return Planner(PlannerConfig(hull="joint", p=0.95, speed_deltas=(0.0,), brake_max=8.0,
                                     contingency_s=0.8, **kw), env)

    full, reserve = planner(), planner(fallback_brake=6.0)
    wall = _predictions(full, np.array([[68.5, -4.0]]), np.array([[0.0, 0.0]]), std=0.05)
    keep, hard = 0, -1  # the ego's lane first, the hard stop last
    a, b = full.plan(ego, 5.0, 2.0, LANES, wall), reserve.plan(ego, 5.0, 2.0, LANES, wall)
    assert not a.blocked[keep] and b.blocked[keep]
    assert not a.blocked[hard] and not b.blocked[hard]
    fine = np.full((1, reserve.J * reserve.check_every * env.substeps + 1), 12.0)
    assert reserve.reach(fine)[0, -1] == pytest.approx(12.0)  # 12^2 / (2 * 6)
    assert full.reach(fine)[0, -1] == pytest.approx(9.0)  # 12^2 / (2 * 8)
    for bad in (2.0, 9.0):  # under the comfortable rate, over brake_max
        with pytest.raises(ValueError, match="fallback_brake"):
            PlannerConfig(brake_max=8.0, fallback_brake=bad)


def test_swept_ego_batch_gives_the_conflicts_of_per_candidate_lists(planner):
    """ego_swept's Rings batch (candidate by candidate) and its select() rows check as
    the same polygons passed one list per candidate; truth_swept as per-interval hulls."""
    from sim_harness.controller import rollout

    ego = np.array([0.0, -4.0, 0.0, 25.0])
    xy = np.array([[30.0, -4.0], [22.0, 0.0], [60.0, -8.0]])
    preds = _predictions(planner, xy, np.array([[15.0, 0.0], [24.0, 0.0], [0.0, 0.0]]), std=0.5)
    lane_idx, y_ref, v_ref, yaw_ref, _ = planner.candidates(ego, LANES, preds)
    ro = rollout(ego, y_ref, v_ref, planner.dt, planner.env.substeps, length=5.0,
                 yaw_ref=yaw_ref)
    rings = planner.ego_swept(ro, 5.0, 2.0)
    c = ro.states.shape[0]
    assert len(rings) == c * planner.J
    lists = [[rings.vertices[i * planner.J + j, :rings.counts[i * planner.J + j]]
              for j in range(planner.J)] for i in range(c)]
    steps = [planner.hulls(b) for b in preds]
    obstacles = planner.object_swept(steps)
    got, ref = planner.conflicts(rings, obstacles), planner.conflicts(lists, obstacles)
    assert got.shape == (c, planner.J) and got.any() and not got.all()
    np.testing.assert_array_equal(got, ref)
    sub = np.flatnonzero(got.any(axis=1))[::2]
    np.testing.assert_array_equal(planner.conflicts(planner.select(rings, sub), obstacles),
                                  ref[sub])
    hits, per = planner.conflict_hits(rings, obstacles)
    np.testing.assert_array_equal(hits, ref)
    assert per.shape == (c, planner.J, 3) and np.array_equal(per.any(axis=2), ref)
    # the true footprints' swept sets: one batch per interval, each the hull of j and j + 1
    from uncertain_objects.boxes import box_corners
    t = planner.check_times
    truth = box_corners((xy[:, 0][None] + 15.0 * t[:, None]),
                        np.broadcast_to(xy[:, 1], (t.size, 3)), 0.0, 5.0, 2.0)
    swept = planner.truth_swept(truth)
    assert len(swept) == planner.J and all(len(s) == 3 for s in swept)
    for j in (0, planner.J - 1):
        for k in range(3):
            want = shapely.MultiPoint(np.concatenate([truth[j, k], truth[j + 1, k]])).convex_hull
            have = shapely.Polygon(swept[j].vertices[k, :swept[j].counts[k]])
            assert have.symmetric_difference(want).area < 1e-9
    np.testing.assert_array_equal(planner.conflicts(rings, swept),
                                  planner.conflicts(lists, [[s.vertices[k, :s.counts[k]]
                                                             for k in range(3)] for s in swept]))
    empty = planner.conflicts(rings, [[] for _ in range(planner.J)])
    assert empty.shape == (c, planner.J) and not empty.any()


def test_swept_sets_far_from_every_obstacle_become_their_boxes_with_the_same_answers(planner):
    """ego_swept(..., against=boxes) hulls only the sets whose bounding box meets an
    obstacle's; the rest are their boxes, and every check answers as with hulls."""
    from sim_harness.check_sets import boxes_of
    from sim_harness.controller import rollout

    rng = np.random.default_rng(11)
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    for trial in range(6):
        n = int(rng.integers(1, 6))
        xy = np.column_stack([rng.uniform(5, 90, n), rng.choice(LANES, n) + rng.normal(0, 0.5, n)])
        vel = np.column_stack([rng.uniform(0, 30, n), rng.normal(0, 0.5, n)])
        preds = _predictions(planner, xy, vel, std=float(rng.uniform(0.05, 1.0)))
        lane_idx, y_ref, v_ref, yaw_ref, _ = planner.candidates(ego, LANES, preds)
        ro = rollout(ego, y_ref, v_ref, planner.dt, planner.env.substeps, length=5.0,
                     yaw_ref=yaw_ref)
        obstacles = planner.object_swept([planner.hulls(b) for b in preds])
        if trial == 0:  # an obstacle box touching one set's box exactly from the right
            full = planner.ego_swept(ro, 5.0, 2.0)
            lo, hi = full.vertices[5].min(axis=0), full.vertices[5].max(axis=0)
            j = 5 % planner.J
            touch = np.array([[hi[0], lo[1]], [hi[0] + 2, lo[1]], [hi[0] + 2, hi[1]],
                              [hi[0], hi[1]]])
            obstacles = [list(o) for o in obstacles]
            obstacles[j].append(touch)
        exact = planner.ego_swept(ro, 5.0, 2.0)
        cheap = planner.ego_swept(ro, 5.0, 2.0, [boxes_of(o) for o in obstacles])
        assert len(cheap) == len(exact)
        boxed = cheap.counts == 4
        assert boxed.any()
        np.testing.assert_array_equal(planner.conflicts(cheap, obstacles),
                                      planner.conflicts(exact, obstacles))
        if trial == 0:
            assert planner.conflicts(exact, obstacles)[0, j]
        # a boxed set holds its hull: the box's corners bound every hull vertex
        k = np.flatnonzero(boxed & (exact.counts != 4))
        if k.size:
            i = int(k[0])
            v = exact.vertices[i, :exact.counts[i]]
            box = cheap.vertices[i, :4]
            assert np.all(v >= box.min(axis=0) - 1e-12) and np.all(v <= box.max(axis=0) + 1e-12)
    none = planner.ego_swept(ro, 5.0, 2.0, [(np.zeros((0, 2)), np.zeros((0, 2)))] * planner.J)
    assert (none.counts == 4).all()


def test_row_interpolation_is_numpys_to_the_bit():
    from sim_harness.planner import _interp_rows

    rng = np.random.default_rng(3)
    for _ in range(200):
        xp = np.unique(rng.uniform(0.0, 5.0, int(rng.integers(4, 30))))
        fp = rng.normal(size=(7, xp.size))
        x = rng.uniform(-1.0, 6.0, 40)
        x[:3], x[3] = xp[:3], xp[-1]  # on the knots and at the last one
        ref = np.stack([np.interp(x, xp, r) for r in fp])
        np.testing.assert_array_equal(_interp_rows(x, xp, fp), ref)


def test_truth_with_no_vehicles_leaves_every_blocked_candidate_free(planner):
    """A hull (a false positive, say) blocks candidates while the recorded truth holds no
    vehicle at all: the truth check runs on empty swept sets."""
    ego = np.array([0.0, -4.0, 0.0, 25.0])
    preds = _predictions(planner, np.array([[30.0, -4.0]]), np.array([[10.0, 0.0]]), std=0.3)
    empty = np.zeros((planner.J + 1, 0, 4, 2))
    swept = planner.truth_swept(empty)
    assert len(swept) == planner.J and all(len(s) == 0 for s in swept)
    plan = planner.plan(ego, 5.0, 2.0, LANES, preds, true_corners=empty)
    assert plan.blocked.any() and not plan.blocked_true.any()

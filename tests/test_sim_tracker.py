"""Kalman tracker: hand-computed steps, pure/stateful agreement, gating, NEES, prediction."""

import numpy as np
import pytest
from scipy.stats import chi2

from sim_harness.config import TrackerConfig
from sim_harness.forecast import predict_tracks
from sim_harness.tracker import (
    ACCEL_WINDOW,
    Tracker,
    Tracks,
    associate,
    kf_predict,
    kf_update,
    mahalanobis2,
    tracker_step,
    update_accel,
)
from uncertain_objects import UncertainBoxes
from uncertain_objects.prediction import transition


def _det(xy, var=0.04, ids=None):
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    n = len(xy)
    mean = np.column_stack([xy, np.full(n, np.log(5.0)), np.full(n, np.log(2.0)),
                            np.zeros(n), np.ones(n)])
    cov = np.zeros((n, 6, 6))
    cov[:, 0, 0] = cov[:, 1, 1] = var
    return UncertainBoxes(mean, cov=cov, ids=np.zeros(n, int) if ids is None else ids,
                          frame="road")


NONE = UncertainBoxes(np.zeros((0, 6)), ids=np.zeros(0, int), frame="road")


def test_predict_by_hand():
    x = np.array([[0.0, 1.0, 10.0, -1.0]])
    P = np.diag([1.0, 1.0, 4.0, 4.0])[None]
    xn, Pn = kf_predict(x, P, 0.5, process_noise=2.0)
    np.testing.assert_allclose(xn, [[5.0, 0.5, 10.0, -1.0]])
    # var x = 1 + 0.25 * 4 + q dt^3 / 3 = 2 + 2 * 0.125 / 3
    assert Pn[0, 0, 0] == pytest.approx(2.0 + 0.25 / 3)
    assert Pn[0, 0, 2] == pytest.approx(0.5 * 4 + 2.0 * 0.25 / 2)
    assert Pn[0, 2, 2] == pytest.approx(4.0 + 2.0 * 0.5)
    F, Q = transition(0.0, 3.0)
    np.testing.assert_array_equal(F, np.eye(4))
    np.testing.assert_array_equal(Q, np.zeros((4, 4)))
    with pytest.raises(ValueError, match="dt"):
        kf_predict(x, P, -1.0, 1.0)


def test_update_by_hand():
    # scalar per axis: P = 3, R = 1 -> gain 3/4
    x = np.zeros((1, 4))
    P = np.diag([3.0, 3.0, 1.0, 1.0])[None]
    xn, Pn = kf_update(x, P, np.array([[4.0, -8.0]]), np.eye(2)[None])
    np.testing.assert_allclose(xn[0, :2], [3.0, -6.0])
    np.testing.assert_allclose(Pn[0, :2, :2], 0.75 * np.eye(2))
    np.testing.assert_allclose(Pn[0, 2:, 2:], np.eye(2))


def test_gating_and_hungarian():
    x = np.array([[0.0, 0.0, 0, 0], [10.0, 0.0, 0, 0]])
    P = np.broadcast_to(np.eye(4), (2, 4, 4)).copy()
    z = np.array([[10.5, 0.0], [0.2, 0.0], [50.0, 0.0]])
    R = np.broadcast_to(np.eye(2), (3, 2, 2)).copy()
    d2 = mahalanobis2(x, P, z, R)
    assert d2[0, 1] == pytest.approx(0.04 / 2) and d2[1, 0] == pytest.approx(0.25 / 2)
    rows, cols = associate(d2, gate=13.8)
    assert sorted(zip(rows.tolist(), cols.tolist())) == [(0, 1), (1, 0)]
    rows, cols = associate(d2[:, 2:], gate=13.8)  # only the far detection: gated out
    assert rows.size == 0


def test_pure_and_stateful_agree():
    cfg = TrackerConfig()
    rng = np.random.default_rng(4)
    frames = []
    for k in range(8):
        pts = np.array([[20.0 + 5 * k, 0.0], [40.0 + 4 * k, -4.0]]) + 0.1 * rng.normal(size=(2, 2))
        if k == 3:
            pts = pts[:1]
        frames.append(_det(pts, ids=np.arange(len(pts))))
    prior = np.array([22.0, 0.0])  # new tracks start at about the traffic's speed
    tr = Tracker(cfg)
    tr.velocity_prior = prior
    tracks, next_id = Tracks(), 0
    for k, d in enumerate(frames):
        dt = 0.0 if k == 0 else 0.2
        a = tr.step(d, dt)
        tracks, next_id = tracker_step(tracks, d, dt, cfg, prior, next_id)
        for f in ("ids", "x", "P", "misses", "hits", "truth"):
            np.testing.assert_array_equal(getattr(a, f), getattr(tracks, f))
    assert len(tracks) == 2 and tracks.hits.tolist() == [8, 7]


def test_pure_step_does_not_modify_its_input():
    cfg = TrackerConfig()
    d = _det([[0.0, 0.0]])
    t1, n = tracker_step(Tracks(), d, 0.0, cfg, np.zeros(2), 0)
    snapshot = {f: getattr(t1, f).copy() for f in ("x", "P", "hits", "misses")}
    tracker_step(t1, _det([[0.1, 0.1]]), 0.2, cfg, np.zeros(2), n)
    for f, v in snapshot.items():
        np.testing.assert_array_equal(getattr(t1, f), v)


def test_birth_and_death():
    cfg = TrackerConfig(max_misses=2)
    tr = Tracker(cfg)
    d = _det([[0.0, 0.0]])
    tr.step(d, 0.0)
    for _ in range(2):
        assert len(tr.step(NONE, 0.2)) == 1
    assert len(tr.step(NONE, 0.2)) == 0
    tr.step(d, 0.2)
    assert tr.tracks.ids.tolist() == [1]  # ids are never reused
    with pytest.raises(ValueError, match="UncertainBoxes"):
        tr.step(d.mean, 0.2)


def test_nees_is_consistent():
    """Normalised estimation error squared of a CV target: mean 4 (4 dof), 3 std errors."""
    q, r, dt = 0.5, 0.25, 0.2
    cfg = TrackerConfig(process_noise=q, birth_speed_std=5.0)
    rng = np.random.default_rng(11)
    F, Q = transition(dt, q)
    L = np.linalg.cholesky(Q)
    nees = []
    for _ in range(40):
        tr = Tracker(cfg)
        tr.velocity_prior = np.array([25.0, 0.0])
        x = np.array([0.0, 0.0, 25.0 + 5.0 * rng.normal(), 1.0 * rng.normal()])
        for k in range(40):
            if k:
                x = F @ x + L @ rng.normal(size=4)
            z = x[:2] + np.sqrt(r) * rng.normal(size=2)
            t = tr.step(_det(z[None], var=r), 0.0 if k == 0 else dt)
            if k >= 10:
                e = x - t.x[0]
                nees.append(e @ np.linalg.solve(t.P[0], e))
    nees = np.array(nees)
    # samples within a run are correlated: use the run means (40 independent values)
    per_run = nees.reshape(40, -1).mean(axis=1)
    se = per_run.std(ddof=1) / np.sqrt(per_run.size)
    assert abs(per_run.mean() - 4.0) < 3 * se + 0.05 * 4.0
    assert np.mean(nees <= chi2.ppf(0.95, 4)) > 0.9


def test_predicted_tracks_follow_the_tracker_model():
    """predict_tracks against the constant-velocity algebra written out by hand:
    mean x + t v, position covariance the top-left block of F P F^T + Q."""
    cfg = TrackerConfig()
    tr = Tracker(cfg)
    tr.velocity_prior = np.array([20.0, 0.0])
    for k, pts in enumerate([[[10.0, 0.0], [30.0, -4.0]], [[14.1, 0.05], [33.0, -4.1]]]):
        tr.step(_det(pts, ids=np.arange(2)), 0.0 if k == 0 else 0.2)
    times = np.array([0.0, 0.4, 1.2, 3.2])
    preds = predict_tracks(tr.tracks, times, cfg.process_noise, origin=(1.0, 2.0))
    q = cfg.process_noise
    x, P = tr.tracks.x, tr.tracks.P
    for t, b in zip(times, preds):
        np.testing.assert_allclose(b.mean[:, :2], x[:, :2] + t * x[:, 2:], atol=1e-9)
        pos = P[:, :2, :2] + t * (P[:, :2, 2:] + P[:, 2:, :2]) + t * t * P[:, 2:, 2:] \
            + q * t ** 3 / 3 * np.eye(2)
        np.testing.assert_allclose(b.cov[:, :2, :2], pos, atol=1e-9)
        np.testing.assert_allclose(b.velocity_cov, P[:, 2:, 2:] + q * t * np.eye(2), atol=1e-9)
        assert b.frame == "road" and b.origin.tolist() == [1.0, 2.0]
        np.testing.assert_array_equal(b.ids, tr.tracks.ids)
    assert preds[-1].cov[0, 0, 0] > preds[0].cov[0, 0, 0] + 1.0  # grows over the horizon


def test_position_floor_dominates_filter_and_detection():
    from sim_harness.tracker import position_floor

    rng = np.random.default_rng(3)
    A = rng.standard_normal((50, 4, 4))
    P = A @ A.transpose(0, 2, 1) * 0.1
    B = rng.standard_normal((50, 2, 2))
    R = B @ B.transpose(0, 2, 1) * 0.2
    F = position_floor(P, R)
    for name, lower in (("P", P[:, :2, :2]), ("R", R)):
        gap = np.linalg.eigvalsh(F[:, :2, :2] - lower).min()
        assert gap > -1e-12, name
    assert np.linalg.eigvalsh(F).min() > -1e-12
    np.testing.assert_array_equal(F[:, 2:, 2:], P[:, 2:, 2:])
    big = P.copy()
    big[:, :2, :2] += 10 * np.eye(2)  # already above R: unchanged
    np.testing.assert_allclose(position_floor(big, R), big)


def test_position_floor_keeps_a_static_track_as_uncertain_as_its_detections():
    cfg = TrackerConfig(process_noise=1e-6, position_floor=True)
    tracker = Tracker(cfg)
    cov = np.eye(6) * 0.04
    for _ in range(20):
        tracker.step(UncertainBoxes(np.array([[5.0, 1.0, 1.5, 0.6, 0.0, 1.0]]), cov=cov[None]),
                     0.2)
    P = tracker.tracks.P[0, :2, :2]
    assert np.linalg.eigvalsh(P - 0.04 * np.eye(2)).min() > -1e-12
    plain = Tracker(TrackerConfig(process_noise=1e-6))
    for _ in range(20):
        plain.step(UncertainBoxes(np.array([[5.0, 1.0, 1.5, 0.6, 0.0, 1.0]]), cov=cov[None]), 0.2)
    assert np.trace(plain.tracks.P[0, :2, :2]) < 0.2 * np.trace(P)  # averaging shrinks it


def test_measurement_floor_leaves_noise_above_it_untouched():
    from sim_harness.tracker import measurement_floor

    R = np.array([[[0.04, 0.01], [0.01, 0.03]], [[0.0, 0.0], [0.0, 0.0]],
                  [[0.02, 0.0], [0.0, 0.0001]]])
    F = measurement_floor(R, 0.1)
    np.testing.assert_array_equal(F[0], R[0])  # above the floor: bit for bit
    np.testing.assert_allclose(F[1], 0.01 * np.eye(2), atol=1e-15)
    np.testing.assert_allclose(F[2], np.diag([0.02, 0.01]), atol=1e-15)
    assert measurement_floor(R, 0.0) is R


def test_measurement_floor_keeps_an_exact_lane_changer_tracked():
    # zero-variance detections of a car changing lane in 1.5 s: without a floor the
    # filter trusts each position exactly, the gate drops the car and its track is
    # re-born; the default floor halves the re-births, a 0.2 m floor removes them
    dt, n = 0.2, 30
    t = dt * np.arange(n)
    s = np.clip((t - 1.0) / 1.5, 0.0, 1.0)
    xy = np.column_stack([20.0 + 22.0 * t, 4.0 * (3 * s ** 2 - 2 * s ** 3)])

    def births(floor):
        tracker = Tracker(TrackerConfig(min_measurement_std=floor))
        tracker.velocity_prior = np.array([25.0, 0.0])
        for k in range(n):
            mean = np.array([[*xy[k], 1.5, 0.6, 0.0, 1.0]])
            tracker.step(UncertainBoxes(mean), dt if k else 0.0)
        return tracker.next_id

    assert births(0.0) == 3
    assert births(TrackerConfig().min_measurement_std) == 2
    assert births(0.2) == 1


def _braking_run(cfg, a, var, seed, frames=16, v0=25.0):
    """Track one vehicle braking at a [m/s^2] from v0, seen every 0.2 s with position
    variance var; returns the track ids seen and the acceleration estimates."""
    rng = np.random.default_rng(seed)
    tracker = Tracker(cfg)
    tracker.velocity_prior = np.array([v0, 0.0])
    ids, acc = set(), []
    for k in range(frames):
        t = 0.2 * k
        x = v0 * t - 0.5 * a * t * t if a * t < v0 else v0 * v0 / (2 * a)
        tracker.step(_det([[x + np.sqrt(var) * rng.standard_normal(), 0.0]], var=var),
                     0.2 if k else 0.0)
        ids.add(int(tracker.tracks.ids[0]))
        acc.append(float(tracker.tracks.accel[0]))
    return ids, np.array(acc)


@pytest.mark.parametrize("a", [6.0, 8.0])
def test_a_braking_lead_keeps_its_track(a):
    # the constant-velocity gate alone loses a hard-braking lead within a second at every
    # noise level (its track dies and is re-born); the maneuver pass keeps it
    for var in (1e-4, 0.01, 0.04):
        for seed in range(3):
            ids, _ = _braking_run(TrackerConfig(), a, var, seed)
            assert len(ids) == 1, (a, var, seed)
            lost, _ = _braking_run(TrackerConfig(maneuver_noise=None), a, var, seed)
            assert len(lost) > 1, (a, var, seed)


def test_acceleration_estimate_follows_a_braking_vehicle():
    # the velocity change over ACCEL_WINDOW frames: none before ACCEL_WINDOW hits, then
    # the deceleration (a constant-velocity filter lags a constant acceleration by a
    # constant velocity)
    for a in (6.0, 8.0):
        _, acc = _braking_run(TrackerConfig(), a, 1e-4, 0)
        assert np.all(acc[:ACCEL_WINDOW - 1] == 0.0)
        assert np.mean(acc[-8:]) == pytest.approx(-a, abs=0.5)
    # a steady vehicle at calibrated noise has none to speak of
    _, steady = _braking_run(TrackerConfig(), 0.0, 0.04, 1, frames=200, v0=20.0)
    assert np.all(np.abs(steady) < 2.0)


def test_update_accel_by_hand():
    hist = np.array([[20.0, 19.0, 18.0, 17.0, 16.0], [5.0, 5.0, 5.0, 5.0, 5.0]])
    new, acc = update_accel(hist, np.array([15.0, 5.0]), 0.2, np.array([ACCEL_WINDOW, 2]))
    np.testing.assert_array_equal(new, [[19.0, 18.0, 17.0, 16.0, 15.0], [5.0] * 5])
    # (15 - 19) / (4 * 0.2) = -5; the young track gets none
    np.testing.assert_allclose(acc, [-5.0, 0.0])
    _, none = update_accel(hist, np.array([15.0, 5.0]), 0.0, np.array([9, 9]))
    np.testing.assert_array_equal(none, [0.0, 0.0])


def test_braking_forecast_moves_only_braking_means():
    n = 3
    x = np.column_stack([np.zeros(n), np.zeros(n), np.array([20.0, 20.0, 10.0]), np.zeros(n)])
    P = np.tile(np.diag([0.04, 0.04, 0.25, 0.25]), (n, 1, 1))
    tracks = Tracks(ids=np.arange(n), x=x, P=P,
                    shape_mean=np.tile([np.log(4.5), np.log(1.9), 0.0, 1.0], (n, 1)),
                    shape_cov=np.tile(np.eye(4) * 1e-3, (n, 1, 1)),
                    misses=np.zeros(n, dtype=np.int64), hits=np.full(n, 9),
                    truth=np.arange(n), accel=np.array([-8.0, -1.0, -5.0]))
    times = np.array([0.0, 1.0, 3.0])
    cv = predict_tracks(tracks, times, 0.5)
    br = predict_tracks(tracks, times, 0.5, braking=True)
    # by hand: 20 t - 4 t^2 until 2.5 s (25 m), CV under the threshold, 10 m/s at -5 stops
    # after 2 s and 10 m
    np.testing.assert_allclose([b.mean[:, 0] for b in br],
                               [[0, 0, 0], [16, 20, 7.5], [25, 60, 10]])
    for b, c in zip(br, cv):
        np.testing.assert_array_equal(b.cov, c.cov)
        np.testing.assert_array_equal(b.mean[:, 1:], c.mean[:, 1:])


def test_tracker_config_refuses_an_unknown_forecast_model():
    assert TrackerConfig(forecast_model="lane_keep").forecast_model == "lane_keep"
    with pytest.raises(ValueError, match="forecast_model"):
        TrackerConfig(forecast_model="lanekeep")


def _stopped_car_run(cfg, var, seed, frames=10, v_ego=25.0):
    """A stopped car at 80 m seen every 0.2 s by an ego at v_ego (the birth prior);
    returns the tracker after the frames."""
    rng = np.random.default_rng(seed)
    tracker = Tracker(cfg)
    tracker.velocity_prior = np.array([v_ego, 0.0])
    for k in range(frames):
        xy = np.array([[80.0, -4.0]]) + np.sqrt(var) * rng.standard_normal((1, 2))
        tracker.step(_det(xy, var=var), 0.2 if k else 0.0)
    return tracker


@pytest.mark.parametrize("var", [0.0, 0.04, 0.25])
def test_two_point_initiation_confirms_a_stopped_car(var):
    # one frame after birth at the ego's 25 m/s the car is 5 m behind its predicted
    # position: outside the gate at low noise, so without the initiation pass it is
    # born again every frame and never confirmed (at 0.5 m noise the gate still holds it)
    cfg = TrackerConfig()
    for seed in range(3):
        tr = _stopped_car_run(cfg, var, seed)
        assert tr.next_id == 1 and len(tr.confirmed()) == 1, (var, seed)
        # its velocity: stopped, within 4 standard deviations of the filter's own
        x, P = tr.tracks.x[0], tr.tracks.P[0]
        assert abs(x[2]) < 4 * np.sqrt(P[2, 2]) + 1e-9, (var, seed, x[2], P[2, 2])
        lost = _stopped_car_run(TrackerConfig(initiation_speed_std=None), var, seed)
        if var == 0.0:  # oracle perception: born again in every one of the 10 frames
            assert lost.next_id == 10 and len(lost.confirmed()) == 0, seed
        elif var < 0.1:
            assert lost.next_id > 1, (var, seed)


def test_initiation_pass_takes_the_two_point_velocity_and_leaves_matched_tracks_alone():
    # a confirmed car at 20 m keeps its own detection; a stopped car born at 60 m, 6 m
    # behind its predicted position 0.2 s later (outside the gates of the 30 m/s birth
    # prior and of the maneuver pass), takes the two positions' difference, 0 m/s (by
    # hand: 30 - 6 * 80 / 16.02 = 0.04 m/s at a 20 m/s initiation std)
    cfg = TrackerConfig()
    tracker = Tracker(cfg)
    tracker.velocity_prior = np.array([30.0, 0.0])
    for k in range(5):
        tracker.step(_det([[20.0 + 5.0 * k, 0.0]], var=0.01), 0.2 if k else 0.0)
    old = int(tracker.tracks.ids[0])
    tracker.step(_det([[45.0, 0.0], [60.0, 4.0]], var=0.01), 0.2)
    tracker.step(_det([[50.0, 0.0], [60.0, 4.0]], var=0.01), 0.2)
    by_id = dict(zip(tracker.tracks.ids.tolist(), range(len(tracker.tracks))))
    assert set(by_id) == {old, old + 1}
    new = by_id[old + 1]
    assert tracker.tracks.hits[new] == 2
    assert abs(tracker.tracks.x[new, 2]) < 0.1
    assert tracker.tracks.x[by_id[old], 2] == pytest.approx(25.0, abs=0.1)


def test_initiation_speed_std_must_be_positive():
    with pytest.raises(ValueError, match="initiation_speed_std"):
        TrackerConfig(initiation_speed_std=0.0)


def test_lane_forecast_stops_the_lateral_mean_at_the_lane_being_entered():
    # three tracks at 20 m/s: one 1.9 m into a change towards the lane at -8 m (-1 m/s
    # across), one on its lane centre, one beyond the outermost centre drifting out
    n = 3
    x = np.array([[0.0, -6.1, 20.0, -1.0], [0.0, -4.0, 20.0, 0.0], [0.0, -8.3, 20.0, -0.5]])
    P = np.tile(np.diag([0.04, 0.04, 0.25, 0.25]), (n, 1, 1))
    tracks = Tracks(ids=np.arange(n), x=x, P=P,
                    shape_mean=np.tile([np.log(4.5), np.log(1.9), 0.0, 1.0], (n, 1)),
                    shape_cov=np.tile(np.eye(4) * 1e-3, (n, 1, 1)),
                    misses=np.zeros(n, dtype=np.int64), hits=np.full(n, 9),
                    truth=np.arange(n), accel=np.zeros(n))
    times = np.array([0.0, 1.0, 3.2])
    lanes = np.array([0.0, -4.0, -8.0])
    cv = predict_tracks(tracks, times, 0.5)
    ln = predict_tracks(tracks, times, 0.5, lanes_y=lanes)
    # by hand: -6.1 - t until -8 (1.9 s), the centre stays, the outer one where it is
    np.testing.assert_allclose([b.mean[:, 1] for b in ln],
                               [[-6.1, -4.0, -8.3], [-7.1, -4.0, -8.3], [-8.0, -4.0, -8.3]])
    for b, c in zip(ln, cv):
        np.testing.assert_array_equal(b.cov, c.cov)
        np.testing.assert_array_equal(b.mean[:, 0], c.mean[:, 0])


def _mobil_lane_change(seconds=4.0):
    """A highway-env traffic car (default steering) changing lanes at 25 m/s: its
    positions every 0.2 s policy step, the change commanded after 1 s."""
    from sim_harness.config import EnvConfig
    from sim_harness.env_adapter import HighwayAdapter
    from sim_harness.scenarios.actors import lane_index, lane_of, spawn

    adapter = HighwayAdapter(EnvConfig(vehicles=0, duration=seconds + 1.0))
    adapter.reset(0)
    try:
        env = adapter.env.unwrapped
        ego = env.vehicle
        lane = lane_of(ego)
        other = lane + (1 if lane == 0 else -1)
        v = spawn(env.road, lane, ego.position[0] + 60.0, 25.0, ego, 0.0)
        xy = []
        for k in range(int(round(seconds / 0.2))):
            if k == 5:
                v.target_lane_index = lane_index(env.road, other)
            adapter.step(np.array([0.0, 0.0]))
            xy.append(v.position.copy())
        return np.array(xy)
    finally:
        adapter.close()


def test_the_lateral_maneuver_pass_keeps_a_lane_changing_car_on_its_track():
    # highway-env's lane change reaches about 6 m/s across the road within a step; with a
    # small lateral density the exact (oracle) positions leave the gate across the road,
    # the track is lost and re-born; the maneuver pass across the road keeps one track
    xy = _mobil_lane_change()
    vy = np.abs(np.diff(xy[:, 1])) / 0.2
    assert vy.max() > 5.0  # the manoeuvre the pass is for
    for cfg, one in ((TrackerConfig(lateral_noise=0.02), False),
                     (TrackerConfig(lateral_noise=0.02, maneuver_lateral_noise=50.0), True)):
        tracker = Tracker(cfg)
        tracker.velocity_prior = np.array([25.0, 0.0])
        ids = set()
        for k, p in enumerate(xy):
            tracker.step(_det([p], var=0.0), 0.2 if k else 0.0)
            ids.update(int(i) for i in tracker.confirmed().ids)
        assert (len(ids) == 1) is one, ids
        if one:  # and its state ends in the new lane at rest across the road
            x = tracker.tracks.x[0]
            assert x[1] == pytest.approx(xy[-1, 1], abs=0.2)
            assert abs(x[3]) < 1.0


def test_the_lateral_maneuver_density_is_validated_and_used():
    assert TrackerConfig(lateral_noise=0.02).maneuver == (50.0, 0.02)
    assert TrackerConfig(lateral_noise=0.02, maneuver_lateral_noise=40.0).maneuver == (50.0, 40.0)
    with pytest.raises(ValueError, match="maneuver_lateral_noise"):
        TrackerConfig(maneuver_lateral_noise=0.0)


def test_tentative_tracks_are_checked_from_their_second_hit_when_asked():
    def run(cfg, frames):
        tracker = Tracker(cfg)
        tracker.velocity_prior = np.array([20.0, 0.0])
        out = []
        for k, seen in enumerate(frames):
            tracker.step(_det([[20.0 + 4.0 * k, 0.0]]) if seen else NONE, 0.2 if k else 0.0)
            out.append((len(tracker.confirmed()), len(tracker.checked())))
        return out

    frames = [True, True, False, True, True]
    # off: only confirmed tracks (3 hits); on: from the second hit while it is seen
    assert run(TrackerConfig(), frames) == [(0, 0), (0, 0), (0, 0), (1, 1), (1, 1)]
    assert run(TrackerConfig(tentative_checks=True), frames) == \
        [(0, 0), (0, 1), (0, 0), (1, 1), (1, 1)]

"""Conflict metrics against hand-worked cases (sim_harness.conflict_metrics)."""

import numpy as np
import pytest

from sim_harness import conflict_metrics as cm
from uncertain_objects.box_geometry import box_corners


def rect(x, y, yaw=0.0, length=4.0, width=2.0):
    return box_corners(x, y, yaw, length, width)


def test_conflict_table_counts_and_rates_by_hand():
    hull = np.array([[True, False, False], [True, True, False]])
    truth = np.array([[True, True, False], [False, True, False]])
    table = cm.conflict_table(hull, truth)
    # pairs: (T,T) hit, (F,T) missed, (F,F) free, (T,F) false alarm, (T,T) hit, (F,F) free
    assert (table.missed, table.false_alarms, table.hits, table.free) == (1, 1, 2, 2)
    assert cm.missed_conflict_rate(hull, truth) == pytest.approx(1 / 6)
    assert cm.false_alarm_rate(hull, truth) == pytest.approx(1 / 6)
    assert table.miss_given_conflict == pytest.approx(1 / 3)
    assert table.false_alarm_given_free == pytest.approx(1 / 3)
    valid = np.array([[True, True, True], [False, False, False]])
    assert cm.missed_conflict_rate(hull, truth, valid) == pytest.approx(1 / 3)
    assert cm.false_alarm_rate(hull, truth, valid) == 0.0


def test_conflict_table_empty_and_bad_input():
    empty = np.zeros((0, 4), dtype=bool)
    assert np.isnan(cm.missed_conflict_rate(empty, empty))
    with pytest.raises(ValueError, match="shape"):
        cm.conflict_table(np.zeros((2, 3), bool), np.zeros((3, 2), bool))
    with pytest.raises(ValueError, match="boolean"):
        cm.conflict_table(np.zeros((2, 3)), np.zeros((2, 3), bool))


@pytest.mark.parametrize("dx, overlap", [(4.0, True), (4.0 + 1e-6, False), (3.0, True),
                                         (-4.0, True), (-4.0 - 1e-6, False)])
def test_boxes_overlap_touching_edges_count(dx, overlap):
    # two 4 m long boxes whose centres are dx apart: they touch at |dx| = 4
    assert bool(cm.boxes_overlap(rect(0.0, 0.0), rect(dx, 0.0))) is overlap


def test_boxes_overlap_rotated_cases():
    # a 2 m square at the origin, corners (+-1, +-1), and the same square turned 45 deg
    # centred at (c, c): its edge nearest the origin is x + y = 2 c - sqrt(2), so the
    # two are apart for c > 1 + sqrt(2) / 2 while their bounding boxes overlap up to
    # c < 1 + sqrt(2)
    square = rect(0.0, 0.0, 0.0, 2.0, 2.0)
    apart = rect(1.8, 1.8, np.pi / 4, 2.0, 2.0)
    assert not cm.boxes_overlap(square, apart)
    c = 1.0 + np.sqrt(2.0) / 2  # the square's corner lies on the diamond's edge
    touch = rect(c, c, np.pi / 4, 2.0, 2.0)
    assert cm.boxes_overlap(square, touch) and cm.boxes_overlap(touch, square)
    assert not cm.boxes_overlap(square, rect(c + 1e-6, c + 1e-6, np.pi / 4, 2.0, 2.0))


def test_boxes_overlap_broadcasts_and_validates():
    a = rect(np.zeros(3), np.zeros(3))
    b = rect(np.array([0.0, 10.0, 3.9]), np.zeros(3))
    assert cm.boxes_overlap(a, b).tolist() == [True, False, True]
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        cm.boxes_overlap(np.zeros((3, 2)), b)


def straight(speeds, times, y=0.0):
    """Candidates at constant speeds from x = 0 (C, T, 3)."""
    speeds = np.asarray(speeds, dtype=float)
    x = speeds[:, None] * np.asarray(times)[None]
    return np.stack([x, np.full_like(x, y), np.zeros_like(x)], -1)


def test_true_conflicts_stopped_car_by_hand():
    times = np.array([0.5, 1.0, 1.5, 2.0])
    poses = straight([0.0, 10.0, 20.0], times)
    # a stopped car (4 m) whose rear is 16 m ahead of the ego's centre: the ego's front
    # (2 m ahead of its centre) reaches it after 14 m: at 10 m/s it is 20 m ahead after
    # 2 s (front at 22 m > 16 m): conflict; stationary ego: free; 20 m/s: conflict at 1 s
    xy = np.tile([[18.0, 0.0]], (4, 1, 1))
    yaw = np.zeros((4, 1))
    hit = cm.true_conflicts(poses, 4.0, 2.0, xy, yaw, np.array([4.0]), np.array([2.0]))
    assert hit.tolist() == [False, True, True]
    # the car exists only for the first second: the 10 m/s candidate (front at 7 and 12 m
    # then) never reaches it, the 20 m/s one does at 1 s (front at 22 m)
    present = np.array([[True], [True], [False], [False]])
    hit = cm.true_conflicts(poses, 4.0, 2.0, xy, yaw, np.array([4.0]), np.array([2.0]),
                            present)
    assert hit.tolist() == [False, False, True]
    # a car in the next lane (3.5 m to the left, widths 2 m): never
    xy_side = np.tile([[18.0, 3.5]], (4, 1, 1))
    assert not cm.true_conflicts(poses, 4.0, 2.0, xy_side, yaw, 4.0, 2.0).any()
    # exactly touching side by side (lateral offset = sum of half widths) counts
    xy_touch = np.tile([[10.0, 2.0]], (4, 1, 1))
    assert cm.true_conflicts(straight([10.0], times), 4.0, 2.0, xy_touch, yaw, 4.0, 2.0)[0]


def test_true_conflicts_no_vehicles_and_validation():
    poses = straight([10.0], [0.5, 1.0])
    assert cm.true_conflicts(poses, 4.0, 2.0, np.zeros((2, 0, 2)), np.zeros((2, 0)),
                             np.zeros(0), np.zeros(0)).tolist() == [False]
    with pytest.raises(ValueError, match="others_xy"):
        cm.true_conflicts(poses, 4.0, 2.0, np.zeros((3, 1, 2)), np.zeros((3, 1)), 4.0, 2.0)
    with pytest.raises(ValueError, match="ego size"):
        cm.true_conflicts(poses, 0.0, 2.0, np.zeros((2, 1, 2)), np.zeros((2, 1)), 4.0, 2.0)


def test_regret_by_hand():
    progress = np.array([[10.0, 20.0, 30.0], [10.0, 20.0, 30.0], [5.0, 6.0, 7.0]])
    safe = np.array([[True, True, False], [False, False, False], [True, False, True]])
    chosen = np.array([0, 1, 2])
    r = cm.regret(progress, safe, chosen)
    assert r[0] == pytest.approx(10.0)  # best safe 20, chose 10
    assert np.isnan(r[1])  # no safe candidate
    assert r[2] == pytest.approx(0.0)
    # an unsafe choice that out-progresses every safe one gives a negative regret
    assert cm.regret(progress[:1], safe[:1], np.array([2]))[0] == pytest.approx(-10.0)
    with pytest.raises(ValueError, match="chosen"):
        cm.regret(progress, safe, np.array([0, 1, 3]))


def ttc_case(gap_front, ego_speed=10.0):
    """Ego at x=0 (5 m long), a stopped 5 m car whose rear is ``gap_front`` ahead of its front."""
    pose = np.array([[0.0, 0.0, 0.0]])
    vel = np.array([[ego_speed, 0.0]])
    xy = np.array([[[5.0 + gap_front, 0.0]]])
    return cm.ttc_below_0_95s_share(pose, vel, 5.0, 2.0, xy, np.zeros((1, 1)),
                                    np.zeros((1, 1, 2)), 5.0, 2.0)


def test_ttc_share_by_hand():
    assert ttc_case(5.0) == 1.0   # TTC 0.5 s
    assert ttc_case(9.0) == 1.0   # TTC 0.9 s: touches at the 0.9 s projection
    assert ttc_case(9.6) == 0.0   # TTC 0.96 s: above the bound
    assert ttc_case(20.0) == 0.0
    assert np.isnan(ttc_case(5.0, ego_speed=0.0))  # a stopped ego is not counted


def test_ttc_share_ignores_vehicles_behind_and_absent():
    pose = np.zeros((2, 3))
    vel = np.array([[10.0, 0.0], [10.0, 0.0]])
    # a fast car 6 m behind, closing at 20 m/s: a follower's fault, not counted
    xy = np.array([[[-6.0, 0.0]], [[8.0, 0.0]]])
    ov = np.array([[[30.0, 0.0]], [[0.0, 0.0]]])
    present = np.array([[True], [False]])
    share = cm.ttc_below_0_95s_share(pose, vel, 5.0, 2.0, xy, np.zeros((2, 1)), ov, 5.0, 2.0,
                                     present)
    assert share == 0.0


def test_jerk_and_comfort_by_hand():
    dt = 0.2
    lon = np.array([0.0, 0.5, 1.5, 2.4, 2.41, -4.05, -4.06])
    lat = np.array([0.0, 0.0, 4.89, 4.9, 0.0, 0.0, 0.0])
    j = cm.jerk(lon, dt)
    assert j[:2] == pytest.approx([2.5, 5.0])
    assert cm.max_abs_jerk(lon, dt) == pytest.approx(abs(-4.05 - 2.41) / dt)
    # violations: step 2 (jerk 5.0 > 4.13), 3 (lat 4.9), 4 (2.41 > 2.40),
    # 5 (jerk -32.3), 6 (-4.06 < -4.05); steps 0 and 1 comply (jerk 2.5)
    assert cm.comfort_violation_share(lon, lat, dt) == pytest.approx(5 / 7)
    ok = np.array([0.0, 0.8, 1.6, 2.4, 2.4])  # jerks of 4.0 m/s^3, accelerations at the limit
    assert cm.comfort_violation_share(ok, np.zeros(5), dt) == 0.0
    assert cm.max_abs_jerk(np.array([1.0]), dt) == 0.0
    with pytest.raises(ValueError, match="dt"):
        cm.jerk(lon, 0.0)


def test_collisions_per_km():
    assert cm.collisions_per_km(3, 1500.0) == pytest.approx(2.0)
    assert np.isnan(cm.collisions_per_km(0, 0.0))


def test_intervals_against_closed_forms():
    z2 = 1.959963984540054 ** 2
    assert cm.wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    # Clopper-Pearson with no events: upper = 1 - (alpha / 2)^(1 / n)
    assert cm.clopper_pearson_interval(0, 10)[1] == pytest.approx(1 - 0.025 ** 0.1)
    assert cm.clopper_pearson_interval(10, 10)[0] == pytest.approx(0.025 ** 0.1)
    lo, hi = cm.clopper_pearson_interval(5, 10)
    assert lo == pytest.approx(1 - hi) and lo < 0.5 < hi
    assert cm.wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        cm.wilson_interval(11, 10)


def test_fisher_one_sided_by_hand():
    # 5/10 against 0/10: P = C(10,5) C(10,0) / C(20,5) = 252 / 15504
    assert cm.fisher_greater(5, 10, 0, 10) == pytest.approx(252 / 15504)
    assert cm.fisher_greater(0, 10, 5, 10) == pytest.approx(1.0)
    assert cm.fisher_greater(3, 10, 3, 10) > 0.5


def test_recorded_future_slices_and_pads_the_episode_end():
    s, n = 6, 2
    xy = np.arange(s * n * 2, dtype=float).reshape(s, n, 2)
    yaw = np.zeros((s, n))
    present = np.ones((s, n), dtype=bool)
    present[3, 1] = False
    fxy, fyaw, fp, complete = cm.recorded_future(xy, yaw, present, 1, 3)
    assert complete and np.array_equal(fxy, xy[2:5]) and fp[1, 1] == np.False_
    _, _, fp, complete = cm.recorded_future(xy, yaw, present, 4, 3)
    assert not complete and fp[0].all() and not fp[1:].any()
    with pytest.raises(ValueError, match="step"):
        cm.recorded_future(xy, yaw, present, 6, 3)


def test_unrecorded_states_never_conflict():
    poses = straight([0.0], [0.5])
    xy = np.full((1, 1, 2), np.nan)  # a vehicle not recorded at that time
    assert not cm.true_conflicts(poses, 4.0, 2.0, xy, np.zeros((1, 1)), 4.0, 2.0)[0]


def test_true_conflicts_equal_every_pair_tested():
    """Random scenes with pairs apart, overlapping and touching (edge to edge, corner to
    corner), absent vehicles and NaN states: the same verdicts as the separating-axis
    test on every (candidate, time, vehicle) pair."""
    rng = np.random.default_rng(23)
    for _ in range(30):
        c, t, n = rng.integers(1, 9), rng.integers(1, 6), rng.integers(2, 12)
        poses = np.stack([rng.uniform(0, 40, (c, t)), rng.uniform(-6, 6, (c, t)),
                          rng.uniform(-0.3, 0.3, (c, t))], axis=-1)
        xy = np.stack([rng.uniform(0, 40, (t, n)), rng.uniform(-6, 6, (t, n))], axis=-1)
        yaw = rng.uniform(-0.3, 0.3, (t, n))
        length, width = rng.uniform(3, 6, n), rng.uniform(1.5, 2.2, n)
        # vehicle 0 touches candidate 0 edge to edge at time 0: same heading, just ahead
        e = poses[0, 0]
        gap = 0.5 * (4.5 + length[0])
        xy[0, 0] = e[:2] + gap * np.array([np.cos(e[2]), np.sin(e[2])])
        yaw[0, 0] = e[2]
        # vehicle 1 touches candidate 0 corner to corner at time 0 (the diagonal)
        ce, se = np.cos(e[2]), np.sin(e[2])
        dx, dy = 0.5 * (4.5 + length[1]), 0.5 * (1.9 + width[1])
        xy[0, 1] = e[:2] + [dx * ce - dy * se, dx * se + dy * ce]
        yaw[0, 1] = e[2]
        present = rng.random((t, n)) > 0.2
        present[0, :2] = True
        xy[rng.random((t, n)) > 0.95] = np.nan
        got = cm.true_conflicts(poses, 4.5, 1.9, xy, yaw, length, width, present)
        ego = box_corners(poses[..., 0], poses[..., 1], poses[..., 2], 4.5, 1.9)
        oth = box_corners(np.nan_to_num(xy[..., 0]), np.nan_to_num(xy[..., 1]), yaw,
                          np.broadcast_to(length, (t, n)), np.broadcast_to(width, (t, n)))
        ok = present & np.all(np.isfinite(xy), axis=-1)
        want = (cm.boxes_overlap(ego[:, :, None], oth[None]) & ok[None]).any(axis=(1, 2))
        np.testing.assert_array_equal(got, want)
        if np.isfinite(xy[0, :2]).all():
            assert got[0]  # touching counts
            alone = cm.true_conflicts(poses[:1, :1], 4.5, 1.9, xy[:1, 1:2], yaw[:1, 1:2],
                                      length[1:2], width[1:2])
            assert alone[0]  # the corner touch alone

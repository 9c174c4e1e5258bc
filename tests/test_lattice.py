"""The candidate lattice (sim_harness.lattice)."""

from dataclasses import replace

import numpy as np
import pytest

from sim_harness import lattice
from sim_harness.lattice import LatticeConfig, generate, lateral_profile

LANES = np.array([4.0, 0.0, -4.0])  # lane 0 the leftmost


def test_target_speeds_every_metre_per_second_within_reach():
    cfg = lattice.default_config()
    speeds = lattice.target_speeds(20.0, cfg)
    # reachable over 3.2 s: 20 - 4 * 3.2 = 7.2 .. 20 + 2 * 3.2 = 26.4 m/s
    assert speeds.tolist() == list(np.arange(8.0, 27.0))
    # at rest: 0 .. 6.4; at the limit: capped at 30 and the current speed kept
    assert lattice.target_speeds(0.0, cfg).tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert lattice.target_speeds(29.5, cfg)[-2:].tolist() == [29.5, 30.0]
    assert 29.5 in lattice.target_speeds(29.5, cfg)


def test_candidate_set_shape_and_manoeuvres():
    c = generate(np.array([0.0, 0.0, 0.0, 20.0]), LANES)
    n_speeds = 19  # 8 .. 26 m/s, 20 included
    # keep + 2 neighbours x 3 durations, times the speeds, + the IDM candidate
    assert len(c) == n_speeds * 7 + 1
    assert c.poses.shape == (len(c), 16, 3)
    assert set(c.target_lane[c.kind == "change"].tolist()) == {0, 2}
    assert sorted(set(c.duration[c.kind == "change"].tolist())) == [3.0, 4.0, 5.0]
    # edge lane: one neighbour only
    edge = generate(np.array([0.0, 4.0, 0.0, 20.0]), LANES)
    assert set(edge.target_lane[edge.kind == "change"].tolist()) == {1}


def test_speed_profiles_respect_limits_and_integrate_exactly():
    cfg = lattice.default_config()
    c = generate(np.array([10.0, 0.0, 0.0, 20.0]), LANES, cfg)
    keep = c.kind == "keep"
    assert np.all(c.lon_accel[keep] <= cfg.accel_max + 1e-12)
    assert np.all(c.lon_accel[keep] >= -cfg.brake - 1e-12)
    # the +6 m/s candidate accelerates at 2 m/s^2 for 3 s, then holds 26 m/s:
    # x(3.2) = 20 * 3 + 0.5 * 2 * 9 + 26 * 0.2 = 74.2 m
    k = np.flatnonzero(keep & (c.target_speed == 26.0))[0]
    assert c.progress[k] == pytest.approx(74.2)
    assert c.poses[k, -1, 0] == pytest.approx(84.2)
    assert c.speed[k, -1] == pytest.approx(26.0)
    # holding speed: 64 m
    k0 = np.flatnonzero(keep & (c.target_speed == 20.0))[0]
    assert c.progress[k0] == pytest.approx(64.0)


def test_lane_change_is_a_quintic_reaching_the_lane_centre():
    cfg = replace(lattice.default_config(), lane_change_durations=(3.0,))
    c = generate(np.array([0.0, 0.0, 0.0, 20.0]), LANES, cfg)
    k = np.flatnonzero((c.kind == "change") & (c.target_lane == 0)
                       & (c.target_speed == 20.0))[0]
    y = c.poses[k, :, 1]
    t = c.times
    assert y[t >= 3.0 - 1e-9] == pytest.approx(4.0)  # at the centre from 3 s on
    assert y[np.isclose(t, 1.6)][0] == pytest.approx(4.0 * (10 * (1.6 / 3) ** 3
                                                            - 15 * (1.6 / 3) ** 4
                                                            + 6 * (1.6 / 3) ** 5))
    assert np.all(np.diff(y) >= -1e-12)  # monotone
    # peak lateral acceleration of a quintic: 10 / sqrt(3) * dy / T^2
    assert np.max(np.abs(c.lat_accel[k])) <= 10 / np.sqrt(3) * 4.0 / 9.0 + 1e-9
    assert np.all(c.poses[k, :, 2] > -1e-12)  # heading turns left, toward lane 0


def test_idm_candidate_brakes_behind_a_slow_lead_and_cruises_without():
    cfg = lattice.default_config()
    ego = np.array([0.0, 0.0, 0.0, 25.0])
    c = generate(ego, LANES, cfg, lead_gap=15.0, lead_speed=10.0)
    idm = np.flatnonzero(c.kind == "idm")[0]
    assert c.lon_accel[idm, 0] == pytest.approx(-cfg.brake)
    assert np.all(c.speed[idm] >= 0)
    free = generate(ego, LANES, cfg)
    k = np.flatnonzero(free.kind == "idm")[0]
    # free road below the limit: accelerates, never above accel_max or the limit
    assert np.all(free.lon_accel[k] > 0) and np.all(free.lon_accel[k] <= cfg.accel_max)
    assert np.all(free.speed[k] <= cfg.max_speed)
    # at rest behind a stopped lead 1 m ahead: stays at rest, never reverses
    stop = generate(np.array([0.0, 0.0, 0.0, 0.0]), LANES, cfg, lead_gap=1.0, lead_speed=0.0)
    k = np.flatnonzero(stop.kind == "idm")[0]
    assert np.all(stop.speed[k] >= 0) and stop.progress[k] >= 0


@pytest.mark.parametrize("kwargs, match", [
    ({"speed_step": 0.0}, "speed_step"),
    ({"lane_change_durations": (3.0, -1.0)}, "lane_change_durations"),
    ({"dt": 5.0}, "dt"),
])
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LatticeConfig(**kwargs)


def test_generate_validation():
    with pytest.raises(ValueError, match="ego"):
        generate(np.array([0.0, 0.0, np.nan, 20.0]), LANES)
    with pytest.raises(ValueError, match="speed"):
        generate(np.array([0.0, 0.0, 0.0, -1.0]), LANES)
    with pytest.raises(ValueError, match="lanes_y"):
        generate(np.array([0.0, 0.0, 0.0, 1.0]), np.array([]))


@pytest.mark.parametrize("vy0", [0.0, 1.2, -0.8])
def test_lateral_profile_boundary_conditions(vy0):
    """Offset 0 at lateral speed vy0 and zero acceleration at the start, dy at rest at
    the end (finite differences of the offset, and the profile's own speed and
    acceleration); with vy0 = 0 the minimum-jerk closed form."""
    d, dy, h = 4.0, -3.7, 1e-4
    t = np.array([0.0, h, 2 * h, d - 2 * h, d - h, d, d + 1.0])
    y, vy, ay = lateral_profile(dy, d, t, vy0)
    assert y[0] == 0.0 and (y[1] - y[0]) / h == pytest.approx(vy0, abs=1e-3)
    assert (y[2] - 2 * y[1] + y[0]) / h ** 2 == pytest.approx(0.0, abs=1e-2)
    assert y[5] == pytest.approx(dy, abs=1e-12) and y[6] == pytest.approx(dy, abs=1e-12)
    assert (y[5] - y[4]) / h == pytest.approx(0.0, abs=1e-3)
    assert vy[0] == pytest.approx(vy0) and ay[0] == pytest.approx(0.0, abs=1e-12)
    assert vy[-1] == 0.0 and ay[-1] == 0.0
    if vy0 == 0.0:
        s = np.linspace(0, 1, 9)
        y0, _, _ = lateral_profile(dy, d, s * d)
        np.testing.assert_allclose(y0, dy * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5),
                                   atol=1e-12)


def test_a_plan_during_a_lane_change_continues_it():
    """An ego moving left at 1.5 m/s: every candidate starts at that lateral speed (first
    poses 0.01 s ahead), and a change takes its duration per lane width of offset left:
    2.2 m left to go at a 4 s pace (4 m lanes) are covered, at rest, in 2.2 s."""
    ego = np.array([0.0, -2.2, np.arcsin(1.5 / 20.0), 20.0])  # nearest lane: y = -4
    cfg = LatticeConfig(dt=0.01)
    c = generate(ego, LANES, cfg)
    first = (c.poses[:, 0, 1] - ego[1]) / c.times[0]
    np.testing.assert_allclose(first, 1.5, atol=0.05)
    half = np.flatnonzero((c.kind == "change") & (c.duration == 4.0) & (c.target_lane == 1))
    assert half.size > 10
    k = int(np.argmin(np.abs(c.times - 2.2)))
    np.testing.assert_allclose(c.poses[half, k:, 1], 0.0, atol=1e-9)  # there by 2.2 s
    assert np.all(np.abs(c.poses[half, k - 20, 1]) > 1e-3)  # not 0.2 s before

"""Scenarios: registry, configs, and events that happen as scripted, the same per seed."""

from dataclasses import replace

import numpy as np
import pytest

from sim_harness.config import EnvConfig
from sim_harness.env_adapter import HighwayAdapter
from sim_harness.scenarios import SCENARIOS, get_scenario
from sim_harness.scenarios.actors import bumper_gap, lane_index, lane_of, spawn
from sim_harness.scenarios.aggressive import AggressiveConfig
from sim_harness.scenarios.braking_lead import BrakingLeadConfig
from sim_harness.scenarios.cut_in import CutInConfig
from sim_harness.scenarios.drive import drive, reference_accel
from sim_harness.scenarios.events import EventScript


def run(cfg, seed, steps):
    """Drive the planner-mode ego at constant speed; return adapter, env and script."""
    adapter = HighwayAdapter(cfg.env)
    adapter.reset(seed)
    env = adapter.env.unwrapped
    script = cfg.script(seed)
    script.reset(env)
    for _ in range(steps):
        step(adapter, env, script)
    return adapter, env, script


def empty_road(duration):
    """``cruise``'s road with the planner-mode ego alone on it: config, adapter, env."""
    cfg = replace(get_scenario("cruise"), env=EnvConfig(vehicles=0, duration=duration))
    adapter, env, _ = run(cfg, 0, 0)
    return cfg, adapter, env


def step(adapter, env, script, reference=False):
    """One policy step: the script's events, then the ego's action."""
    if adapter.done:
        return
    script.update(env)
    accel = reference_accel(adapter.scene()) if reference else 0.0
    adapter.step(np.array([accel, 0.0]))


def test_registry_has_every_scenario_with_a_typed_default():
    assert set(SCENARIOS) == {"cruise", "dense", "cut_in", "braking_lead", "aggressive"}
    for name in SCENARIOS:
        cfg = get_scenario(name)
        assert cfg.name == name
        assert isinstance(cfg.env, EnvConfig)
        assert cfg == get_scenario(name)  # frozen values, equal defaults
    assert get_scenario("cruise").env == EnvConfig()  # today's traffic, unchanged
    dense = get_scenario("dense").env
    assert (dense.lanes, dense.vehicles, dense.density) == (4, 50, 2.5)
    with pytest.raises(ValueError, match="cruise, dense, cut_in, braking_lead, aggressive"):
        get_scenario("merge")


@pytest.mark.parametrize("make, match", [
    (lambda: CutInConfig(times=(2.0,)), "times"),          # before the set-up time
    (lambda: CutInConfig(times=(5.0, 4.0)), "increase"),
    (lambda: CutInConfig(times=(40.0,)), "times"),          # after the episode
    (lambda: CutInConfig(gap_range=(20.0, 10.0)), "gap_range"),
    (lambda: CutInConfig(gap_range=(-5.0, 10.0)), "gap_range"),
    (lambda: CutInConfig(max_cross_s=0.5), "max_cross_s"),
    (lambda: BrakingLeadConfig(decel_range=(8.0, 6.0)), "decel_range"),
    (lambda: BrakingLeadConfig(final_speed=-1.0), "final_speed"),
    (lambda: AggressiveConfig(fast_gap_range=(-10.0, 5.0)), "behind"),
    (lambda: AggressiveConfig(politeness=1.5), "politeness"),
])
def test_config_validation(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_event_parameters_depend_on_the_seed_only():
    cfg = get_scenario("cut_in")
    a, b, c = cfg.script(3), cfg.script(3), cfg.script(4)
    assert np.array_equal(a.gaps, b.gaps) and np.array_equal(a.rel_speeds, b.rel_speeds)
    assert not np.array_equal(a.gaps, c.gaps)
    lo, hi = cfg.gap_range
    assert np.all((a.gaps >= lo) & (a.gaps <= hi))
    # another scenario draws from its own stream
    assert not np.array_equal(get_scenario("braking_lead").script(3).gaps[:1], a.gaps[:1])


SHORT_CUT_IN = replace(get_scenario("cut_in"), env=EnvConfig(duration=6.0), times=(3.2,))


def test_cut_in_vehicle_enters_the_ego_lane_within_the_gap_band():
    cfg = SHORT_CUT_IN
    steps = int((cfg.times[0] + cfg.max_cross_s) / cfg.env.dt)
    adapter, env, script = run(cfg, 0, steps)
    try:
        (event,) = script.events
        assert event.kind == "cut_in" and event.scripted and event.completed
        assert event.scheduled == pytest.approx(3.2)
        # entered the lane within max_cross_s of the start, about cross_delay_s after it
        assert 0.0 < event.time - event.scheduled <= cfg.max_cross_s
        # the drawn gap, met up to one step of relative motion (the lane change may end a
        # step before the nominal delay)
        step_slack = abs(script.rel_speeds[0]) * cfg.env.dt + 0.1
        assert event.gap == pytest.approx(script.gaps[0], abs=step_slack)
        lo, hi = cfg.gap_range
        assert lo - step_slack <= event.gap <= hi + step_slack
        rlo, rhi = cfg.relative_speed_range
        assert rlo - 0.1 <= event.relative_speed <= rhi + 0.1
        (actor,) = script.actors + script.retired
        assert lane_of(actor) == lane_of(env.vehicle)  # really in the ego's lane
        assert actor.position[0] > env.vehicle.position[0]  # ahead of it
    finally:
        adapter.close()


@pytest.mark.parametrize("hold", [True, False])
def test_a_cut_in_never_closes_faster_than_drawn_on_an_ego_that_fell_back(hold):
    """The ego brakes after the cut-in vehicle appears (it falls back behind the gap
    reference) and then speeds up to the cut-in: holding the relative speed, the vehicle
    speeds up with it and the relative speed met is the drawn one or milder; at its floor
    alone it closes much faster than drawn."""
    cfg = replace(get_scenario("cut_in"), env=EnvConfig(duration=8.0), times=(4.0,),
                  relative_speed_range=(-4.0, -4.0), gap_range=(15.0, 15.0),
                  hold_relative_speed=hold)
    adapter = HighwayAdapter(cfg.env)
    try:
        adapter.reset(1)
        env = adapter.env.unwrapped
        script = cfg.script(1)
        script.reset(env)
        t = 0.0
        while not adapter.done and not script.events:
            script.update(env)
            # cruise, brake hard once the vehicle is set up (at 1 s), then speed up
            accel = 0.0 if t < 1.0 else (-5.0 if t < 2.0 else 5.0)
            adapter.step(np.array([accel, 0.0]))
            t += cfg.env.dt
        (event,) = script.events
        assert event.completed and event.gap >= 15.0 - 0.1
        if hold:
            assert event.relative_speed >= -4.0 - 5.0 * cfg.env.dt - 1e-6
        else:
            assert event.relative_speed < -4.0 - 3.0
    finally:
        adapter.close()


def test_cut_in_events_reproduce_per_seed_and_every_ego_meets_the_same_ones():
    cfg = SHORT_CUT_IN
    first = drive(cfg, 5, ego="constant")
    again = drive(cfg, 5, ego="constant")
    assert first.events == again.events  # bit for bit
    np.testing.assert_array_equal(first.traffic.xy, again.traffic.xy)
    other = drive(cfg, 5, ego="reference")  # an ego that brakes: another arm
    (e1,), (e2,) = first.events, other.events
    assert e1.scheduled == e2.scheduled and e1.completed and e2.completed
    rlo = cfg.relative_speed_range[0]
    assert e1.gap == pytest.approx(e2.gap, abs=abs(rlo) * cfg.env.dt + 0.1)
    # the relative speed is the scripted one up to the ego's own acceleration over a step
    assert e1.relative_speed == pytest.approx(e2.relative_speed, abs=5.0 * cfg.env.dt + 0.1)


def test_braking_lead_brakes_to_its_final_speed_and_the_cut_out_reveals_a_stopped_car():
    base = get_scenario("braking_lead")
    # the cut-out's set-up (at 9 s) comes after the braking lead has slowed down
    cfg = replace(base, env=EnvConfig(duration=15.0), brake_times=(4.0,), cut_out_times=(13.0,))
    res = drive(cfg, 2, ego="reference")
    kinds = [e.kind for e in res.events if e.scripted]
    assert kinds == ["brake", "cut_out"]
    brake, cut = (e for e in res.events if e.scripted)
    assert brake.time == pytest.approx(4.0)
    # escorted at the ego's speed or faster (its speed floor): never closer than drawn,
    # never slower than the ego by more than a step of the ego's acceleration (at most
    # the adapter's 5 m/s^2)
    assert brake.gap >= cfg.gap_range[0] - 0.1
    assert brake.relative_speed >= -5.0 * cfg.env.dt - 1e-6
    glued = drive(replace(cfg, escort_speed_floor=False), 2, ego="reference")
    gbrake = next(e for e in glued.events if e.scripted)
    assert cfg.gap_range[0] - 0.1 <= gbrake.gap <= cfg.gap_range[1] + 0.1
    assert abs(gbrake.relative_speed) <= 5.0 * cfg.env.dt + 1e-6
    assert cfg.decel_range[0] <= brake.decel <= cfg.decel_range[1]
    assert cut.time == pytest.approx(13.0)
    assert cut.gap >= cfg.min_reveal_gap - 1e-9
    ego_speed = res.traffic.ego[np.argmin(np.abs(res.traffic.time - 13.0)), 3]
    assert cut.relative_speed == pytest.approx(-ego_speed, abs=1.0)  # a stopped car
    # the braking lead really slowed to the final speed at about the drawn rate
    adapter, env, script = run(cfg, 2, int(4.0 / cfg.env.dt) + 1)
    try:
        lead = script.actors[0]
        v0 = lead.speed
        decel = float(script.decels[0])
        n = int(np.ceil((v0 - cfg.final_speed) / decel / cfg.env.dt)) + 1
        speeds = []
        for _ in range(n + 2):
            step(adapter, env, script, reference=True)  # an ego that brakes behind it
            speeds.append(lead.speed)
        assert not env.vehicle.crashed
        assert speeds[0] == pytest.approx(v0 - decel * cfg.env.dt, abs=1e-6)
        assert speeds[-1] == pytest.approx(cfg.final_speed, abs=1e-6)
        assert min(speeds) >= cfg.final_speed - 1e-6
    finally:
        adapter.close()


def test_aggressive_traffic_is_impolite_and_fast_cars_come_from_behind():
    base = get_scenario("aggressive")
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=5.0), fast_times=(1.0,),
                  overtakes=replace(base.overtakes, times=()))
    adapter, env, script = run(cfg, 1, 8)
    try:
        others = [v for v in env.road.vehicles if v is not env.vehicle]
        assert all(v.POLITENESS == 0.0 and v.LANE_CHANGE_MAX_BRAKING_IMPOSED == 7.0
                   for v in others if hasattr(v, "POLITENESS"))
        (event,) = [e for e in script.events if e.scripted]
        assert event.kind == "fast_from_behind"
        assert cfg.fast_gap_range[0] - 0.1 <= event.gap <= cfg.fast_gap_range[1] + 0.1
        lo, hi = cfg.fast_relative_speed_range
        assert lo - 0.1 <= event.relative_speed <= hi + 0.1
        assert env.road.network.lanes_list()[0].speed_limit == cfg.speed_limit
    finally:
        adapter.close()


def test_aggressive_overtaking_cut_in_passes_the_ego_and_enters_its_lane_ahead():
    base = get_scenario("aggressive")
    cfg = replace(base, env=EnvConfig(vehicles=5, duration=10.0), fast_times=(),
                  overtakes=replace(base.overtakes, times=(6.5,)))
    o = cfg.overtakes
    adapter, env, script = run(cfg, 3, int((6.5 + o.max_cross_s) / cfg.env.dt))
    try:
        (event,) = script.events
        assert event.kind == "cut_in" and event.scripted and event.completed
        slack = o.relative_speed_range[1] * cfg.env.dt + 0.1
        assert o.gap_range[0] - slack <= event.gap <= o.gap_range[1] + slack
        assert o.relative_speed_range[0] - 0.1 <= event.relative_speed \
            <= o.relative_speed_range[1] + 0.1
        (actor,) = script.actors + script.retired
        assert lane_of(actor) == lane_of(env.vehicle)
        # it appeared behind the ego: gap at the start g - dv (setup + cross delay) < 0
        g, dv = script.gaps[0], script.rel_speeds[0]
        assert g - dv * (o.setup_s + o.cross_delay_s) < 0
    finally:
        adapter.close()


def test_dense_scene_has_its_vehicles():
    cfg = replace(get_scenario("dense"), env=replace(get_scenario("dense").env, duration=1.0))
    adapter, env, script = run(cfg, 0, 1)
    try:
        assert len(env.road.vehicles) + len(script.removed) == 51
        assert len(script.removed) <= 3 and len(env.road.network.lanes_list()) == 4
    finally:
        adapter.close()


def _nearest_ahead(env):
    ego = env.vehicle
    gaps = [bumper_gap(ego, v) for v in env.road.vehicles
            if v is not ego and lane_of(v) == lane_of(ego) and v.position[0] > ego.position[0]]
    return min(gaps, default=float("inf"))


def test_dense_starts_the_ego_with_its_lane_clear_for_its_headway():
    # highway-env's dense placement puts a car a few metres ahead of the ego on some seeds
    # (seeds 11, 13 and 16 crashed every planner within 1.2 s); the scenario clears the
    # ego's lane for start_headway_s of its speed, and only there
    dense = get_scenario("dense")
    short = replace(dense.env, duration=1.0)
    raw, cleared = [], []
    for seed in (11, 13, 16):
        for cfg, out in ((replace(dense, env=short, start_headway_s=0.0), raw),
                         (replace(dense, env=short), cleared)):
            adapter, env, script = run(cfg, seed, 0)
            try:
                out.append(_nearest_ahead(env))
                if out is cleared:
                    assert all(lane_of(v) == lane_of(env.vehicle) for v in script.removed)
            finally:
                adapter.close()
    assert max(raw) < 10.0  # the hazard is real
    assert min(cleared) >= 1.0 * 25.0  # 1 s at the ego's 25 m/s
    with pytest.raises(ValueError, match="start_headway_s"):
        replace(dense, start_headway_s=-1.0)


def test_observed_cut_ins_are_logged_and_the_ego_target_speed_lets_mobil_see_the_ego():
    from highway_env.vehicle.behavior import IDMVehicle

    cfg = replace(get_scenario("dense"), env=EnvConfig(vehicles=0, duration=5.0))
    adapter, env, script = run(cfg, 0, 0)
    try:
        ego = env.vehicle
        lane = lane_of(ego)
        side = lane + 1 if lane + 1 < len(env.road.network.lanes_list()) else lane - 1
        x = ego.position[0] + ego.LENGTH + 12.0
        v = spawn(env.road, side, x, ego.speed, None, 0.0)
        v.target_lane_index = lane_index(env.road, lane)
        script._remember_lanes(env)
        for _ in range(15):
            step(adapter, env, script)
        (event,) = script.events
        assert event.kind == "cut_in" and not event.scripted
        assert 0.0 <= event.gap <= 30.0 and event.gap == pytest.approx(bumper_gap(ego, v),
                                                                        abs=1.0)
        # MOBIL rates the ego as a follower through IDM: with the scenario's target speed
        # an IDM braking (tens of m/s^2 at a 12 m gap, 25 m/s); without one (the planner's
        # ego has none) about -3 (25 / 0.01)^4 m/s^2, which vetoes every lane change in
        # front of the ego
        idm = IDMVehicle(env.road, v.position.copy(), speed=v.speed)
        assert idm.acceleration(ego_vehicle=ego, front_vehicle=v) > -100.0
        del ego.target_speed
        assert idm.acceleration(ego_vehicle=ego, front_vehicle=v) < -1e6
    finally:
        adapter.close()


def test_cruise_leaves_the_ego_as_it_was():
    adapter, env, script = run(get_scenario("cruise"), 0, 2)
    try:
        assert not hasattr(env.vehicle, "target_speed")
        assert type(script) is EventScript
    finally:
        adapter.close()


def test_a_script_drives_one_episode_only():
    adapter, env, script = run(SHORT_CUT_IN, 0, 0)
    try:
        with pytest.raises(RuntimeError, match="one episode"):
            script.reset(env)
    finally:
        adapter.close()


def test_survey_counts_events_and_the_crashes_they_cause():
    from sim_harness.scenarios.survey import survey

    # the constant-speed ego never brakes: it runs into the first cut-in (2-6 m/s slower,
    # 10-20 m ahead) within 5 s and meets no later event
    out = survey(["cut_in"], [0], ego="constant")["cut_in"]
    assert out["crashes"] == 1 and out["scripted_event_crashes"] == 1
    assert out["kinds"]["cut_in"]["events"] == 1


def test_recorded_traffic_is_consistent_with_the_road():
    res = drive(SHORT_CUT_IN, 1, ego="constant")
    tr = res.traffic
    s, n = tr.present.shape
    assert tr.xy.shape == (s, n, 2) and tr.time.shape == (s,) and tr.ego.shape == (s, 4)
    assert np.allclose(np.diff(tr.time), tr.dt)
    p = tr.present
    assert np.all(np.isfinite(tr.xy[p])) and np.all(np.isnan(tr.xy[~p]))
    nearest = np.argmin(np.abs(tr.xy[..., 1][..., None] - tr.lanes_y), axis=-1)
    assert np.array_equal(tr.lane[p], nearest[p])  # highway-env's lane = nearest centre
    # the constant ego holds its speed and lane until it crashes
    assert np.allclose(tr.ego[:, 3], tr.ego[0, 3]) and np.allclose(tr.ego[:, 1], tr.ego[0, 1])


def test_a_later_spawn_never_clears_an_actor_whose_event_is_pending():
    # two cut-ins one second apart: the second is set up while the first is 11-25 m
    # ahead of the ego, where the second clears room; the first must still happen
    cfg = replace(SHORT_CUT_IN, env=EnvConfig(duration=8.0), times=(3.2, 4.2))
    for seed in range(3):
        res = drive(cfg, seed, ego="reference")
        cuts = [e for e in res.events if e.kind == "cut_in" and e.scripted]
        assert [e.scheduled for e in cuts] == [3.2, 4.2]
        assert all(e.completed for e in cuts)


@pytest.mark.parametrize("floor", [None, 25.0])
def test_an_escort_with_a_speed_floor_lets_a_braking_ego_fall_back(floor):
    cfg, adapter, env = empty_road(6.0)
    try:
        ego = env.vehicle
        ego.speed = 25.0
        x = ego.position[0] + ego.LENGTH + 20.0
        v = spawn(env.road, lane_of(ego), x, ego.speed, ego, 0.0)
        v.escort(lambda t: 20.0, 0.0, speed_floor=floor)
        gaps, speeds = [], []
        for _ in range(10):  # 2 s braking at 4 m/s^2: the ego ends near 17 m/s
            adapter.step(np.array([-4.0, 0.0]))
            gaps.append(bumper_gap(ego, v))
            speeds.append(v.speed)
        assert ego.speed < 19.0
        if floor is None:  # glued: the drawn gap and the ego's speed, whatever it does
            np.testing.assert_allclose(gaps, 20.0, atol=0.05)
            assert speeds[-1] == pytest.approx(ego.speed, abs=1.0)
        else:  # the lead drives on at its floor and the gap opens by the speed lost
            assert min(speeds) >= floor - 1e-9
            assert gaps[-1] > 20.0 + 0.5 * (25.0 - ego.speed) * 2.0 - 1.0
            assert np.all(np.diff(gaps) > 0)
        # an ego back above the floor closes up to the drawn gap, never nearer than one
        # simulation step of closing speed
        for _ in range(40):
            adapter.step(np.array([5.0, 0.0]))
            gaps.append(bumper_gap(ego, v))
        closing = ego.speed - (25.0 if floor else ego.speed)
        assert min(gaps) >= 20.0 - closing / cfg.env.simulation_frequency - 0.05
        assert gaps[-1] == pytest.approx(20.0, abs=0.05)
    finally:
        adapter.close()


def test_an_escort_rejects_a_bad_speed_floor():
    cfg, adapter, env = empty_road(2.0)
    try:
        v = spawn(env.road, lane_of(env.vehicle), env.vehicle.position[0] + 30.0, 20.0,
                  env.vehicle, 0.0)
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match="speed_floor"):
                v.escort(lambda t: 20.0, 0.0, speed_floor=bad)
    finally:
        adapter.close()


def test_traffic_never_reverses_behind_a_stopped_car():
    # highway-env's IDM keeps braking through zero when it stands too close behind a
    # stopped car (a 1 m bumper gap) and reverses, at up to 2.3 m/s within 1 s
    # (Vehicle.MIN_SPEED is -40 m/s); the adapter stops it at 0
    from highway_env.vehicle.behavior import IDMVehicle
    cfg, adapter, env = empty_road(6.0)
    try:
        ego = env.vehicle
        lane = lane_of(ego)
        x0 = ego.position[0] + 60.0
        stopped = spawn(env.road, lane, x0, 0.0, None, 0.0)
        stopped.brake(0.0, 0.0)
        li = lane_index(env.road, lane)
        car = IDMVehicle(env.road, env.road.network.get_lane(li).position(x0 - 6.0, 0.0),
                         heading=0.0, speed=0.0)
        car.lane_index = car.target_lane_index = li
        env.road.vehicles.append(car)
        assert env.road.neighbour_vehicles(car)[0] is stopped  # IDM sees it
        ego.speed = 0.0
        start = car.position[0]
        for _ in range(15):  # 3 s
            adapter.step(np.array([0.0, 0.0]))
            assert car.speed == 0.0
            assert car.position[0] > start - 0.1  # at most one policy step of braking
    finally:
        adapter.close()


@pytest.mark.parametrize("enter", [False, True])
def test_an_escort_behind_yields_when_the_ego_enters_its_lane(enter):
    # an overtaking actor escorted from 25 m behind at +7 m/s in the next lane; an ego that
    # moves into that lane ahead of it becomes its leader: the actor yields to IDM
    # (a kinematic escort would drive into the ego from behind), else it passes
    cfg, adapter, env = empty_road(8.0)
    try:
        ego = env.vehicle
        ego.speed = 25.0
        other = lane_of(ego) + (1 if lane_of(ego) == 0 else -1)
        x = ego.position[0] - ego.LENGTH - 25.0
        v = spawn(env.road, other, x, ego.speed + 7.0, ego, 0.0)
        v.escort(lambda t: -25.0 + 7.0 * t, 7.0, speed_floor=ego.speed + 7.0)
        adapter.step(np.array([0.0, 0.0]))
        if enter:
            lane = env.road.network.get_lane(lane_index(env.road, other))
            ego.position = lane.position(lane.local_coordinates(ego.position)[0], 0.0)
            ego.heading = lane.heading_at(0.0)
            ego.on_state_update()
        gaps = []
        for _ in range(25):  # 5 s: the reference passes the ego after 3.6 s
            adapter.step(np.array([0.0, 0.0]))
            gaps.append(v.position[0] - ego.position[0])
        assert not ego.crashed
        assert v.yielded is enter
        if enter:  # IDM behind its leader: it falls back to its own gap, never into it
            assert v.mode == "idm"
            assert max(gaps) < -ego.LENGTH
            assert v.speed < ego.speed + 1.0
        else:  # escorted past the ego along its reference
            assert v.mode == "escort"
            assert gaps[-1] > 0.0
    finally:
        adapter.close()

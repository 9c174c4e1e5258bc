"""Scenarios in the closed loop: event scripts, fixed exposure, conflict columns, report."""

import argparse
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from sim_harness.cli import _base_config, add_arguments
from sim_harness.config import SCENARIO_NAMES, SimConfig, default_config
from sim_harness.conflict_log import ConflictLog, ego_accelerations
from sim_harness.env_adapter import Scene
from sim_harness.episode import event_collisions
from sim_harness.report import conflict_plot, markdown, summarize
from sim_harness.scenarios import SCENARIOS, Event, get_scenario
from sim_harness.sweep import run_sweep, write_outputs
from uncertain_objects.cli import CommandError

DT = 0.2
LANES = np.array([3.5, 0.0, -3.5])


def _scene(t, ego_x, ego_v, others=(), ego_y=0.0):
    """A hand-built scene; ``others`` are (id, x, y, vx) of 5 x 2 m cars heading +x."""
    n = len(others)
    a = np.array(others, dtype=np.float64).reshape(n, 4)
    return Scene(time=t, ids=a[:, 0].astype(np.int64), xy=a[:, 1:3].copy(), yaw=np.zeros(n),
                 length=np.full(n, 5.0), width=np.full(n, 2.0),
                 velocity=np.column_stack([a[:, 3], np.zeros(n)]),
                 ego=np.array([ego_x, ego_y, 0.0, ego_v]), ego_length=5.0, ego_width=2.0,
                 lanes_y=LANES, lane_width=3.5, crashed=False)


def _candidates(speeds, k, y=0.0):
    """(C, K + 1, 4) straight candidates from x = 0 at constant speeds."""
    t = DT * np.arange(k + 1)
    return np.stack([np.column_stack([v * t, np.full_like(t, y), np.zeros_like(t),
                                      np.full_like(t, v)]) for v in speeds])


def _log_with(others_at, steps=9, k=4, speeds=(0.0, 10.0), blocked=(True, False), chosen=0):
    """A log of ``steps`` scenes of a stopped ego, other vehicles from ``others_at(t)``,
    and one plan at step 0 over ``k`` policy steps (check_every 2)."""
    log = ConflictLog(DT, check_every=2)
    for s in range(steps):
        log.observe(_scene(s * DT, 0.0, 0.0, others_at(s * DT)))
        if s == 0:
            conflicts = np.repeat(np.asarray(blocked)[:, None], k // 2, axis=1)
            log.observe_plan(_candidates(speeds, k), conflicts, chosen)
    return log


def test_missed_conflict_and_false_alarm_by_hand():
    # A car stopped 10 m ahead (its rear at 7.5 m): the 10 m/s candidate's front passes
    # 7.5 m at 0.6 s (8.5 m), within the 0.8 s horizon; the stopped candidate never moves.
    log = _log_with(lambda t: [(1, 10.0, 0.0, 0.0)], chosen=0)
    row = log.row(5.0, 2.0)
    # hulls: stopped blocked (truth free: a false alarm), moving free (truth collides: missed)
    assert (row["conflict_pairs"], row["missed_conflicts"], row["false_alarms"]) == (2, 1, 1)
    assert row["missed_conflict_rate"] == 0.5 and row["false_alarm_rate"] == 0.5
    assert row["regret"] == 0.0  # the driven stopped candidate is the only truth-safe one
    # Driving the colliding candidate out-progresses the safe one: negative regret, 8 m.
    assert _log_with(lambda t: [(1, 10.0, 0.0, 0.0)], chosen=1).row(5.0, 2.0)["regret"] \
        == pytest.approx(-8.0)


def test_touching_counts_as_a_conflict_and_a_hair_apart_does_not():
    # The 10 m/s candidate's front reaches 0.5 * 5 + 10 * 0.8 = 10.5 m at the horizon's end.
    for rear, expected in ((10.5, 1), (10.5 + 1e-6, 0)):
        log = _log_with(lambda t, r=rear: [(1, r + 2.5, 0.0, 0.0)], blocked=(False, False))
        assert log.row(5.0, 2.0)["missed_conflicts"] == expected


def test_followers_in_the_ego_band_are_not_the_egos_to_avoid():
    # A car 12 m behind at 25 m/s runs into the stopped candidate by 0.4 s: starting in
    # the ego's lane it is left out (as the planner leaves it out); starting in the next
    # lane and cutting over into the ego's, it is counted.
    behind = _log_with(lambda t: [(1, -12.0 + 25.0 * t, 0.0, 25.0)], blocked=(False, False))
    assert behind.row(5.0, 2.0)["missed_conflicts"] == 0
    cutting = _log_with(lambda t: [(1, -12.0 + 25.0 * t, 3.5 - min(t, 0.4) * 8.75, 25.0)],
                        blocked=(False, False))
    assert cutting.row(5.0, 2.0)["missed_conflicts"] >= 1


def test_horizon_cut_by_the_episode_end_is_scored_over_the_recorded_intervals():
    # A plan at step 0 of K = 4 steps with only 3 recorded steps after it: one check
    # interval (2 steps) is scored, the hull verdict over that interval only.
    log = ConflictLog(DT, check_every=2)
    for s in range(4):
        log.observe(_scene(s * DT, 0.0, 0.0, [(1, 30.0, 0.0, 0.0)]))
        if s == 0:
            conflicts = np.array([[False, True], [True, False]])  # (C=2, J=2)
            log.observe_plan(_candidates((0.0, 10.0), 4), conflicts, 0)
    rec, hull, truth = log.verdicts(5.0, 2.0)[0]
    assert hull.tolist() == [False, True] and not truth.any()
    # A plan at the last step has no recorded future: not scored at all.
    log.observe_plan(_candidates((0.0,), 4), np.zeros((1, 2), dtype=bool), 0)
    assert len(log.verdicts(5.0, 2.0)) == 1
    # A fault fallback (no candidates checked) is not recorded.
    log.observe_plan(np.zeros((0, 5, 4)), None, -1)
    assert len(log.plans) == 2


def test_no_plan_gives_nan_rates_and_zero_pairs():
    log = ConflictLog(DT, check_every=2)
    for s in range(5):
        log.observe(_scene(s * DT, 2.0 * s * DT, 2.0))
    row = log.row(5.0, 2.0)
    assert row["conflict_pairs"] == 0 and math.isnan(row["missed_conflict_rate"])
    assert math.isnan(row["regret"]) and row["max_abs_jerk"] == 0.0
    assert row["ttc_below_0_95s_share"] == 0.0 and row["comfort_violation_share"] == 0.0
    with pytest.raises(ValueError, match="dt > 0"):
        ConflictLog(0.0, 2)


def test_ego_accelerations_on_a_circle_and_a_speed_ramp():
    # Speed ramp at 2 m/s^2: longitudinal 2, lateral 0.
    t = DT * np.arange(6)
    ego = np.column_stack([np.zeros(6), np.zeros(6), np.zeros(6), 10.0 + 2.0 * t])
    lon, lat = ego_accelerations(ego, DT)
    np.testing.assert_allclose(lon, 2.0, atol=1e-12)
    np.testing.assert_allclose(lat, 0.0, atol=1e-12)
    # A circle of radius 50 m at 10 m/s, heading wrapping past pi: lateral v^2 / r = 2.
    yaw = np.angle(np.exp(1j * (np.pi - 0.1 + 0.2 * np.arange(40) * DT)))
    ego = np.column_stack([np.zeros(40), np.zeros(40), yaw, np.full(40, 10.0)])
    lon, lat = ego_accelerations(ego, DT)
    np.testing.assert_allclose(lat, 2.0, rtol=1e-9)
    np.testing.assert_allclose(lon, 0.0, atol=1e-12)


def test_event_collisions_count_scripted_events_within_the_window():
    ev = [Event("cut_in", 5.0, 5.0, 12.0, -3.0), Event("brake", 8.0, 8.0, 25.0, 0.0),
          Event("cut_in", 9.0, float("nan"), 10.0, -1.0, scripted=False)]
    assert event_collisions(ev, float("nan")) == 0
    assert event_collisions(ev, 10.0) == 2  # both scripted events within 5 s; not the observed
    assert event_collisions(ev, 13.0) == 1  # 8 s after the cut-in, 5 s after the brake
    assert event_collisions(ev, 13.0 + 1e-6) == 0
    assert event_collisions(ev, 4.0) == 0  # a crash before an event is not its collision


def _args(*argv):
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def test_cli_scene_defaults_to_the_scenarios_and_options_override():
    dense = _base_config(_args("--scenario", "dense"), "dense")
    own = get_scenario("dense").env
    assert (dense.env.lanes, dense.env.vehicles, dense.env.density) == \
        (own.lanes, own.vehicles, own.density) and dense.scenario == "dense"
    given = _base_config(_args("--lanes", "2", "--duration", "7"), "dense")
    assert given.env.lanes == 2 and given.env.duration == 7.0 and given.env.vehicles == 50
    cruise = _base_config(_args(), "cruise")
    assert cruise.env == default_config().env  # today's scene, unchanged
    with pytest.raises(CommandError, match="scenario must be one of"):
        _base_config(_args(), "merge")
    with pytest.raises(ValueError, match="scenario must be one of"):
        SimConfig(scenario="merge")
    assert SCENARIO_NAMES == tuple(SCENARIOS)  # the config knows every scenario
    # the horizon calibration's traffic: each setting's own unless named
    assert dense.calibration_scenario is None and dense.calibrated_on == "dense"
    nominal = _base_config(_args("--calibration-scenario", "cruise"), "cut_in")
    assert nominal.calibrated_on == "cruise" and nominal.scenario == "cut_in"
    with pytest.raises(CommandError, match="calibration_scenario must be one of"):
        _base_config(_args("--calibration-scenario", "merge"), "cut_in")
    # contingency checks: a commit time on the policy step, at least one replanning
    assert cruise.planner.contingency_s is None
    assert _base_config(_args("--contingency", "0.8"), "cruise").planner.contingency_s == 0.8
    for bad in ("0.2", "0.5", "4"):
        with pytest.raises(CommandError, match="contingency_s"):
            _base_config(_args("--contingency", bad), "cruise")
    # the lane value and the forecast's error model reach the planner and the tracker
    assert cruise.planner.lane_value_s == 0.0 and cruise.tracker.forecast_model == "mixture"
    given = _base_config(_args("--lane-value", "3", "--forecast-model", "lane_keep"), "cruise")
    assert given.planner.lane_value_s == 3.0 and given.tracker.forecast_model == "lane_keep"
    # leads that brake: with contingency checks only
    assert cruise.planner.lead_brake is None
    rss = _base_config(_args("--contingency", "0.8", "--lead-brake", "8"), "cruise")
    assert rss.planner.lead_brake == 8.0
    with pytest.raises(CommandError, match="lead_brake needs contingency"):
        _base_config(_args("--lead-brake", "8"), "cruise")
    # the fallbacks' deceleration: at most --brake-max
    assert cruise.planner.fallback_brake is None
    rb = _base_config(_args("--brake-max", "8", "--fallback-brake", "6"), "cruise")
    assert rb.planner.fallback_brake == 6.0 and rb.planner.brake_max == 8.0
    with pytest.raises(CommandError, match="fallback_brake"):
        _base_config(_args("--fallback-brake", "6"), "cruise")  # over the default 5
    # the standstill gap and the speed it fades out at
    assert cruise.planner.standstill_gap == 0.0
    assert cruise.planner.standstill_gap_speed == float("inf")
    sg = _base_config(_args("--standstill-gap", "4", "--standstill-gap-speed", "5"), "cruise")
    assert (sg.planner.standstill_gap, sg.planner.standstill_gap_speed) == (4.0, 5.0)


def _row(scenario, hull, seed, distance, pairs, missed, alarms, events=0, hits=0,
         collided=0):
    return {"scenario": scenario, "perception": "oracle" if hull == "oracle" else "noise",
            "hull": hull, "p": float("nan"), "miscalibration": 1.0, "seed": seed,
            "collided": collided, "distance_m": distance, "mean_speed": 1.0, "min_gap_m": 1.0,
            "min_ttc_s": 1.0, "hard_brake_s": 0.0, "coverage": 1.0, "coverage_horizon": 1.0,
            "hull_area_ratio": 1.0, "blocked_share": 0.0, "emergency_share": 0.0,
            "conflict_pairs": pairs, "missed_conflicts": missed, "false_alarms": alarms,
            "events": events, "event_collisions": hits, "regret": 1.0,
            "ttc_below_0_95s_share": 0.0, "max_abs_jerk": 2.0,
            "comfort_violation_share": 0.1}


def test_summary_pools_pairs_and_keys_progress_by_scenario(tmp_path):
    rows = [_row("cut_in", "median", 0, 100.0, 10, 1, 2, events=3, hits=1, collided=1),
            _row("cut_in", "median", 1, 100.0, 30, 0, 3, events=3),
            _row("cut_in", "oracle", 0, 200.0, 10, 0, 1),
            _row("cut_in", "oracle", 1, 200.0, 10, 0, 1),
            _row("braking_lead", "median", 0, 100.0, 0, 0, 0),
            _row("braking_lead", "oracle", 0, 100.0, 5, 0, 0)]
    s = {e["setting"]: e for e in summarize(rows)["settings"]}
    med = s["cut_in/noise/median/p=-/m=1"]
    # pooled over pairs (1 / 40), not the mean of the episodes' rates (0.05)
    assert med["missed_conflict_rate"] == pytest.approx(1 / 40)
    assert med["false_alarm_rate"] == pytest.approx(5 / 40)
    lo, hi = med["missed_conflict_ci95"]
    assert 0 < lo < 1 / 40 < hi < 0.2
    # over episodes: rates 0.1 and 0 on 10 and 30 pairs; residuals (1 - 10/40, -30/40),
    # se = sqrt(2 * (0.75^2 + 0.75^2)) / 40, t(0.975, 1) = 12.706: clipped at 0
    elo, ehi = med["missed_conflict_ci95_episodes"]
    half = 12.706204736174707 * np.sqrt(2 * 2 * 0.75 ** 2) / 40
    assert (elo, ehi) == pytest.approx((0.0, 1 / 40 + half))
    assert s["cut_in/oracle/oracle/p=-/m=1"]["missed_conflict_ci95_episodes"] == [0.0, 0.0]
    assert s["braking_lead/noise/median/p=-/m=1"]["false_alarm_ci95_episodes"] == [None, None]
    assert s["braking_lead/oracle/oracle/p=-/m=1"]["false_alarm_ci95_episodes"] == [None, None]
    assert med["events"] == 6 and med["event_collisions"] == 1
    assert med["collisions_per_km"] == pytest.approx(1 / 0.2)
    assert med["progress_vs_oracle"] == pytest.approx(0.5)  # the cut_in oracle's 400 m
    assert s["braking_lead/noise/median/p=-/m=1"]["progress_vs_oracle"] == pytest.approx(1.0)
    assert s["braking_lead/noise/median/p=-/m=1"]["missed_conflict_rate"] is None
    summary = summarize(rows)
    text = markdown(summary)
    assert "missed-conflict rate" in text and "false-alarm rate" in text
    assert "conflicts.png" in text
    assert conflict_plot(summary, tmp_path / "c.png") and (tmp_path / "c.png").stat().st_size
    # no misses and all false alarms: interval ends at the estimate, still drawn
    # (Wilson's lower bound at 0 of 3 or 7 rounds to 5.6e-17, above the estimate)
    edge = summarize([_row("cut_in", h, 0, 100.0, n, 0, n)
                      for h, n in (("joint", 3), ("paper", 7), ("sampled", 1))])
    assert conflict_plot(edge, tmp_path / "edge.png")


@pytest.mark.slow
def test_arms_meet_the_same_events_and_the_row_has_the_conflict_columns(tmp_path):
    sc = get_scenario("braking_lead")
    base = replace(default_config(), scenario="braking_lead",
                   env=replace(sc.env, duration=7.0, vehicles=8))
    settings = [replace(base, planner=replace(base.planner, hull=h)) for h in ("median", "joint")]
    journal, events = tmp_path / "journal.jsonl", []
    rows, _ = run_sweep(settings, [2], progress=False, journal=journal, events=events)
    # fixed exposure: both arms meet the one scripted brake (at 6 s) with the same
    # drawn deceleration; the gap achieved depends on how each ego drove up to it
    scripted = [(e["hull"], e["kind"], e["scheduled"], e["decel"]) for e in events
                if e["scripted"]]
    assert [x[1:] for x in scripted if x[0] == "median"] == \
        [x[1:] for x in scripted if x[0] == "joint"] and len(scripted) == 2
    assert all(e["scenario"] == "braking_lead" and e["seed"] == 2 for e in events)
    for row in rows:
        assert row["scenario"] == "braking_lead" and row["events"] == 1
        assert row["conflict_pairs"] > 0
        assert row["missed_conflicts"] + row["false_alarms"] <= row["conflict_pairs"]
        assert 0 <= row["comfort_violation_share"] <= 1 and row["max_abs_jerk"] >= 0
        assert 0 <= row["ttc_below_0_95s_share"] <= 1
        assert row["collisions_per_km"] == 1000 * row["collided"] / row["distance_m"]
    again: list = []  # resumed from the journal: nothing runs, the same events come back
    run_sweep(settings, [2], progress=False, journal=journal, events=again)
    assert json.dumps(again) == json.dumps(events)
    write_outputs(tmp_path / "out", rows, [], report=False, events=events)
    assert (tmp_path / "out" / "events.csv").read_text().splitlines()[0].startswith(
        "scenario,perception,hull,")


def test_delay_line_returns_the_scene_latency_ago():
    from sim_harness.latency import DelayLine

    def scene(t):  # car 1 at 20 m/s from x = 30; car 2 appears at 0.4 s at 15 m/s
        cars = [(1, 30.0 + 20.0 * t, 0.0, 20.0)]
        if t >= 0.4 - 1e-9:
            cars.append((2, 50.0 + 15.0 * (t - 0.4), 3.5, 15.0))
        return _scene(t, 25.0 * t, 25.0, cars)

    for latency in (0.1, 0.2, 0.3):
        line = DelayLine(latency)
        for s in range(6):
            t = s * DT
            seen = line(scene(t))
            assert seen.time == pytest.approx(t - latency)
            # linear motion: interpolated or moved back, the position latency ago exactly
            np.testing.assert_allclose(seen.xy[0], [30.0 + 20.0 * (t - latency), 0.0])
            assert seen.ego[0] == pytest.approx(25.0 * (t - latency))
            # a newcomer is seen once it was there latency ago (and both scenes around)
            lag = t - latency
            assert len(seen) == 1 + (lag >= 0.4 - 1e-9)
            if len(seen) == 2:
                np.testing.assert_allclose(seen.xy[1, 0], 50.0 + 15.0 * (lag - 0.4))
    now = scene(0.2)
    assert DelayLine(0.0)(now) is now
    with pytest.raises(ValueError, match="latency_s"):
        DelayLine(1.0)
    with pytest.raises(ValueError, match="latency_s"):
        SimConfig(latency_s=-0.1)


def test_comparisons_test_median_boxes_and_pick_the_quiet_method_near_the_oracle():
    """Fisher p by hand (scipy's hypergeometric tail), and the lowest false-alarm rate
    among methods within one point of the oracle's missed-conflict rate."""
    from scipy.stats import hypergeom

    from sim_harness.report import comparison_markdown, comparisons

    rows = [_row("braking_lead", "median", 0, 100.0, 100, 5, 10, events=20, hits=6,
                 collided=1),
            _row("braking_lead", "joint", 0, 60.0, 100, 3, 40, events=20, hits=0),
            _row("braking_lead", "calibrated", 0, 80.0, 100, 2, 30, events=20, hits=1),
            _row("braking_lead", "oracle", 0, 100.0, 100, 3, 20)]
    for r in rows[1:3]:
        r["p"] = 0.95
    (c,) = comparisons(summarize(rows))
    by = {t["setting"].split("/")[2]: t for t in c["tests"]}
    assert set(by) == {"joint", "calibrated"}
    # one-sided: P(X >= 6) for X the median arm's hits among 6 + 1 with 20 of 40 events
    want = hypergeom.sf(5, 40, 7, 20)
    assert by["calibrated"]["p_median_more"] == pytest.approx(want, rel=1e-9)
    assert by["joint"]["p_median_more"] < by["calibrated"]["p_median_more"]
    assert by["calibrated"]["progress_vs_oracle"] == pytest.approx(0.8)
    # missed rates 0.05, 0.03, 0.02 against the oracle's 0.03: joint and calibrated are
    # at most one point above it, calibrated has the fewer false alarms
    best = c["lowest_false_alarm"]
    assert best["setting"].split("/")[2] == "calibrated"
    assert sorted(x.split("/")[2] for x in best["candidates"]) == ["calibrated", "joint"]
    # missing far fewer conflicts than the oracle is on the safe side: still a candidate
    # (an oracle at 0.05 leaves joint 2 and calibrated 3 points below it)
    rows[3]["missed_conflicts"] = 5
    best = comparisons(summarize(rows))[0]["lowest_false_alarm"]
    assert sorted(x.split("/")[2] for x in best["candidates"]) == ["calibrated", "joint",
                                                                   "median"]
    assert best["setting"].split("/")[2] == "median"  # 10 false alarms of 100
    rows[3]["missed_conflicts"] = 2  # an oracle at 0.02: median is 3 points above it
    best = comparisons(summarize(rows))[0]["lowest_false_alarm"]
    assert sorted(x.split("/")[2] for x in best["candidates"]) == ["calibrated", "joint"]
    text = "\n".join(comparison_markdown(summarize(rows)))
    assert "## Comparisons" in text and f"{want:.3g}" in text

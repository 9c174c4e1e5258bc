"""Closed-loop episodes: output contract, determinism, faults, backends, the command."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from sim_harness.config import EnvConfig, FaultConfig, default_config
from sim_harness.episode import run_episode
from sim_harness.sweep import build_settings, read_journal, rows_to_csv, run_sweep, write_outputs

CONTRACT = ("perception", "hull", "p", "miscalibration", "seed", "collided", "distance_m",
            "mean_speed", "min_ttc_s", "coverage", "hull_area_ratio", "blocked_share")


def _base(duration=4.0, vehicles=6):
    cfg = default_config()
    return replace(cfg, env=EnvConfig(vehicles=vehicles, duration=duration))


def test_episode_row_and_oracle_coverage():
    cfg = _base()
    row = run_episode(replace(cfg, planner=replace(cfg.planner, hull="joint")), 3).row
    for c in CONTRACT:
        assert c in row
    assert row["hull"] == "joint" and row["seed"] == 3 and row["steps"] == 21
    assert row["distance_m"] > 0 and 0 <= row["coverage"] <= 1
    assert row["hull_area_ratio"] >= 1.0  # a joint hull holds the mean box


def test_same_seed_byte_identical_csv(tmp_path):
    base = _base(duration=3.0, vehicles=5)
    settings = build_settings(base, ["median", "joint"], [0.9], [1.0])
    assert [s.hull_label for s in settings] == ["median", "joint", "oracle", "idm"]
    texts = []
    for k in range(2):
        rows, timings = run_sweep(settings, [0, 1], backend="process", workers=1,
                                  progress=False)
        out = tmp_path / f"run{k}"
        write_outputs(out, rows, timings, report=(k == 0))
        texts.append((out / "episodes.csv").read_bytes())
    assert texts[0] == texts[1]
    header = texts[0].decode().splitlines()[0].split(",")
    assert all(c in header for c in CONTRACT)
    summary = json.loads((tmp_path / "run0" / "summary.json").read_text())
    labels = [s["hull"] for s in summary["settings"]]
    assert labels == ["median", "joint", "oracle", "idm"]
    oracle = summary["settings"][2]
    assert oracle["progress_vs_oracle"] == pytest.approx(1.0)
    for name in ("report.md", "pareto.png"):
        assert (tmp_path / "run0" / name).exists()
    assert "timings" not in texts[0].decode() and (tmp_path / "run0" / "timings.csv").exists()


def test_faults_are_survived_and_counted():
    cfg = replace(_base(duration=6.0), faults=FaultConfig(empty=0.1, nan=0.1, exception=0.1,
                                                           tracker_reset=0.1))
    totals = dict.fromkeys(("empty", "nan", "exception", "tracker_reset"), 0)
    for seed in range(3):
        row = run_episode(cfg, seed).row  # must not raise
        assert row["steps"] == 31
        for k in totals:
            totals[k] += row[f"faults_{k}"]
    assert all(v > 0 for v in totals.values()), totals


def test_faults_log_one_line_each(caplog):
    cfg = replace(_base(duration=3.0), faults=FaultConfig(exception=0.5))
    with caplog.at_level("WARNING", logger="sim_harness.faults"):
        row = run_episode(cfg, 0).row
    lines = [r for r in caplog.records if r.name == "sim_harness.faults"]
    assert len(lines) == row["faults_exception"] > 0
    assert all("\n" not in r.getMessage() and r.exc_info is None for r in lines)


def test_ray_backend_matches_process():
    pytest.importorskip("ray")
    base = _base(duration=2.0, vehicles=4)
    settings = build_settings(base, ["median"], [0.9], [1.0], peers=False)
    a, _ = run_sweep(settings, [0, 1], backend="ray", workers=1, progress=False)
    b, _ = run_sweep(settings, [0, 1], backend="process", workers=1, progress=False)
    assert rows_to_csv(a) == rows_to_csv(b)


def test_sim_command(tmp_path):
    from uncertain_objects.cli import main

    out = tmp_path / "o"
    code = main(["sim", "--episodes", "1", "--hull", "median", "--duration", "2",
                 "--vehicles", "4", "--out", str(out), "--no-progress", "--no-peers"])
    assert code == 0 and (out / "episodes.csv").exists()
    assert main(["sim", "--hull", "median,joint", "--out", str(out)]) == 2  # one setting
    assert main(["sim", "--hull", "calibrated", "--perception", "oracle",
                 "--out", str(out)]) == 2  # calibrated needs uncertain perception


def test_nan_handling_in_summary():
    rows = [{"perception": "noise", "hull": "median", "p": math.nan, "miscalibration": 1.0,
             "seed": 0, "collided": 1, "distance_m": 10.0, "mean_speed": 1.0,
             "min_ttc_s": math.inf, "coverage": math.nan, "coverage_horizon": math.nan,
             "hull_area_ratio": 1.0, "blocked_share": 0.0, "emergency_share": 0.0,
             "hard_brake_s": 0.0, "min_gap_m": 1.0}]
    from sim_harness.report import clopper_pearson, summarize

    s = summarize(rows)["settings"][0]
    assert s["collision_rate"] == 1.0 and s["mean_coverage"] is None
    lo, hi = clopper_pearson(1, 1)
    assert hi == 1.0 and lo == pytest.approx(0.025)  # (alpha / 2) ** (1 / n)
    assert np.isfinite(lo)


def test_progress_is_a_ratio_of_totals():
    from sim_harness.report import progress_ratio

    rows = [{"seed": 0, "distance_m": 10.0}, {"seed": 1, "distance_m": 20.0}]
    est, lo, hi = progress_ratio(rows, {0: 20.0, 1: 20.0})
    assert est == pytest.approx(30.0 / 40.0)  # not the mean ratio 0.75 by coincidence:
    est2, _, _ = progress_ratio(rows, {0: 5.0, 1: 35.0})
    assert est2 == pytest.approx(30.0 / 40.0)  # the mean ratio would be (2 + 4/7) / 2
    assert 0.5 <= lo <= est <= hi <= 1.0  # bootstrap over the two seeds' ratios 0.5, 1


def test_resumed_sweep_runs_only_missing_episodes_and_matches(tmp_path, monkeypatch):
    import sim_harness.sweep as sweep

    base = _base(duration=2.0, vehicles=4)
    settings = build_settings(base, ["median", "joint"], [0.9], [1.0], peers=False)
    full, _ = run_sweep(settings, [0, 1], progress=False)
    journal = tmp_path / "journal.jsonl"
    run_sweep(settings, [0], progress=False, journal=journal)  # "interrupted" after seed 0
    lines = journal.read_text().splitlines()
    assert len(lines) == 2
    journal.write_text("\n".join(lines) + '\n{"key": "cut sh')  # a torn last line
    ran = []
    real = sweep._task
    monkeypatch.setattr(sweep, "_task", lambda t: ran.append((t[0], t[2])) or real(t))
    resumed, _ = run_sweep(settings, [0, 1], progress=False, journal=journal)
    assert sorted(ran) == [(0, 1), (1, 1)]  # seed 0 came from the journal
    assert rows_to_csv(resumed) == rows_to_csv(full)
    assert len(read_journal(journal)) == 4  # the torn line did not swallow a record
    # a changed setting does not reuse another setting's episodes
    other = [replace(settings[0], planner=replace(settings[0].planner, p=0.5))]
    ran.clear()
    run_sweep(other, [0], progress=False, journal=journal)
    assert ran == [(0, 0)]


def test_csv_takes_the_union_of_columns():
    text = rows_to_csv([{"a": 1.5, "b": True}, {"a": 2.0, "c": float("nan")}])
    assert text == "a,b,c\n1.5,1,\n2.0,,nan\n"


def test_report_with_detector_stage_timings(tmp_path):
    base = _base(duration=1.0, vehicles=3)
    settings = build_settings(base, ["median"], [0.9], [1.0])
    rows, timings = run_sweep(settings, [0], progress=False)
    timings[0] = {**timings[0], "scan": 0.5, "gridmap": 0.25, "detector": 1.0}
    write_outputs(tmp_path, rows, timings)
    text = (tmp_path / "report.md").read_text()
    assert "of perceive: scan 0.5 s" in text
    assert (tmp_path / "timings.csv").read_text().splitlines()[0].endswith(
        "scan,gridmap,detector")


@pytest.mark.parametrize("tentative", [False, True])
def test_tentative_checks_replan_when_a_new_track_reaches_two_hits(tentative, monkeypatch):
    # dense seed 16 as highway-env places it: a car 3 m ahead of the ego from the first
    # frame. Plans last replan_every (2) steps; with tentative checks the car's track
    # reaches two hits at step 1 and the planner replans there, one frame early
    import sim_harness.scenarios.traffic as traffic
    from sim_harness.config import TrackerConfig, oracle_peer

    monkeypatch.setattr(traffic.DenseScript, "_on_reset", lambda self, env, now: None)
    base = replace(default_config(), scenario="dense",
                   env=replace(traffic.DenseConfig().env, duration=1.0),
                   tracker=TrackerConfig(tentative_checks=tentative))
    frames = run_episode(oracle_peer(base), 16, record=True).frames
    kept = np.array_equal(frames[1].plan, frames[0].plan[1:])
    assert kept is (not tentative)

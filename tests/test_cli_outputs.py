"""Outputs a person reads without the code: GIF timing, single-run reports, metric
definitions, no empty plots, warnings where a figure means nothing."""

from __future__ import annotations

from dataclasses import replace

import pytest

from sim_harness.report import COLUMN_DEFINITIONS, markdown, summarize, write_report


def _row(hull: str, seed: int, perception: str = "noise", **kw) -> dict:
    row = {"perception": perception, "hull": hull, "p": 0.95, "miscalibration": 1.0,
           "seed": seed, "collided": 0, "distance_m": 400.0 + seed, "min_ttc_s": 5.0,
           "mean_speed": 20.0, "coverage": 0.97, "coverage_horizon": 0.9,
           "hull_area_ratio": 2.5, "blocked_share": 0.1, "emergency_share": 0.0,
           "hard_brake_s": 0.0, "min_gap_m": 12.0}
    row.update(kw)
    return row


def _peer_rows(seeds):
    # the oracle's zero-variance hulls are its true boxes: coverage 0 is no failure
    return ([_row("oracle", s, "oracle", coverage=0.0, coverage_horizon=0.0) for s in seeds]
            + [_row("idm", s, "oracle", coverage=float("nan")) for s in seeds])


def test_single_run_without_peers_reads_as_one(tmp_path):
    summary = summarize([_row("joint", 0)])
    text = markdown(summary)
    assert text.startswith("# Closed-loop run\n")
    assert "sweep" not in text.lower()
    assert "[-, -]" not in text and "progress vs oracle" not in text.split("Columns:")[0]
    assert "not measured: the run has no oracle peer (it ran with --no-peers)" in text
    assert "No Pareto plot" in text and "pareto.png" not in text
    assert "1 episodes on 1 seed." in text and "**Warning:** one episode per setting" in text
    (tmp_path / "pareto.png").write_bytes(b"stale")
    assert write_report(tmp_path, summary) == ["report.md"]
    assert not (tmp_path / "pareto.png").exists()  # no empty plot, no stale one


def test_every_column_is_defined_and_peers_coverage_is_na(tmp_path):
    rows = [_row("joint", s) for s in (0, 1)] + _peer_rows((0, 1))
    summary = summarize(rows)
    text = markdown(summary)
    assert text.startswith("# Closed-loop run\n")  # one setting besides the peers
    header = next(ln for ln in text.splitlines() if ln.startswith("| setting"))
    columns = [c.split("[")[0].strip() for c in header.strip("|").split("|")][1:]
    defined = {name for name, _ in COLUMN_DEFINITIONS}
    for col in columns:
        assert col in defined, col
        assert f"- **{col}**:" in text, col
    assert "blocked share**: share of planning steps" in text
    oracle = next(ln for ln in text.splitlines() if ln.startswith("| oracle/"))
    cells = [c.strip() for c in oracle.strip("|").split("|")]
    assert cells[columns.index("coverage") + 1] == "n/a"
    assert "0.000" not in cells[columns.index("coverage") + 1]
    assert write_report(tmp_path, summary) == ["report.md", "pareto.png"]
    assert "![Pareto plot](pareto.png)" in text
    assert "Warning" not in text  # two episodes a setting: the intervals speak


def test_sweep_is_titled_a_sweep():
    rows = [_row(h, s) for h in ("median", "joint") for s in (0, 1)] + _peer_rows((0, 1))
    assert markdown(summarize(rows)).startswith("# Closed-loop sweep\n")


def test_t_study_with_one_repeat_warns():
    from detector.report.markdown import _convergence

    conv = {"repeats": 1, "n_objects": [3, 3], "T": [1, 2], "score_std": [0.0, 0.0],
            "tv_std": [0.0, 0.0]}
    one = _convergence({"models": {"m": {"display_name": "M", "convergence": conv}}})
    assert any("one run per T" in ln and "0 by construction" in ln for ln in one)
    five = _convergence({"models": {"m": {"display_name": "M",
                                          "convergence": {**conv, "repeats": 5}}}})
    assert not any("Warning" in ln for ln in five)


@pytest.mark.parametrize("fps, ms", [(10, 100), (5, 200), (4, 250), (3, 330), (0.5, 2000)])
def test_gif_frame_delay_from_fps(fps, ms):
    from sim_harness.video import frame_delay_ms

    assert frame_delay_ms(fps) == ms


@pytest.mark.parametrize("fps", [0, -1, 200, float("nan")])
def test_gif_fps_out_of_range_is_refused(fps):
    from sim_harness.video import frame_delay_ms

    with pytest.raises(ValueError, match="fps must lie in"):
        frame_delay_ms(fps)


def test_gif_frames_carry_the_delay_of_fps(tmp_path):
    from PIL import Image

    from sim_harness.config import EnvConfig, default_config
    from sim_harness.video import write_video

    cfg = replace(default_config(), env=EnvConfig(vehicles=4, duration=1.0))
    path = write_video(cfg, 0, tmp_path / "e.gif", fps=4)
    with Image.open(path) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert len(delays) == 6 and delays == [250] * 6  # 4 frames per second
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.gif"]

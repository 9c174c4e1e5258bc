"""The hull-demo command writes its figure and reports coverage per method."""

import numpy as np
import pytest

from uncertain_objects.cli import main
from uncertain_objects.demo_figure import COMMAND, demo_objects, draw


def test_command_is_light_and_named():
    assert COMMAND.name == "hull-demo"
    assert len(demo_objects()) == 6


def test_draw_writes_png_and_measures(tmp_path):
    pytest.importorskip("matplotlib")
    rows = draw(tmp_path / "hulls.png", p=0.9, seed=1, n_fresh=2000)
    png = (tmp_path / "hulls.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    joint = [r["coverage"] for r in rows if r["method"] == "joint"]
    assert len(joint) == 6
    # proven level, 2000 samples: 3 standard errors below 0.9 is the test's floor
    assert min(joint) >= 0.9 - 3 * np.sqrt(0.09 / 2000)


def test_bad_level_is_reported(tmp_path, capsys):
    assert main(["hull-demo", "--out", str(tmp_path), "--p", "1.5"]) == 2
    assert "argument --p: must lie in (0, 1), got 1.5" in capsys.readouterr().err
    assert not (tmp_path / "hulls.png").exists()  # refused before drawing

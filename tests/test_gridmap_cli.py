"""The ``gridmap`` command and the Fig. 3 style rendering."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uncertain_objects.cli import main

TRAIN = Path(__file__).parent / "data" / "kitti" / "training"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _args(fid, out, *extra):
    return ["gridmap", "--velodyne", str(TRAIN / "velodyne" / f"{fid}.bin"),
            "--calib", str(TRAIN / "calib" / f"{fid}.txt"),
            "--label", str(TRAIN / "label_2" / f"{fid}.txt"), "--out", str(out), *extra]


def test_gridmap_command_writes_png(tmp_path, capsys):
    out = tmp_path / "sub" / "g.png"
    assert main(_args("000001", out, "--ground", "plane", "--free-space")) == 0
    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 50_000
    # the truck (x = 69 m) and the car (x = 58 m) lie beyond the map's 51.2 m
    assert "6 layers, 320x320 cells, 1 boxes; 2 more labelled off the map" in \
        capsys.readouterr().out


def test_gridmap_command_ranges_and_errors(tmp_path, capsys):
    out = tmp_path / "z.png"
    assert main(_args("000000", out, "--x-range", "4", "14", "--y-range", "-7", "3",
                      "--cell-size", "0.1")) == 0
    assert "100x100 cells, 1 boxes" in capsys.readouterr().out
    code = main(["gridmap", "--velodyne", str(TRAIN / "velodyne" / "000000.bin"),
                 "--label", str(TRAIN / "label_2" / "000000.txt"), "--out", str(out)])
    assert code == 2 and "--label needs --calib" in capsys.readouterr().err
    code = main(_args("000000", out, "--x-range", "0", "10.05"))
    assert code == 2 and "not a multiple of cell_size" in capsys.readouterr().err


def test_render_draws_boxes_where_told(tmp_path):
    import matplotlib.pyplot as plt

    from detector.gridmap import GridSpec, build_gridmap
    from detector.gridmap_render import render_gridmap

    spec = GridSpec(x_range=(0, 16), y_range=(-8, 8), cell_size=0.5)
    m = build_gridmap(np.zeros((0, 4)), spec)
    box = np.array([[10.0, 2.0, -1.0, 4.0, 2.0, 1.5, 0.0]])
    fig = render_gridmap(m, spec, boxes=box, labels=["Car"], path=tmp_path / "r.png")
    ax = fig.axes[0]
    ring = ax.lines[0].get_xydata()  # drawn as (y, x): y grows to the left
    assert np.allclose(np.sort(np.unique(ring[:, 0])), [1.0, 3.0])
    assert np.allclose(np.sort(np.unique(ring[:, 1])), [8.0, 12.0])
    assert ax.get_xlim() == (8.0, -8.0) and ax.get_ylim() == (0.0, 16.0)
    assert len([a for a in fig.axes if a.get_title()]) == len(spec.channels)
    plt.close(fig)
    with pytest.raises(ValueError, match="gridmap must have shape"):
        render_gridmap(m[:3], spec)

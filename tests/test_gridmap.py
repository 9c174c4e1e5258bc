"""Grid maps: GridSpec validation and helpers, layers on hand-built scans, real frames."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from detector.gridmap import GridSpec, build_gridmap, fit_ground_plane, from_uint8, to_uint8
from detector.kitti import (
    objects_to_velo_boxes,
    points_in_boxes,
    read_calib,
    read_labels,
    read_velodyne,
)

TRAIN = Path(__file__).parent / "data" / "kitti" / "training"
LOGN = math.log1p(64.0)  # default count_max


def _scan(fid):
    return read_velodyne(TRAIN / "velodyne" / f"{fid}.bin")


def test_default_and_surround_specs():
    spec = GridSpec()
    assert spec.shape == (320, 320) and spec.extent == (0.0, 51.2, -25.6, 25.6)
    assert spec.channels == ("count", "min_height", "max_height", "intensity",
                             "occlusion_height")
    assert GridSpec(free_space=True).channels[-1] == "free_space"
    s = GridSpec.surround()
    assert s.shape == (640, 640) and s.x_range == (-51.2, 51.2) and s.cell_size == 0.16
    assert GridSpec.surround(free_space=True).free_space


def test_spec_dict_roundtrip_through_json():
    spec = GridSpec(x_range=(-10, 30.0), cell_size=0.2, ground="plane", free_space=True)
    back = GridSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec and hash(back) == hash(spec)
    with pytest.raises(ValueError, match="unknown field.*'cell'"):
        GridSpec.from_dict({"cell": 0.1})


@pytest.mark.parametrize("kw, match", [
    ({"cell_size": 0.0}, "cell_size must be positive"),
    ({"cell_size": -0.16}, "cell_size must be positive"),
    ({"x_range": (5.0, 5.0)}, "x_range must be an increasing"),
    ({"y_range": (3.0, -3.0)}, "y_range must be an increasing"),
    ({"x_range": (0.0, 51.3)}, "x_range length 51.3 m is not a multiple of cell_size 0.16"),
    ({"x_range": (0.0, float("inf"))}, "x_range"),
    ({"x_range": (1.0,)}, "x_range must be a"),
    ({"ground": "plan"}, r"ground must be one of \['flat', 'plane'\], got 'plan'"),
    ({"z_max": -1.0}, "z_max"),
    ({"azimuth_bins": 2}, "azimuth_bins"),
    ({"occluder_min_points": 0}, "occluder_min_points"),
])
def test_bad_specs(kw, match):
    with pytest.raises(ValueError, match=match):
        GridSpec(**kw)


def test_world_to_cell_and_centres_by_hand():
    spec = GridSpec()
    i, j, inside = spec.world_to_cell([[0.0, -25.6], [51.19, 25.59], [0.17, -25.43],
                                       [51.2, 0.0], [-0.01, 0.0], [10.0, 25.6]])
    assert i.tolist() == [0, 319, 1, -1, -1, -1] and j.tolist() == [0, 319, 1, -1, -1, -1]
    assert inside.tolist() == [True, True, True, False, False, False]
    c = spec.cell_centers()
    assert c.shape == (320, 320, 2)
    assert np.allclose(c[0, 0], [0.08, -25.52]) and np.allclose(c[319, 5], [51.12, -24.72])
    ii, jj, _ = spec.world_to_cell(c.reshape(-1, 2))
    assert np.array_equal(ii.reshape(320, 320), np.repeat(np.arange(320)[:, None], 320, 1))
    assert np.array_equal(jj.reshape(320, 320), np.repeat(np.arange(320)[None], 320, 0))


def test_cell_layers_by_hand():
    # three returns in cell (62, 160) (x in [9.92, 10.08), y in [0, 0.16)), ground -1.73
    pts = np.array([[10.0, 0.05, -1.53, 0.2], [10.05, 0.1, -0.73, 0.4],
                    [9.95, 0.01, 0.77, 0.9],
                    [20.0, 5.0, 2.0, 0.5],     # 3.73 m above ground: above z_max
                    [20.0, -5.0, -2.5, 0.5]])  # 0.77 m below ground: below z_min
    m = build_gridmap(pts)
    assert m.dtype == np.float32 and m.shape == (5, 320, 320)
    assert np.isclose(m[0, 62, 160], math.log1p(3) / LOGN)
    assert np.isclose(m[1, 62, 160], 0.2 / 3) and np.isclose(m[2, 62, 160], 2.5 / 3)
    assert np.isclose(m[3, 62, 160], 0.5)
    assert np.count_nonzero(m[:4]) == 4  # nothing else in the Cartesian layers


def test_heights_below_ground_clip_to_zero_and_xyz_only():
    m = build_gridmap(np.array([[10.0, 0.05, -1.83]]))  # 0.1 m below ground, no intensity
    assert m[0, 62, 160] > 0 and m[1, 62, 160] == 0 and m[2, 62, 160] == 0
    assert m[3].max() == 0


def _wall(x=10.0, top=1.5, half_width=1.0):
    y, h = np.meshgrid(np.linspace(-half_width, half_width, 101), np.linspace(0, top, 31))
    return np.c_[np.full(y.size, x), y.ravel(), h.ravel() - 1.73, np.full(y.size, 0.3)]


def test_occlusion_behind_wall_by_hand():
    spec = GridSpec()
    m = build_gridmap(_wall(), spec)
    occ = m[4] * spec.z_max
    c = spec.cell_centers()
    # the top ray has slope -0.23 / 10: at range r it is 1.73 - 0.023 r above ground
    for x in (15.04, 20.08, 40.0):
        i, j, _ = spec.world_to_cell([[x, 0.08]])
        r = np.hypot(*c[i[0], j[0]])
        assert np.isclose(occ[i[0], j[0]], 1.73 - 0.023 * r, atol=0.01), x
    # in front of the wall, beside its shadow, and the wall's own cells (same range bin)
    i, j, _ = spec.world_to_cell([[5.0, 0.08], [20.0, 5.0], [9.9, 0.0], [10.0, 0.08]])
    assert m[0, i[3], j[3]] > 0 and np.all(occ[i, j] == 0)
    # a wall taller than the sensor hides everything behind it up to z_max
    tall = build_gridmap(_wall(top=2.5), spec)
    i, j, _ = spec.world_to_cell([[30.0, 0.08], [50.0, 0.08]])
    assert np.allclose(tall[4, i, j], 1.0)


def test_lone_return_casts_no_shadow_and_min_points():
    lone = np.array([[33.2, 0.25, 0.96, 0.0]])  # a stray return 2.7 m up, as in 000001
    assert build_gridmap(lone)[4].max() == 0
    assert build_gridmap(lone, GridSpec(occluder_min_points=1))[4].max() == 1.0


def test_free_space_by_hand():
    spec = GridSpec(free_space=True)
    # a fan of 401 rays, one per mrad over [-0.2, 0.2] rad, each ending on the ground 20 m
    # out: a cell at range r < 20 spans about 0.16 / r rad, so 160 / r rays pass it
    angle = np.linspace(-0.2, 0.2, 401)
    fan = np.c_[20 * np.cos(angle), 20 * np.sin(angle), np.full(401, -1.73), np.zeros(401)]
    free = build_gridmap(fan, spec)[5]
    xy = np.array([[3.0, 0.1], [5.0, 0.08], [10.0, -1.0], [15.0, 0.08]])
    i, j, _ = spec.world_to_cell(xy)
    rays = np.expm1(free[i, j].astype(np.float64) * LOGN)
    want = 160 / np.hypot(*spec.cell_centers()[i, j].T)
    # the polar approximation reads 8 or 9 rays per 1/720-turn sector (8.73 on average)
    assert np.allclose(rays, want, rtol=0.1), (rays, want)
    i, j, _ = spec.world_to_cell([[25.0, 0.08], [15.0, 4.0]])
    assert np.all(free[i, j] == 0)  # behind the returns, beside the fan


def test_nonfinite_dropped_and_empty(caplog):
    pts = _scan("000000")[:5000].copy()
    ref = build_gridmap(pts)
    bad = np.vstack([pts, [[np.nan, 1, 1, 0], [1, np.inf, 0, 0], [1, 1, 1, -np.inf]]])
    with caplog.at_level(logging.WARNING, logger="detector.gridmap"):
        got = build_gridmap(bad)
    assert "dropped 3 of 5003" in caplog.text
    assert np.array_equal(got, ref)
    for empty in (np.zeros((0, 4)), np.full((2, 4), np.nan)):
        m = build_gridmap(empty, GridSpec(free_space=True, ground="plane"))
        assert m.shape == (6, 320, 320) and not m.any()
    with pytest.raises(ValueError, match=r"points must have shape.*\(5, 2\)"):
        build_gridmap(np.zeros((5, 2)))


@pytest.mark.parametrize("fid", ["000000", "000001"])
def test_real_count_layer_matches_histogram(fid):
    pts = _scan(fid)
    spec = GridSpec()
    m = build_gridmap(pts, spec)
    h = pts[:, 2] - spec.ground_z
    keep = (h >= spec.z_min) & (h <= spec.z_max)
    hist, _, _ = np.histogram2d(pts[keep, 0], pts[keep, 1],
                                bins=[np.linspace(0, 51.2, 321), np.linspace(-25.6, 25.6, 321)])
    n = np.expm1(m[0].astype(np.float64) * LOGN)
    unsaturated = hist < 64
    assert np.allclose(n[unsaturated], hist[unsaturated], atol=1e-3 * (1 + hist[unsaturated]))
    assert np.all(m[0][~unsaturated] == 1.0)
    assert m.min() >= 0 and m.max() <= 1


def test_real_pedestrian_cells():
    spec = GridSpec()
    pts = _scan("000000")
    m = build_gridmap(pts, spec)
    box = objects_to_velo_boxes(read_labels(TRAIN / "label_2" / "000000.txt"),
                                read_calib(TRAIN / "calib" / "000000.txt"))
    cells = spec.cell_centers().reshape(-1, 2)
    inside = points_in_boxes(np.c_[cells, np.full(len(cells), box[0, 2])], box)[0]
    inside = inside.reshape(spec.shape)
    assert inside.sum() >= 15  # 1.2 m x 0.48 m over 0.16 m cells
    top = m[2][inside].max() * spec.z_max
    # the layer holds the highest return of those cells, counted from the raw points
    i, j, ok = spec.world_to_cell(pts[:, :2])
    h, w = spec.shape
    mine = ok & inside[np.clip(i, 0, h - 1), np.clip(j, 0, w - 1)]
    assert abs(top - (pts[mine, 2].max() - spec.ground_z)) < 1e-4, top
    # and reaches within 10 cm of the labelled box's top (centre z + h / 2 above ground)
    label_top = box[0, 2] + box[0, 5] / 2 - spec.ground_z
    assert abs(top - label_top) < 0.1, (top, label_top)
    # behind the pedestrian (seen from the sensor) its shadow, in front of it nothing
    d = box[0, :2] / np.hypot(*box[0, :2])
    i, j, _ = spec.world_to_cell(np.outer([4.0, 6.0, 8.0, 12.0, 16.0], d))
    occ = m[4, i, j] * spec.z_max
    assert np.all(occ[:3] == 0) and np.all(occ[3:] > 1.5), occ


def test_ground_plane_fit():
    rng = np.random.default_rng(5)
    xy = rng.uniform([0, -20], [40, 20], (4000, 2))
    z = 0.02 * xy[:, 0] - 0.01 * xy[:, 1] - 1.7 + rng.normal(0, 0.02, len(xy))
    clutter = np.c_[rng.uniform(5, 20, (300, 2)), rng.uniform(-1.5, 0.5, 300)]
    pts = np.vstack([np.c_[xy, z], clutter])
    coef = fit_ground_plane(pts)
    assert np.allclose(coef, [0.02, -0.01, -1.7], atol=[2e-3, 2e-3, 0.01])
    assert fit_ground_plane(pts[:50]) is None  # too little support
    _, plane = build_gridmap(np.c_[pts, np.zeros(len(pts))], GridSpec(ground="plane"),
                             return_ground=True)
    assert np.allclose(plane, coef)
    # real frames: the road lies near the sensor's foot, tilted by a degree or less
    for fid in ("000000", "000001"):
        a, b, c = fit_ground_plane(_scan(fid))
        assert abs(c + 1.73) < 0.1 and math.hypot(a, b) < 0.03


def test_uint8_cache_roundtrip():
    m = build_gridmap(_scan("000001"), GridSpec(free_space=True))
    q = to_uint8(m)
    assert q.dtype == np.uint8 and q.nbytes == m.nbytes // 4
    assert np.abs(from_uint8(q) - m).max() <= 1 / 510 + 1e-7

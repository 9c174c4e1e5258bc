"""Hard-negative crops: compact unlabelled obstacles found from the points, and crops
centred on them."""

import numpy as np
import pytest

from detector.gridmap import GridSpec
from detector.hard_negatives import compact_obstacles

SPEC = GridSpec()  # flat ground at -1.73 m


def _scene():
    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(0, 50, 4000), rng.uniform(-25, 25, 4000),
                   np.full(4000, -1.73), np.zeros(4000)]
    pole = np.c_[np.full(30, 10.05), np.full(30, 2.05), np.linspace(-1.6, 0.5, 30),
                 np.zeros(30)]
    wall = np.c_[np.linspace(5, 30, 500), np.full(500, -5.0), rng.uniform(-1.7, 0.5, 500),
                 np.zeros(500)]
    sign = np.c_[np.full(20, 20.0), np.full(20, 8.0), np.full(20, 1.0), np.zeros(20)]  # 2.7 m up
    return np.r_[ground, pole, wall, sign]


def test_a_pole_is_compact_a_wall_is_not():
    c = compact_obstacles(_scene(), np.zeros((0, 5)), SPEC)
    d_pole = np.hypot(c[:, 0] - 10.05, c[:, 1] - 2.05)
    assert d_pole.min() < 0.3  # the pole's cell
    on_wall = np.abs(c[:, 1] + 5.0) < 0.4
    # of the wall's 63 cells only those at its two ends (within 2 cells) are compact
    ends = np.minimum(np.abs(c[on_wall, 0] - 5.0), np.abs(c[on_wall, 0] - 30.0))
    assert 2 <= on_wall.sum() <= 4 and ends.max() <= 0.8
    assert not (np.hypot(c[:, 0] - 20.0, c[:, 1] - 8.0) < 1.0).any()  # above the band
    assert len(c) == 1 + on_wall.sum()


def test_labelled_objects_are_not_clutter_and_empty_scans_give_none():
    label = np.array([[10.0, 2.0, 0.8, 0.6, 0.3]])
    c = compact_obstacles(_scene(), label, SPEC)
    assert not (np.hypot(c[:, 0] - 10.05, c[:, 1] - 2.05) < 1.0).any()
    assert compact_obstacles(np.zeros((0, 4)), label, SPEC).shape == (0, 2)
    with pytest.raises(ValueError, match="max_cells"):
        compact_obstacles(_scene(), label, SPEC, max_cells=0)


def test_crops_hold_the_clutter_they_are_centred_on():
    from detector.train import TrainSettings, _crop_origin

    st = TrainSettings(data="d", out="o", crop=64)
    clutter = np.array([[10.0, 2.0], [40.0, -20.0]])
    rng = np.random.default_rng(1)
    cell = SPEC.cell_size
    hits = set()
    for _ in range(50):
        r0, c0 = _crop_origin(np.zeros((0, 5)), np.zeros(0, np.int64), SPEC, st, rng, clutter)
        x0, y0 = SPEC.x_range[0] + r0 * cell, SPEC.y_range[0] + c0 * cell
        inside = [k for k, (x, y) in enumerate(clutter)
                  if x0 + 16 * cell <= x < x0 + (64 - 16) * cell
                  and y0 + 16 * cell <= y < y0 + (64 - 16) * cell]
        assert inside  # each crop holds one of them, 16 cells clear of its edge
        hits.update(inside)
    assert hits == {0, 1}  # both are drawn

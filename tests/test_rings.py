"""Rings: padded convex polygons handed to the CollisionChecker without per-polygon checks."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from uncertain_objects import CollisionChecker
from uncertain_objects.boxes import box_corners
from uncertain_objects.geometry import convex_hull_points
from uncertain_objects.polygons import Rings, convex_hulls, pad_rings

PHASES = [dict(narrowphase="sat", broadphase="fcl"), dict(narrowphase="fcl", broadphase="fcl"),
          dict(narrowphase="sat", broadphase="numpy")]


def _polys(rng, n, spread=12.0):
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 12))
        out.append(convex_hull_points(rng.uniform(-spread, spread, 2)
                                      + rng.standard_normal((k, 2)) * rng.uniform(0.3, 3, 2)))
    return out


def test_rings_checks_shapes_and_counts():
    v = np.zeros((2, 4, 2))
    with pytest.raises(ValueError, match="shape"):
        Rings(np.zeros((2, 4)), [4, 4])
    with pytest.raises(ValueError, match="2 integers"):
        Rings(v, [4])
    with pytest.raises(ValueError, match="2 integers"):
        Rings(v, [4.0, 4.0])
    with pytest.raises(ValueError, match=r"\[3, 4\]"):
        Rings(v, [2, 4])
    with pytest.raises(ValueError, match=r"\[3, 4\]"):
        Rings(v, [5, 4])
    r = Rings(v, np.array([3, 4], dtype=np.int32))
    assert r.counts.dtype == np.int64 and len(r) == 2 and len(r[1:]) == 1
    with pytest.raises(TypeError, match="sub-batch"):
        r[0]
    assert len(Rings(np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64))) == 0


@pytest.mark.parametrize("phases", PHASES)
def test_rings_trajectories_match_nested_lists_and_shapely(phases):
    """Footprints of different vertex counts, some touching a hull exactly."""
    rng = np.random.default_rng(5)
    n_steps, n_traj = 4, 25
    hulls = [_polys(rng, 6) for _ in range(n_steps)]
    # Exact touching: an ego square sharing an edge with a square hull at step 0.
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    hulls[0].append(sq + [30.0, 0.0])
    egos = [[convex_hull_points(p) for p in _polys(rng, n_steps)] for _ in range(n_traj)]
    egos[0][0] = sq + [32.0, 0.0]  # shares the hull's right edge
    egos[1][0] = sq + [32.0 + 1e-9, 0.0]  # a hair apart
    checker = CollisionChecker(hulls, **phases)
    ref = checker.query_trajectories(egos)
    flat = [p for tr in egos for p in tr]
    rings = Rings(*pad_rings(flat))
    got = checker.query_trajectories(rings)
    np.testing.assert_array_equal(got.by_step, ref.by_step)
    assert got.hits == ref.hits
    truth = np.array([[any(shapely.Polygon(e).intersects(shapely.Polygon(h)) for h in hulls[t])
                       for t, e in enumerate(tr)] for tr in egos])
    np.testing.assert_array_equal(got.by_step, truth)
    assert got.by_step[0, 0] and not got.by_step[1, 0]
    assert 0 < got.by_step.sum() < got.by_step.size
    # swept footprints from Rings go the checked way, as nested lists do
    np.testing.assert_array_equal(checker.query_trajectories(rings, swept=True).by_step,
                                  checker.query_trajectories(egos, swept=True).by_step)


def test_checker_built_from_rings_per_step_matches_lists():
    rng = np.random.default_rng(6)
    hulls = [_polys(rng, 8) for _ in range(3)]
    rings = [Rings(*pad_rings(h)) for h in hulls]
    egos = box_corners(rng.uniform(-12, 12, (10, 3)), rng.uniform(-12, 12, (10, 3)),
                       rng.uniform(-np.pi, np.pi, (10, 3)), 4.5, 1.9)  # (10, 3, 4, 2)
    a = CollisionChecker(hulls).query_trajectories(egos)
    b = CollisionChecker(rings).query_trajectories(egos)
    np.testing.assert_array_equal(a.by_step, b.by_step)
    assert a.hits == b.hits and a.by_step.any()


def test_rings_length_must_fill_the_steps():
    checker = CollisionChecker([_polys(np.random.default_rng(7), 3) for _ in range(4)])
    v, c = convex_hulls(np.random.default_rng(8).standard_normal((6, 5, 2)))
    with pytest.raises(ValueError, match="multiple of the checker's 4 steps"):
        checker.query_trajectories(Rings(v, c))
    empty = checker.query_trajectories(Rings(np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)))
    assert empty.by_step.shape == (0, 4)


def test_point_bounds_are_the_min_and_max_of_each_set():
    from uncertain_objects.polygons import point_bounds

    pts = np.random.default_rng(9).normal(size=(50, 7, 2)) * [1e300, 1e-300]
    lo, hi = point_bounds(pts)
    np.testing.assert_array_equal(lo, pts.min(axis=1))
    np.testing.assert_array_equal(hi, pts.max(axis=1))
    for shape in ((0, 4, 2), (3, 0, 2)):
        lo, hi = point_bounds(np.zeros(shape))
        assert lo.shape == hi.shape == (shape[0], 2)

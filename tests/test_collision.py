"""Boolean collision through the FCL adapter, checked against shapely; polygon validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from uncertain_objects import collides, distance
from uncertain_objects.geometry import as_polygon, convex_hull_points

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_distances.json").read_text())


def random_convex(rng: np.random.Generator, max_vertices: int = 12) -> np.ndarray:
    k = int(rng.integers(3, max_vertices + 1))
    centre = rng.uniform(-4.0, 4.0, 2)
    axes = rng.uniform(0.1, 2.5, 2)
    return convex_hull_points(centre + rng.standard_normal((k, 2)) * axes)


def test_collides_and_distance_agree_with_shapely_on_random_pairs():
    rng = np.random.default_rng(21)
    n_hit = 0
    for _ in range(1500):
        a, b = random_convex(rng), random_convex(rng)
        pa, pb = shapely.Polygon(a), shapely.Polygon(b)
        ref = pa.intersects(pb)
        assert collides(a, b) == ref
        d = distance(a, b)
        if ref:
            assert d <= 0.0
        else:
            assert d == pytest.approx(pa.distance(pb), rel=1e-9, abs=1e-12)
        n_hit += ref
    assert 300 < n_hit < 1200  # both outcomes well represented


def test_collides_agrees_with_shapely_for_many_vertices():
    """Hulls with > 32 vertices take FCL's neighbour-walking support path."""
    rng = np.random.default_rng(22)
    theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for _ in range(200):
        centre = rng.uniform(-3, 3, 2)
        a = centre + np.column_stack([2.0 * np.cos(theta), 0.8 * np.sin(theta)])
        b = random_convex(rng, max_vertices=40)
        assert collides(a, b) == shapely.Polygon(a).intersects(shapely.Polygon(b))


@pytest.mark.parametrize("case", GOLDEN["cases"], ids=lambda c: c["name"])
def test_golden_collides(case):
    # Touching polygons count as colliding, as in shapely's intersects.
    assert collides(case["a"], case["b"]) == case["collides"]
    assert collides(case["b"], case["a"]) == case["collides"]


def test_collides_near_contact():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert collides(sq, sq + [0.0, 1.0 - 1e-9])
    assert collides(sq, sq + [0.0, 1.0])
    assert not collides(sq, sq + [0.0, 1.001])
    assert not collides(sq, sq + [1.01, 1.01])


def test_collides_accepts_shapely_and_hull_like():
    class HullLike:
        vertices = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])

    assert collides(HullLike(), shapely.box(1.0, 1.0, 3.0, 3.0))
    assert not collides(HullLike(), shapely.box(2.5, 2.5, 3.0, 3.0))


DEGENERATE = {
    "collinear": [[0, 0], [1, 1], [2, 2]],
    "two_points": [[0, 0], [1, 0]],
    "one_point_repeated": [[1, 1], [1, 1], [1, 1], [1, 1]],
    "nan": [[0, 0], [1, 0], [np.nan, 1]],
    "inf": [[0, 0], [np.inf, 0], [1, 1]],
    "zero_area_box": [[0, 0], [2, 0], [2, 0], [0, 0]],
    "wrong_shape": [[0, 0, 0], [1, 0, 0], [1, 1, 0]],
    "non_convex": [[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]],
    "star": [[np.cos(t), np.sin(t)] for t in np.arange(5) * 4 * np.pi / 5],
    "empty_shapely": shapely.Polygon(),
    "line_shapely": shapely.LineString([(0, 0), (1, 1)]),
    "not_numeric": "ego",
}


@pytest.mark.parametrize("kind", list(DEGENERATE))
def test_degenerate_polygon_raises_naming_it(kind):
    good = [[0, 0], [1, 0], [1, 1], [0, 1]]
    with pytest.raises(ValueError, match=r"\bb\b"):
        collides(good, DEGENERATE[kind])
    with pytest.raises(ValueError, match="ego"):
        as_polygon(DEGENERATE[kind], "ego")


def test_as_polygon_normalises():
    cw = [[0, 0], [0, 1], [0.5, 1], [1, 1], [1, 0], [1, 0], [0, 0]]
    v = as_polygon(cw)
    # Counter-clockwise, without repeated or collinear vertices (up to the starting one).
    start = int(np.flatnonzero((v == [0, 0]).all(axis=1))[0])
    assert np.roll(v, -start, axis=0).tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert v.dtype == np.float64


def test_batched_pair_tests_agree_with_shapely():
    """meet_many / max_separation_many on padded batches, touching pairs included."""
    from uncertain_objects.geometry import max_separation_many, meet_many

    rng = np.random.default_rng(23)
    a = [random_convex(rng) for _ in range(400)]
    b = [random_convex(rng, max_vertices=30) for _ in range(400)]
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    a += [sq, sq, sq]
    b += [sq + [1, 0], sq + [1, 1], sq + [1.001, 0]]  # edge contact, corner contact, gap

    def pad(polys):
        k = max(len(p) for p in polys)
        return np.stack([np.vstack([p, np.repeat(p[-1:], k - len(p), axis=0)]) for p in polys])

    ref = np.array([shapely.Polygon(p).intersects(shapely.Polygon(q)) for p, q in zip(a, b)])
    np.testing.assert_array_equal(meet_many(pad(a), pad(b)), ref)
    sep = max_separation_many(pad(a), pad(b))
    np.testing.assert_array_equal(sep <= 1e-12, ref)
    assert ref[-3:].tolist() == [True, True, False]


def test_batch_as_polygons_matches_as_polygon():
    """The batch fast path returns as_polygon's array wherever it vouches for a row."""
    from uncertain_objects.geometry import as_polygons

    rng = np.random.default_rng(24)
    rows = []
    for i in range(300):
        if i % 3:  # six points on a rotated ellipse: strictly convex
            t = np.sort(rng.uniform(0, 2 * np.pi, 6))
            e = np.column_stack([rng.uniform(0.1, 3) * np.cos(t), rng.uniform(0.1, 3) * np.sin(t)])
            c, s = np.cos(t[0]), np.sin(t[0])
            p = e @ [[c, s], [-s, c]] + rng.uniform(-5, 5, 2)
        else:  # fewer hull vertices, padded by repeating one (not vouched for)
            p = random_convex(rng, max_vertices=6)
            p = np.vstack([p, np.repeat(p[-1:], 6 - len(p), axis=0)])
        rows.append(p if rng.random() < 0.5 else p[::-1])
    sq = [[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 1], [0, 1]]
    rows += [np.array(sq, float), np.array([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2], [0, 1]],
                                           float), np.full((6, 2), np.nan)]
    polys, ok = as_polygons(np.stack(rows))
    assert ok.sum() > 50 and not ok[-3:].any()
    for p, q, good in zip(rows, polys, ok):
        if good:
            np.testing.assert_array_equal(q, as_polygon(p))


def test_separation_ignores_the_direction_of_round_off_edges():
    """A ring with a 1e-15 m edge pointing anywhere (as support polygons have where two
    lines meet in one vertex): its normal must not separate an overlapping polygon.
    Before: the edge's own offset stood for the polygon's extent, a gap of 0.6 m."""
    from uncertain_objects.geometry import max_separation_many

    sq = np.array([[0, 0], [1, 0], [1, -1e-15], [1, 1], [0, 1]], float)
    ego = np.array([[0.2, 0.2], [0.4, 0.2], [0.4, 0.4], [0.2, 0.4]])
    assert max_separation_many(sq[None], ego[None])[0] <= 0.0
    assert max_separation_many(ego[None], sq[None])[0] <= 0.0


def test_halfplane_separation_agrees_with_shapely():
    """Gaps from half-planes (unit normals from the grid, not from vertex differences) and
    vertices: positive only when apart, then at most the distance; exact for polygons."""
    from uncertain_objects.geometry import halfplane_separation

    rng = np.random.default_rng(25)
    theta = 2 * np.pi * np.arange(16) / 16
    normals = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    for _ in range(300):
        centre = rng.uniform(-4, 4, 2)
        axes = rng.uniform(0.0, 2.0, 2)  # zero axes: repeated vertices
        h = np.sqrt((normals ** 2 * axes ** 2).sum(axis=1))
        offsets = h + normals @ centre
        c0, c1 = np.cos(theta), np.sin(theta)
        c0n, c1n = np.roll(c0, -1), np.roll(c1, -1)
        det = c0 * c1n - c1 * c0n
        h1 = np.roll(offsets, -1)
        verts = np.stack([(offsets * c1n - h1 * c1) / det, (c0 * h1 - c0n * offsets) / det], 1)
        ego = random_convex(rng)
        gap = halfplane_separation(ego[None], normals[None], offsets[None], verts[None])[0]
        ring = convex_hull_points(verts) if axes.min() > 1e-9 else None
        if ring is None:
            continue
        d = shapely.Polygon(ego).distance(shapely.Polygon(ring))
        if gap > 1e-12:
            assert d >= gap - 1e-9
            assert d == pytest.approx(gap, abs=1e-9) or d > gap  # lower bound
        else:
            assert d <= 1e-9


def test_meet_many_not_fooled_by_round_off_edges():
    """meet_many (the checker's exact test) on a ring whose 1e-15 m edge points 100
    degrees off its neighbours (its normal about -x): the ego overlapping the square must
    still meet it."""
    from uncertain_objects.geometry import meet_many

    d = 1e-15 * np.array([np.cos(np.deg2rad(-100)), np.sin(np.deg2rad(-100))])
    ring = np.array([[0, 0], [1, 0], [1 + d[0], d[1]], [1, 1], [0, 1]], float)
    ego = np.array([[0.6, 0.2], [0.9, 0.2], [0.9, 0.4], [0.6, 0.4]])
    assert meet_many(ring[None], ego[None])[0] and meet_many(ego[None], ring[None])[0]

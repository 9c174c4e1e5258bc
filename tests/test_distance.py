"""Signed 2-D distance: golden values, shapely on random pairs, penetration depth by brute force.

python-fcl 0.7 is not used for distances. Observed here (python-fcl 0.7.0.11, both GJK
solvers, fcl.Convex prisms and fcl.Box alike): two 1 x 1 squares whose facing edges are
2.0 m apart along y measure ``fcl.distance == 2.23606797749979`` (sqrt(5), the distance
between a corner of one and the far corner of the other's face), not 2.0. The golden
case ``parallel_faces_along_y`` below is that configuration.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertain_objects import distance
from uncertain_objects.geometry import as_polygon, convex_hull_points, edge_normals

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_distances.json").read_text())
CASES = {c["name"]: c for c in GOLDEN["cases"]}


def random_convex(rng: np.random.Generator, spread: float = 4.0) -> np.ndarray:
    """A random convex polygon: hull of 3-12 normal points, random size and aspect [m]."""
    k = int(rng.integers(3, 13))
    centre = rng.uniform(-spread, spread, 2)
    axes = rng.uniform(0.1, 2.5, 2)
    pts = centre + rng.standard_normal((k, 2)) * axes
    return convex_hull_points(pts)


def random_pairs(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(random_convex(rng), random_convex(rng)) for _ in range(n)]


@pytest.mark.parametrize("name", list(CASES))
def test_golden_distance(name):
    case = CASES[name]
    assert distance(case["a"], case["b"]) == pytest.approx(case["distance"], abs=1e-12)
    assert distance(case["b"], case["a"]) == pytest.approx(case["distance"], abs=1e-12)


@pytest.mark.parametrize("name", [n for n, c in CASES.items() if c["distance"] >= 0])
def test_golden_agrees_with_shapely(name):
    case = CASES[name]
    ref = shapely.Polygon(case["a"]).distance(shapely.Polygon(case["b"]))
    assert ref == pytest.approx(case["distance"], abs=1e-12)


def test_distance_matches_shapely_on_random_separated_pairs():
    pairs = random_pairs(1200, seed=11)
    checked = 0
    for a, b in pairs:
        ref = shapely.Polygon(a).distance(shapely.Polygon(b))
        if ref > 0:
            assert distance(a, b) == pytest.approx(ref, rel=1e-9, abs=1e-9)
            checked += 1
        else:
            assert distance(a, b) <= 1e-12
    assert checked > 300  # both kinds of pair are well represented


def _overlap_along(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Translation of b along each unit direction u (M, 2) that just separates it from a."""
    return (a @ u.T).max(axis=0) - (b @ u.T).min(axis=0)


def test_penetration_depth_is_the_minimum_translation():
    """Brute force over 20,000 directions: depth <= every directional overlap, and close."""
    theta = np.linspace(0.0, 2 * np.pi, 20_000, endpoint=False)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    step = theta[1] - theta[0]
    checked = 0
    for a, b in random_pairs(400, seed=12):
        if not shapely.Polygon(a).intersects(shapely.Polygon(b)):
            continue
        depth = -distance(a, b)
        assert depth >= 0
        overlap = _overlap_along(a, b, u)
        best = int(np.argmin(overlap))
        radius = np.abs(np.vstack([a, b])).max() * 2
        # The minimum over all directions is attained at an edge normal, which the grid
        # misses by at most half a step: the overlap there differs by <= radius * step.
        assert depth <= overlap.min() + 1e-9
        assert depth >= overlap.min() - radius * step
        # The edge-normal minimum is a real separating translation (shapely confirms).
        normals = np.vstack([edge_normals(as_polygon(a)), -edge_normals(as_polygon(b))])
        ov = _overlap_along(a, b, normals)
        k = int(np.argmin(ov))
        assert ov[k] == pytest.approx(depth, abs=1e-12)
        moved = b + (ov[k] + 1e-7) * normals[k]
        assert not shapely.Polygon(a).intersects(shapely.Polygon(moved))
        assert overlap[best] >= depth - 1e-9
        checked += 1
    assert checked > 100


def test_distance_accepts_shapely_polygons_and_clockwise_vertices():
    a = shapely.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    b = [[0, 4], [0, 3], [1, 3], [1, 4]]  # clockwise, first vertex repeated below
    assert distance(a, b) == pytest.approx(2.0, abs=1e-12)
    assert distance(a, b + [b[0]]) == pytest.approx(2.0, abs=1e-12)


_coord = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(dx=_coord, dy=_coord, yaw=st.floats(-np.pi, np.pi), length=st.floats(0.2, 10),
       width=st.floats(0.2, 10))
def test_distance_properties(dx, dy, yaw, length, width):
    """Symmetric, invariant under a common rigid motion, and equal to shapely when apart."""
    c, s = np.cos(yaw), np.sin(yaw)
    rect = np.array([[length, width], [-length, width], [-length, -width], [length, -width]]) / 2
    a = rect @ np.array([[c, s], [-s, c]])
    b = rect[:, ::-1] + [dx, dy]
    d = distance(a, b)
    assert d == pytest.approx(distance(b, a), abs=1e-9)
    rot = np.array([[0.6, -0.8], [0.8, 0.6]])
    assert distance(a @ rot.T + [3, -7], b @ rot.T + [3, -7]) == pytest.approx(d, abs=1e-9)
    ref = shapely.Polygon(a).distance(shapely.Polygon(b))
    if ref > 1e-9:
        assert d == pytest.approx(ref, rel=1e-9, abs=1e-9)
    else:
        assert d <= 1e-9

"""Convex hulls in batches: vertices along a slight arc are dropped as as_polygon drops
them, so every batch check accepts the rings at once."""

import numpy as np
import pytest
import shapely

from uncertain_objects.geometry import as_polygon, as_polygons
from uncertain_objects.polygons import convex_hulls, drop_flat_vertices


def _swept(rng, n):
    """Footprints of a 5 x 2 m box along nearly straight paths (headings and lateral
    drifts of round-off size, as a rolled-out lane keeping leaves them), three poses per
    set: the swept sets of a planner's check intervals."""
    sets = []
    for _ in range(n):
        x0, y0 = rng.uniform(-50, 50, 2)
        yaw = rng.uniform(-1e-11, 1e-11) * np.arange(3)
        xs = x0 + rng.uniform(3, 8) * np.arange(3)
        ys = y0 + 1e-11 * rng.standard_normal(3)
        pts = []
        for x, y, a in zip(xs, ys, yaw):
            c, s = np.cos(a), np.sin(a)
            for dx, dy in ((2.5, 1), (2.5, -1), (-2.5, -1), (-2.5, 1)):
                pts.append([x + c * dx - s * dy, y + s * dx + c * dy])
        sets.append(np.array(pts))
    return np.stack(sets)


def test_rings_equal_as_polygon_and_pass_the_batch_check():
    rng = np.random.default_rng(5)
    sets = _swept(rng, 300)
    verts, counts = convex_hulls(sets)
    raw = shapely.convex_hull(shapely.multipoints(sets))
    n_flat = 0
    for i in range(len(sets)):
        ring = np.asarray(raw[i].exterior.coords)[:-1]
        ref = as_polygon(ring)  # the one-by-one path drops the flat vertices
        n_flat += len(ring) - len(ref)
        got = verts[i, :counts[i]]
        assert len(got) == len(ref)
        assert shapely.Polygon(got).equals(shapely.Polygon(ref))
        assert shapely.Polygon(got).area == pytest.approx(raw[i].area, rel=1e-9)
    assert n_flat > 50  # the arcs do leave flat vertices in shapely's hulls
    for k in set(counts.tolist()):
        rows = verts[counts == k, :k]
        assert as_polygons(rows)[1].all()


def test_drop_flat_vertices_by_hand():
    # a square with a midpoint on one edge and a vertex 1e-12 off another edge's line
    ring = np.array([[0, 0], [1, 0], [2, 0], [2, 2], [1, 2 + 1e-12], [0, 2]], float)
    v, c = drop_flat_vertices(ring[None], np.array([6]))
    assert c.tolist() == [4]
    assert v[0, :4].tolist() == [[0, 0], [2, 0], [2, 2], [0, 2]]
    # padding repeats the last vertex; a triangle keeps its three
    tri = np.array([[[0, 0], [1, 0], [0, 1], [0, 1]]], float)
    v, c = drop_flat_vertices(tri, np.array([3]))
    assert c.tolist() == [3] and v[0].tolist() == tri[0].tolist()
    # a true corner of 1e-6 turn stays
    bent = np.array([[0, 0], [1, -1e-6], [2, 0], [2, 2], [0, 2]], float)
    assert drop_flat_vertices(bent[None], np.array([5]))[1].tolist() == [5]


def test_convex_hulls_equal_shapely_point_hulls():
    """Sets of 1-20 points, with duplicates, collinear sets and lone points: each ring
    is shapely's hull of the points as a MultiPoint (the degenerate ones the small
    square around their mean); an empty set is refused."""
    rng = np.random.default_rng(8)
    sets = [rng.normal(size=(int(k), 2)) * 10 for k in rng.integers(1, 21, 60)]
    sets += [np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]]),  # collinear
             np.array([[2.0, 1.0]] * 4),  # one point, repeated
             np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])]
    verts, counts = convex_hulls(sets)
    for i, s in enumerate(sets):
        ref = shapely.convex_hull(shapely.multipoints(s))
        got = shapely.Polygon(verts[i, :counts[i]])
        if ref.geom_type == "Polygon":
            assert got.equals(ref)
        else:
            assert got.area == pytest.approx(4e-6) and np.allclose(
                np.asarray(got.centroid.coords)[0], s.mean(axis=0))
    with pytest.raises(ValueError, match="empty"):
        convex_hulls([np.zeros((3, 2)), np.zeros((0, 2))])

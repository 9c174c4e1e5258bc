"""Hulls, the batched result of confidence_hulls: a Sequence of Hull, vectorised area,
contains, polygons and STRtree; the median and calibrated methods; the checker and the
bounds take it as it is."""

import numpy as np
import pytest
import shapely
from catalogue import CATALOGUE, CATALOGUE_NAMES

from uncertain_objects import (
    Calibrator,
    CollisionChecker,
    Hull,
    Hulls,
    UncertainBoxes,
    collision_probability_bounds,
    confidence_hulls,
    risk_bound,
)
from uncertain_objects.boxes import box_corners


@pytest.fixture(scope="module")
def catalogue_boxes():
    return UncertainBoxes.from_list([CATALOGUE[n] for n in CATALOGUE_NAMES])


@pytest.fixture(scope="module")
def hulls(catalogue_boxes):
    return confidence_hulls(catalogue_boxes, 0.9)


def test_hulls_is_a_sequence_of_the_hulls_one_by_one(catalogue_boxes, hulls):
    assert isinstance(hulls, Hulls) and len(hulls) == len(catalogue_boxes)
    assert hulls.boxes is catalogue_boxes and hulls.method == "joint" and hulls.p == 0.9
    np.testing.assert_array_equal(hulls.levels, 0.9)
    items = list(hulls)
    assert all(type(h) is Hull for h in items) and hulls[0] is hulls[0]
    assert hulls[-1] is items[-1]
    with pytest.raises(IndexError):
        hulls[len(hulls)]
    for i, h in enumerate(items):
        k = int(hulls.counts[i])
        np.testing.assert_array_equal(h.vertices, hulls.vertices[i, :k])
        np.testing.assert_array_equal(hulls.vertices[i, k:], np.broadcast_to(
            h.vertices[-1], (hulls.vertices.shape[1] - k, 2)))  # padding: the last vertex
        Hull(h.vertices, p=0.9, method="joint")  # each one passes full validation
    sub = hulls[[2, 0]]
    assert isinstance(sub, Hulls) and len(sub) == 2 and len(sub.boxes) == 2
    np.testing.assert_array_equal(sub.vertices[1], hulls.vertices[0])
    assert repr(hulls).startswith("Hulls(n=") and len(repr(hulls)) < 100
    assert len(repr(items[0])) < 100


def test_vectorised_area_and_contains_agree_with_each_hull(catalogue_boxes, hulls):
    np.testing.assert_allclose(hulls.area, [h.area for h in hulls], rtol=1e-12)
    # footprints: each box's median corners, and the same moved 50 m away
    corners = catalogue_boxes.corners()
    inside = hulls.contains(corners)
    np.testing.assert_array_equal(inside, [h.contains(c) for h, c in zip(hulls, corners)])
    assert inside.all()  # the joint hull holds the median box
    assert not hulls.contains(corners + 1e3).any()
    # a vertex of each hull is on its boundary: contained (touching counts as inside)
    assert hulls.contains(hulls.vertices[:, :1]).all()
    lo, hi = hulls.bounds
    np.testing.assert_allclose(lo, [h.vertices.min(axis=0) for h in hulls])
    with pytest.raises(ValueError, match="points"):
        hulls.contains(corners[:2])


def test_polygons_and_strtree_match_shapely(hulls):
    polys = hulls.polygons()
    assert polys is hulls.polygons()  # built once
    for p, h in zip(polys, hulls):
        assert p.is_valid and p.area == pytest.approx(h.area, rel=1e-12)
    tree = hulls.strtree()
    probe = shapely.Point(*hulls[3].vertices.mean(axis=0))
    hits = sorted(tree.query(probe, predicate="intersects").tolist())
    assert 3 in hits and hits == [i for i, p in enumerate(polys) if p.intersects(probe)]


def test_median_method_is_the_median_box(catalogue_boxes):
    med = confidence_hulls(catalogue_boxes, 0.5, method="median")
    assert med.method == "median" and np.isnan(med.levels).all()
    np.testing.assert_array_equal(med.vertices, catalogue_boxes.corners())
    assert med[0].level is None


def test_calibrated_method_scales_and_uses_the_level_of_each_bin():
    """Hulls of method calibrated are the joint hulls of the calibrator's scaled boxes at
    its level for each box's class and distance bin from the sensor origin."""
    rng = np.random.default_rng(9)
    n = 400
    d = rng.uniform(2.0, 60.0, n)
    truth = np.column_stack([d, rng.uniform(-3, 3, n)])
    std = 0.05 + 0.02 * d  # the reported std, the real error twice that far out
    real = std * np.where(d > 30, 2.0, 0.7)
    xy = truth + real[:, None] * rng.standard_normal((n, 2))
    boxes = UncertainBoxes.from_poses(xy[:, 0], xy[:, 1], 0.0, 4.5, 1.9, std_x=std,
                                      std_y=std, std_yaw=0.01, std_length=0.05,
                                      std_width=0.02)
    cal = Calibrator.fit(boxes, box_corners(truth[:, 0], truth[:, 1], 0.0, 4.5, 1.9),
                         p_levels=(0.9,), distance_bins=(30.0,))
    near_far = UncertainBoxes.from_poses([10.0, 50.0], [0.0, 0.0], 0.0, 4.5, 1.9,
                                         std_x=0.3, std_y=0.3, std_yaw=0.01, std_length=0.05,
                                         std_width=0.02)
    h = confidence_hulls(near_far, 0.9, method="calibrated", calibrator=cal)
    want = [cal.level(0.9, "Car", 10.0), cal.level(0.9, "Car", 50.0)]
    np.testing.assert_array_equal(h.levels, want)
    assert want[0] != want[1]
    scaled = cal.apply(near_far)
    np.testing.assert_array_equal(h.boxes.cov, scaled.cov)
    for i in range(2):
        ref = confidence_hulls(scaled[i:i + 1], want[i], method="joint")
        np.testing.assert_allclose(h[i].vertices, ref[0].vertices, atol=1e-12)
    # moved into a road frame far from its origin: the sensor origin moves with it
    road = confidence_hulls(near_far.transform((250.0, 7.0, 0.0), frame="road"), 0.9,
                            method="calibrated", calibrator=cal)
    np.testing.assert_array_equal(road.levels, want)
    assert h.method == "calibrated" and h.p == 0.9
    np.testing.assert_allclose(np.asarray(cal.hulls(near_far, 0.9).vertices), h.vertices)
    with pytest.raises(ValueError, match="calibrator"):
        confidence_hulls(near_far, 0.9, method="calibrated")


def test_checker_and_bounds_take_hulls_as_they_are(catalogue_boxes):
    boxes = catalogue_boxes[:8]
    steps = [confidence_hulls(boxes.transform((float(t), 0.0, 0.0)), 0.9) for t in range(4)]
    rng = np.random.default_rng(1)
    egos = box_corners(rng.uniform(-5, 20, (3, 4)), rng.uniform(-5, 5, (3, 4)), 0.0, 4.0, 2.0)
    by_batch = CollisionChecker(steps).query_trajectories(egos)
    by_list = CollisionChecker([list(s) for s in steps]).query_trajectories(egos)
    by_fcl = CollisionChecker(steps, broadphase="fcl").query_trajectories(egos)
    np.testing.assert_array_equal(by_batch.by_step, by_list.by_step)
    np.testing.assert_array_equal(by_batch.by_step, by_fcl.by_step)
    assert by_batch.hits == by_list.hits
    one = CollisionChecker(steps[0]).query(egos[:, 0])
    np.testing.assert_array_equal(one, CollisionChecker(list(steps[0])).query(egos[:, 0]))
    np.testing.assert_array_equal(CollisionChecker(steps[0]).query(steps[1]),
                                  CollisionChecker(list(steps[0])).query(list(steps[1])))
    preds = [s.boxes for s in steps]
    assert risk_bound(egos[0], steps) == risk_bound(egos[0], preds)
    b1 = collision_probability_bounds(list(egos[:, 0][[0] * len(boxes)]), steps[0])
    b2 = collision_probability_bounds(list(egos[:, 0][[0] * len(boxes)]), boxes)
    np.testing.assert_array_equal(b1, b2)
    swept = Hulls.from_rings(list(box_corners(0.0, 0.0, 0.0, 4.0, 2.0)[None]), 0.9, "median")
    with pytest.raises(ValueError, match="without their boxes"):
        risk_bound(egos[0][:1], [swept.swept(swept)])


def test_swept_hulls_hold_both_hulls(hulls):
    later = confidence_hulls(hulls.boxes.transform((3.0, 1.0, 0.2)), 0.9)
    sw = hulls.swept(later)
    assert sw.method == "swept" and len(sw) == len(hulls)
    assert sw.contains(hulls.vertices).all() and sw.contains(later.vertices).all()
    for i in range(len(sw)):
        both = shapely.MultiPoint(np.concatenate([hulls[i].vertices, later[i].vertices]))
        assert sw[i].area == pytest.approx(both.convex_hull.area, rel=1e-9)


def test_swept_over_is_swept_of_each_pair_in_one_call(hulls):
    """Steps of the same objects with different vertex counts (joint hulls over
    median boxes): the batched sweep gives each pair's swept polygons and levels."""
    boxes = hulls.boxes
    steps = [hulls, confidence_hulls(boxes.transform((3.0, 1.0, 0.2)), 0.9, method="median"),
             confidence_hulls(boxes.transform((6.0, 1.5, 0.3)), 0.8)]
    assert len({s.vertices.shape[1] for s in steps}) > 1
    got = Hulls.swept_over(steps)
    assert len(got) == 2
    for j, sw in enumerate(got):
        ref = steps[j].swept(steps[j + 1])
        assert sw.method == "swept" and sw.p == steps[j].p and len(sw) == len(ref)
        np.testing.assert_array_equal(sw.levels, ref.levels)
        np.testing.assert_array_equal(sw.counts, ref.counts)
        for i in range(len(sw)):
            a = shapely.Polygon(sw.vertices[i, :sw.counts[i]])
            b = shapely.Polygon(ref.vertices[i, :ref.counts[i]])
            assert a.symmetric_difference(b).area <= 1e-12 * b.area
        assert sw.contains(steps[j].vertices).all() and sw.contains(steps[j + 1].vertices).all()
    assert Hulls.swept_over(steps[:1]) == []
    empty = confidence_hulls(UncertainBoxes(np.zeros((0, 6))), 0.9)
    assert [len(e) for e in Hulls.swept_over([empty, empty, empty])] == [0, 0]
    with pytest.raises(ValueError, match="later must be Hulls"):
        Hulls.swept_over([hulls, hulls[:1]])


def test_empty_batches():
    empty = confidence_hulls(UncertainBoxes(np.zeros((0, 6))), 0.9)
    assert len(empty) == 0 and empty.area.shape == (0,) and empty.polygons().shape == (0,)
    assert len(empty.swept(empty)) == 0
    assert CollisionChecker([empty, empty]).n_hulls == [0, 0]


def _halfplane(normal, offset, big=1e3):
    """The half-plane normal . x >= offset as a large shapely polygon."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    t = np.array([-n[1], n[0]])
    o = n * offset / np.linalg.norm(normal)
    return shapely.Polygon([o - big * t, o + big * t, o + big * t + big * n, o - big * t + big * n])


def test_clipped_hulls_match_shapely_intersections():
    from uncertain_objects.polygons import convex_hulls
    rng = np.random.default_rng(7)
    verts, counts = convex_hulls(rng.normal(size=(200, 9, 2)) * rng.uniform(0.5, 3, (200, 1, 1)))
    hulls = Hulls(verts, counts, 0.9, "joint")
    for normal in ([1.0, 0.0], [0.3, -1.2]):
        # offsets through the hulls, a hull's own vertex (touching), and beyond both ends
        d = np.einsum("nkd,d->nk", verts, normal)
        offsets = rng.uniform(d.min(axis=1), d.max(axis=1))
        offsets[:10] = d[:10, 0]
        offsets[10:15] = d[10:15].min(axis=1) - 1.0  # wholly inside
        offsets[15:20] = d[15:20].max(axis=1) + 1.0  # nothing left: kept as it was
        out = hulls.clipped(normal, offsets)
        for i in range(len(hulls)):
            poly = shapely.Polygon(verts[i, :counts[i]])
            want = poly.intersection(_halfplane(normal, offsets[i]))
            if want.area <= 1e-12:
                want = poly
            got = shapely.Polygon(out.vertices[i, :out.counts[i]])
            assert got.is_valid and got.exterior.is_ccw
            assert got.area == pytest.approx(want.area, rel=1e-9, abs=1e-9), i
            assert got.symmetric_difference(want).area < 1e-9, i
    np.testing.assert_array_equal(out.levels, hulls.levels)


def test_clipped_keeps_what_the_half_plane_holds_and_refuses_bad_input():
    sq = Hulls(np.array([[[0, 0], [2, 0], [2, 2], [0, 2.0]]] * 2), [4, 4], 0.9, "joint")
    out = sq.clipped([1.0, 0.0], [0.0, 1.0])
    assert out.area.tolist() == [4.0, 2.0]  # the first touches its bound from inside
    np.testing.assert_array_equal(out.vertices[0], sq.vertices[0])
    assert out.contains(np.array([[[1.5, 1.0]], [[1.5, 1.0]]])).tolist() == [True, True]
    assert out.contains(np.array([[[0.5, 1.0]], [[0.5, 1.0]]])).tolist() == [True, False]
    assert len(Hulls.empty(0.9, "joint").clipped([1.0, 0.0], [])) == 0
    for normal, offsets in (([0.0, 0.0], [0, 0]), ([1.0], [0, 0]), ([1.0, 0.0], [0.0]),
                            ([1.0, 0.0], [np.nan, 0.0])):
        with pytest.raises(ValueError):
            sq.clipped(normal, offsets)


def test_stretched_hulls_are_minkowski_sums_with_the_segment():
    """Random convex hulls stretched along two directions by random lengths (0 among
    them) against shapely: the union of the hull and its translate, convexified."""
    from uncertain_objects.polygons import convex_hulls
    rng = np.random.default_rng(11)
    verts, counts = convex_hulls(rng.normal(size=(120, 8, 2)) * rng.uniform(0.5, 3, (120, 1, 1)))
    hulls = Hulls(verts, counts, 0.9, "joint")
    for direction in ([-1.0, 0.0], [0.6, 0.8]):
        u = np.asarray(direction) / np.hypot(*direction)
        lengths = rng.uniform(0.0, 30.0, len(hulls))
        lengths[:10] = 0.0
        out = hulls.stretched(np.asarray(direction) * 3.0, lengths)  # not unit: normalised
        for i in range(len(hulls)):
            poly = shapely.Polygon(verts[i, :counts[i]])
            moved = shapely.affinity.translate(poly, *(lengths[i] * u))
            want = shapely.union_all([poly, moved]).convex_hull
            got = shapely.Polygon(out.vertices[i, :out.counts[i]])
            assert got.is_valid and got.exterior.is_ccw
            assert got.symmetric_difference(want).area < 1e-9 * max(want.area, 1.0), i
            # the area by hand: the hull's plus its width across u times the length
            across = verts[i, :counts[i]] @ np.array([-u[1], u[0]])
            assert got.area == pytest.approx(poly.area + lengths[i] * np.ptp(across), rel=1e-9)
    np.testing.assert_array_equal(out.levels, hulls.levels)


def test_stretched_refuses_bad_input():
    sq = Hulls(np.array([[[0, 0], [2, 0], [2, 2], [0, 2.0]]] * 2), [4, 4], 0.9, "joint")
    assert sq.stretched([1.0, 0.0], [0.0, 0.0]) is sq
    assert len(Hulls.empty(0.9, "joint").stretched([1.0, 0.0], [])) == 0
    for direction, lengths in (([0.0, 0.0], [1, 1]), ([1.0], [1, 1]), ([1.0, 0.0], [1.0]),
                               ([1.0, 0.0], [np.nan, 0.0]), ([1.0, 0.0], [-1.0, 0.0]),
                               ([np.inf, 0.0], [1, 1])):
        with pytest.raises(ValueError):
            sq.stretched(direction, lengths)

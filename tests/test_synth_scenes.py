"""Scene profiles: class and heading statistics, sizes, placement without overlap."""

from __future__ import annotations

import numpy as np
import pytest

from detector.synth import Scene, random_scene
from detector.synth.layout import _EGO, SIZE_STATS, footprints_overlap

CLASSES = ("Car", "Van", "Pedestrian", "Cyclist")
# documented in detector/synth/scenes.py (300 urban scenes of another seed)
DOC_SHARES = {"Car": 0.725, "Van": 0.082, "Pedestrian": 0.131, "Cyclist": 0.062}
DOC_AXIS_SHARE = 0.916
DOC_SCENES = 300
N_SCENES = 200
# the documented shares carry sampling error too: the SE of a difference of the two
SE_FACTOR = np.sqrt(1 + N_SCENES / DOC_SCENES)


@pytest.fixture(scope="module")
def urban():
    return [random_scene(np.random.default_rng([99, i]), "urban") for i in range(N_SCENES)]


def in_range(scene, r=70.0):
    return np.hypot(scene.boxes[:, 0], scene.boxes[:, 1]) <= r


def ratio_and_se(hits, totals):
    """Share sum(hits)/sum(totals) over scenes and its standard error (ratio estimator
    over independent scenes; objects within one scene are correlated)."""
    hits, totals = np.asarray(hits, float), np.asarray(totals, float)
    p = hits.sum() / totals.sum()
    resid = hits - p * totals
    se = np.sqrt(np.sum(resid ** 2) / (len(hits) * (len(hits) - 1))) / totals.mean()
    return p, se


def test_class_shares_match_documented_statistics(urban):
    totals = [in_range(s).sum() for s in urban]
    for cls in CLASSES:
        hits = [np.sum(s.classes[in_range(s)] == cls) for s in urban]
        p, se = ratio_and_se(hits, totals)
        assert abs(p - DOC_SHARES[cls]) < 3 * SE_FACTOR * se + 0.001, (cls, p, se)
    # oversampled so that most frames hold pedestrians and cyclists
    with_ped = np.mean([np.any(s.classes == "Pedestrian") for s in urban])
    with_cyc = np.mean([np.any(s.classes == "Cyclist") for s in urban])
    assert with_ped > 0.9 and with_cyc > 0.75


def test_headings_concentrate_on_the_axes_with_a_uniform_part(urban):
    hits, totals, off = [], [], 0
    for s in urban:
        yaw = s.boxes[in_range(s), 6]
        a = np.mod(yaw, np.pi / 2)
        dev = np.minimum(a, np.pi / 2 - a)
        hits.append(np.sum(dev < np.radians(10)))
        totals.append(len(yaw))
        off += np.sum(dev > np.radians(20))
    p, se = ratio_and_se(hits, totals)
    assert abs(p - DOC_AXIS_SHARE) < 3 * SE_FACTOR * se + 0.001, (p, se)
    assert p > 0.44 + 3 * se  # far more than a uniform heading law gives
    assert off > 0.02 * sum(totals)  # the uniform part exists


def test_sizes_follow_kitti_statistics(urban):
    for cls in CLASSES:
        sizes = np.concatenate([s.boxes[s.classes == cls, 3:6] for s in urban])
        mean, std, lo, hi = (np.array(v) for v in SIZE_STATS[cls])
        assert np.all(sizes >= np.array(lo) - 1e-9) and np.all(sizes <= np.array(hi) + 1e-9)
        # clipping at about 2 sigma shifts the mean by far less than 0.1 sigma
        se = std / np.sqrt(len(sizes))
        assert np.all(np.abs(sizes.mean(0) - mean) < 3 * se + 0.1 * std), cls


@pytest.mark.parametrize("profile", ["urban", "highway"])
def test_no_overlaps_objects_on_the_ground(profile):
    for i in range(6):
        s = random_scene(np.random.default_rng([7, i]), profile)
        b = s.boxes
        for k in range(len(b)):
            assert not footprints_overlap(b[k], np.delete(b, k, axis=0)).any(), (i, k)
        assert not footprints_overlap(_EGO, b).any()
        bottom = b[:, 2] - b[:, 5] / 2
        np.testing.assert_allclose(bottom, s.ground.height(b[:, 0], b[:, 1]), atol=1e-9)
        assert np.all(np.hypot(b[:, 0], b[:, 1]) <= 75.0)
        assert s.profile == profile


def test_highway_lanes_spacing_and_classes():
    lane_counts = []
    for i in range(10):
        s = random_scene(np.random.default_rng([3, i]), "highway")
        assert set(s.classes) <= {"Car", "Van"}
        c, sn = np.cos(s.ground.road_yaw), np.sin(s.ground.road_yaw)
        u = c * s.boxes[:, 0] + sn * s.boxes[:, 1]
        v = -sn * s.boxes[:, 0] + c * s.boxes[:, 1]
        rel = np.mod(s.boxes[:, 6] - s.ground.road_yaw, np.pi)
        assert np.all(np.minimum(rel, np.pi - rel) < np.radians(8))  # along the lanes
        same = np.abs(np.mod(s.boxes[:, 6] - s.ground.road_yaw + np.pi, 2 * np.pi)
                      - np.pi) < np.pi / 2
        # same-direction lanes are centred on multiples of 4 m from the ego lane (lateral
        # noise 0.35 m std); the opposite carriageway lies beyond the median
        lane = np.round(v / 4.0)
        assert np.all(np.abs(v - 4.0 * lane)[same] < 1.3)
        assert np.all(v[~same][:, None] > v[same][None, :])
        ang = np.angle(np.mean(np.exp(2j * np.pi * v[~same] / 4.0))) if np.any(~same) else 0
        lane[~same] = 100 + np.round((v[~same] - ang * 4.0 / (2 * np.pi)) / 4.0)
        for k in np.unique(lane):
            m = lane == k
            order = np.argsort(u[m])
            centre_gap = np.diff(u[m][order])
            half = s.boxes[m, 3][order] / 2
            gaps = centre_gap - half[1:] - half[:-1]
            assert np.all(gaps > 9.0), gaps.min()  # highway spacing: >= 10 m gaps
        lane_counts.append(len(np.unique(lane)))
        assert np.sum(s.boxes[:, 0] < 0) > 0 and np.sum(s.boxes[:, 0] > 0) > 0
    assert max(lane_counts) >= 5  # both carriageways


def test_footprint_overlap_golden():
    a = np.array([0.0, 0, 0, 1, 1, 1, 0])
    others = np.array([[1.5, 0, 0, 1, 1, 1, 0], [0.9, 0, 0, 1, 1, 1, 0],
                       [1.6, 0, 0, 1, 1, 1, np.pi / 4],   # corner reaches 1.6 - 0.707 > 0.5
                       [1.15, 0, 0, 1, 1, 1, np.pi / 4],  # corner at 0.443 < 0.5: overlap
                       [0.0, 0.7, 0, 3, 0.5, 1, 0.0]])
    np.testing.assert_array_equal(footprints_overlap(a, others),
                                  [False, True, False, True, True])
    assert footprints_overlap(a, others[:1], margin=0.6).tolist() == [True]
    assert footprints_overlap(a, others[:1], margin=0.4).tolist() == [False]


def test_from_boxes_and_validation():
    s = Scene.from_boxes([[10.0, 0.0, -0.98, 3.9, 1.6, 1.5, 0.0]], ["Car"], rng=3)
    assert s.n_objects == 1 and len(s.primitives()) > 5
    np.testing.assert_array_equal(s.primitives().owner[:5], 0)
    again = Scene.from_boxes([[10.0, 0.0, -0.98, 3.9, 1.6, 1.5, 0.0]], ["Car"], rng=3)
    np.testing.assert_array_equal(s.primitives().geom, again.primitives().geom)
    with pytest.raises(ValueError, match="classes"):
        Scene.from_boxes([[10.0, 0.0, -0.98, 3.9, 1.6, 1.5, 0.0]], ["Truck"])
    with pytest.raises(ValueError, match="classes"):
        Scene.from_boxes(np.zeros((2, 7)) + 1, ["Car"])
    with pytest.raises(ValueError, match="sizes"):
        Scene.from_boxes([[10.0, 0.0, -0.98, 0.0, 1.6, 1.5, 0.0]], ["Car"])
    with pytest.raises(ValueError, match="profile"):
        random_scene(np.random.default_rng(0), "rural")


def test_object_primitives_stay_inside_their_label_box():
    from detector.synth.shapes import BOX

    rng = np.random.default_rng(5)
    for cls in CLASSES:
        mean = np.array(SIZE_STATS[cls][0])
        box = np.array([5.0, -3.0, -1.0, *mean, 0.7])
        for u in (np.zeros(6), np.ones(6), rng.random(6)):
            p = Scene([box], [cls], u[None], [0.3]).primitives()
            c, s = np.cos(-box[6]), np.sin(-box[6])
            dx, dy = p.geom[:, 0] - box[0], p.geom[:, 1] - box[1]
            lx, ly = c * dx - s * dy, s * dx + c * dy
            yaw = p.geom[:, 6] - box[6]
            hx, hy = p.geom[:, 3], p.geom[:, 4]
            # the primitive's own box (its bounding box for round kinds)
            ext_x = np.abs(np.cos(yaw)) * hx + np.abs(np.sin(yaw)) * hy
            ext_y = np.abs(np.sin(yaw)) * hx + np.abs(np.cos(yaw)) * hy
            tol = 1e-6
            assert np.all(np.abs(lx) + ext_x <= box[3] / 2 + tol), cls
            assert np.all(np.abs(ly) + ext_y <= box[4] / 2 + tol), cls
            assert np.all(p.geom[:, 2] - p.geom[:, 5] >= box[2] - box[5] / 2 - tol), cls
            assert np.all(p.geom[:, 2] + p.geom[:, 5] <= box[2] + box[5] / 2 + tol), cls
            assert np.any(p.kind == BOX) or cls == "Pedestrian"


@pytest.mark.parametrize("profile", ["urban", "highway"])
def test_dense_clutter_adds_brighter_background_and_leaves_the_objects(profile):
    from detector.synth import shapes
    from detector.synth.scenes import CLUTTER_STYLES

    gain = CLUTTER_STYLES["dense"].reflectance_gain
    bikes = 0
    for i in range(6):
        first = random_scene(np.random.default_rng([5, i]), profile)
        assert first.clutter.geom.tobytes() == random_scene(
            np.random.default_rng([5, i]), profile, "first").clutter.geom.tobytes()
        dense = random_scene(np.random.default_rng([5, i]), profile, "dense")
        # the same objects where they were, the first style's clutter first (heights
        # differ: the ground is drawn after the extra clutter)
        flat = [0, 1, 3, 4, 5, 6]
        np.testing.assert_array_equal(dense.boxes[:, flat], first.boxes[:, flat])
        n = len(first.clutter.kind)
        assert len(dense.clutter.kind) > n
        np.testing.assert_array_equal(dense.clutter.geom[:n, flat], first.clutter.geom[:, flat])
        retro = np.isin(first.clutter.material, shapes.RETROREFLECTIVE)
        np.testing.assert_allclose(dense.clutter.reflectance[:n],
                                   np.where(retro, first.clutter.reflectance,
                                            np.minimum(first.clutter.reflectance * gain, 1)))
        # the extra clutter's footprints stay clear of every labelled object
        g = dense.clutter.geom[n:]
        extra = np.c_[g[:, :3], 2 * g[:, 3:6], g[:, 6]]
        low = g[:, 2] - g[:, 5] < dense.boxes[:, 2].max(initial=0) + 1.0  # crowns excepted
        for b in extra[low]:
            assert not footprints_overlap(b, dense.boxes).any()
        bikes += int(np.sum((dense.clutter.material[n:] == shapes.TIRE)
                            & (dense.clutter.kind[n:] == shapes.ELLIPSOID))) // 2
    if profile == "urban":
        assert bikes >= 1  # parked bicycles among the pavement clutter


def test_clutter_styles_by_name():
    from detector.synth.scenes import ClutterStyle, get_clutter_style

    assert get_clutter_style("first") == ClutterStyle()
    with pytest.raises(ValueError, match="clutter must be one of first, dense"):
        random_scene(np.random.default_rng(0), "urban", "sparse")
    with pytest.raises(ValueError, match="bicycles"):
        ClutterStyle("x", bicycles=2.0)
    with pytest.raises(ValueError, match="pavement_spacing"):
        ClutterStyle("x", pavement_spacing=(3.0, 1.0))

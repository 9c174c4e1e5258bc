"""The synthetic lidar's ray caster: analytic intersections, culling, occlusion,
reflectance and ring structure, and a comparison with the real KITTI fixture scans."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detector.synth import LidarConfig, LidarSimulator, Scene, random_scene
from detector.synth.lidar import GROUND, Ground, intersect
from detector.synth.shapes import BOX, CLUTTER, CYLINDER, ELLIPSOID, Primitives

FIXTURES = Path(__file__).parent / "data" / "kitti" / "training" / "velodyne"
FAST_IDEAL = LidarConfig.fast().ideal()


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ----------------------------------------------------------------- analytic intersections

def test_box_hit_at_face_distance_and_incidence():
    # box centred at x=10, half extents 1 x 2 x 0.5, not turned: the +x ray enters at 9
    geom = [10.0, 0.0, 0.0, 1.0, 2.0, 0.5, 0.0]
    a = np.radians(20.0)
    dirs = unit([[1, 0, 0], [np.cos(a), np.sin(a), 0], [0, 1, 0], [-1, 0, 0]])
    tn, tf, cos = intersect(BOX, geom, dirs)
    assert tn[0] == pytest.approx(9.0) and tf[0] == pytest.approx(11.0)
    assert cos[0] == pytest.approx(1.0)
    assert np.isinf(tn[1])  # y at x=9 is 9 tan 20 = 3.3 > 2: passes beside the box
    assert np.isinf(tn[2]) and np.isinf(tn[3])


def test_box_oblique_hit_inside_face():
    geom = [10.0, 0.0, 0.0, 1.0, 2.0, 0.5, 0.0]
    a = np.radians(10.0)  # y at x=9 is 1.59 < 2: hits the -x face
    tn, _, cos = intersect(BOX, geom, unit([[np.cos(a), np.sin(a), 0]]))
    assert tn[0] == pytest.approx(9.0 / np.cos(a))
    assert cos[0] == pytest.approx(np.cos(a))


def test_turned_box_corner_distance():
    # a 2 x 2 box turned by 45 deg presents its corner at distance 10 - sqrt(2)
    geom = [10.0, 0.0, 0.0, 1.0, 1.0, 1.0, np.pi / 4]
    tn, _, _ = intersect(BOX, geom, unit([[1, 0, 0]]))
    assert tn[0] == pytest.approx(10.0 - np.sqrt(2.0))


def test_cylinder_side_and_cap():
    geom = [0.0, 5.0, 0.0, 0.5, 0.5, 1.0, 0.0]  # radius 0.5 at y=5, z in [-1, 1]
    tn, tf, cos = intersect(CYLINDER, geom, unit([[0, 1, 0], [0.3, 1, 0]]))
    assert tn[0] == pytest.approx(4.5) and tf[0] == pytest.approx(5.5)
    assert cos[0] == pytest.approx(1.0)
    # ray direction (0.3, 1): closest approach 5*0.3/sqrt(1.09)=1.44 > 0.5: miss
    assert np.isinf(tn[1])
    # a steep ray hits the top cap of a cylinder below the sensor
    low = [3.0, 0.0, -3.0, 1.0, 1.0, 1.0, 0.0]  # top cap at z=-2, x in [2, 4]
    d = unit([[3.0, 0.0, -2.0]])
    tn, _, cos = intersect(CYLINDER, low, d)
    assert tn[0] == pytest.approx(np.sqrt(13.0))
    assert cos[0] == pytest.approx(2.0 / np.sqrt(13.0))


def test_sphere_and_ellipsoid_distances():
    d = unit([[1, 0, 0], [0, 0, 1]])
    tn, tf, cos = intersect(ELLIPSOID, [6.0, 0, 0, 1.5, 1.5, 1.5, 0.0], d)
    assert tn[0] == pytest.approx(4.5) and tf[0] == pytest.approx(7.5)
    assert cos[0] == pytest.approx(1.0) and np.isinf(tn[1])
    # an ellipsoid with semi-axis 2 along its own x, turned by 90 deg: along sensor y
    tn, _, _ = intersect(ELLIPSOID, [0.0, 8.0, 0.0, 2.0, 0.5, 0.5, np.pi / 2], unit([[0, 1, 0]]))
    assert tn[0] == pytest.approx(6.0)


def test_ray_starting_inside_is_no_hit():
    tn, _, _ = intersect(BOX, [0, 0, 0, 1, 1, 1, 0.3], unit([[1, 0.2, 0.1]]))
    assert np.isinf(tn[0])


# -------------------------------------------------------------------------- scans

def wall_scene(x=10.0):
    wall = Primitives(np.array([BOX]), np.array([[x + 0.5, 0.0, 0.0, 0.5, 3.0, 3.0, 0.0]]),
                      np.array([CLUTTER]), np.array([8]), np.array([0.4]), np.array([0.0]))
    return Scene.from_boxes(np.zeros((0, 7)), [], clutter=wall)


def test_scan_of_a_wall_lies_on_its_face():
    res = LidarSimulator(FAST_IDEAL).cast(wall_scene(10.0), np.random.default_rng(0))
    on_wall = res.owner == CLUTTER
    assert on_wall.sum() > 100
    np.testing.assert_allclose(res.points[on_wall, 0], 10.0, atol=1e-4)
    assert np.all(np.abs(res.points[on_wall, 1]) <= 3.0 + 1e-4)
    ground = res.owner == GROUND
    np.testing.assert_allclose(res.points[ground, 2], -1.73, atol=1e-4)
    # nothing beyond the wall in its shadow
    shadow = (np.abs(np.arctan2(res.points[:, 1], res.points[:, 0])) < np.arctan(3.0 / 11.0))
    shadow &= np.arctan2(res.points[:, 2], np.hypot(res.points[:, 0], res.points[:, 1])) > \
        np.arctan2(-1.73, 10.0) + 0.01
    assert np.all(res.points[shadow, 0] <= 10.0 + 1e-4)


def test_culling_matches_brute_force():
    """Every ray against every primitive, objects all around (azimuth wrap at +-pi)."""
    boxes = np.array([[8.0, 0.3, -0.98, 3.9, 1.6, 1.5, 0.2],
                      [-12.0, -0.2, -0.98, 4.2, 1.7, 1.5, 1.5],   # straddles azimuth pi
                      [0.5, 6.0, -0.85, 0.8, 0.6, 1.75, 0.0],
                      [3.0, -25.0, -0.86, 1.8, 0.6, 1.7, -0.7]])
    scene = Scene.from_boxes(boxes, ["Car", "Van", "Pedestrian", "Cyclist"], rng=1)
    sim = LidarSimulator(FAST_IDEAL)
    res = sim.cast(scene, np.random.default_rng(3))
    _, _, _, dirs = sim._rays(np.random.default_rng(3))
    prims = scene.primitives()
    t_opaque = np.full(len(dirs), np.inf)
    t_glass = np.full(len(dirs), np.inf)
    for m in range(len(prims)):
        t = intersect(int(prims.kind[m]), prims.geom[m], dirs)[0]
        if prims.transmit[m] == 0:
            t_opaque = np.minimum(t_opaque, t)
        else:
            t_glass = np.minimum(t_glass, t)
    rng_pts = np.linalg.norm(res.points[:, :3].astype(np.float64), axis=1)
    obj = res.owner >= 0
    # no object return lies behind the nearest opaque surface of its ray
    assert np.all(rng_pts[obj] <= t_opaque[res.ray[obj]] + 1e-4)
    # every ray whose nearest surface is opaque returns exactly there
    clear = np.flatnonzero(np.isfinite(t_opaque) & (t_opaque < t_glass))
    got = np.full(len(dirs), np.nan)
    got[res.ray] = rng_pts
    assert len(clear) > 500
    np.testing.assert_allclose(got[clear], t_opaque[clear], atol=1e-4)
    for i in range(4):
        assert res.n_points[i] > 5, i


def test_occluded_object_gets_fewer_points_and_higher_level():
    from detector.synth.labels import occlusion_levels

    front = [8.0, 0.0, -0.98, 4.0, 1.7, 1.5, 0.0]
    back = [15.0, 0.5, -0.98, 4.0, 1.7, 1.5, 0.0]
    u = np.full((2, 6), 0.5)
    sim = LidarSimulator(FAST_IDEAL)
    alone = sim.cast(Scene([back], ["Car"], u[:1], [0.3]), np.random.default_rng(0))
    both = sim.cast(Scene([front, back], ["Car", "Car"], u, [0.3, 0.3]),
                    np.random.default_rng(0))
    assert both.n_points[1] < 0.5 * alone.n_points[0]
    lv_alone = occlusion_levels(alone.reach, alone.blocked, alone.n_points)
    lv_both = occlusion_levels(both.reach, both.blocked, both.n_points)
    assert lv_alone[0] == 0 and lv_both[0] == 0
    assert lv_both[1] >= 1
    assert both.reach[1] == alone.reach[0]  # the same rays meet it; more are blocked


def test_reflectance_range_dtype_and_rings():
    cfg = LidarConfig.fast()
    res = LidarSimulator(cfg).cast(random_scene(np.random.default_rng(4), "urban"),
                                   np.random.default_rng(5))
    p = res.points
    assert p.dtype == np.float32 and p.shape[1] == 4
    assert np.all((p[:, 3] >= 0) & (p[:, 3] <= 1))
    np.testing.assert_allclose(p[:, 3] * 100, np.round(p[:, 3] * 100), atol=1e-3)
    assert set(np.unique(res.beam)) == set(range(cfg.n_beams))
    counts = np.bincount(res.beam)
    assert counts.max() <= cfg.n_columns
    # within a ring the azimuth rises in steps of the configured resolution
    ring = p[res.beam == 20]
    az = np.unwrap(np.arctan2(ring[:, 1], ring[:, 0]))
    assert np.all(np.diff(az) > 0)
    assert np.degrees(np.median(np.diff(az))) == pytest.approx(cfg.azimuth_step_deg, rel=0.05)
    np.testing.assert_allclose(np.sort(np.unique(res.beam)), np.arange(cfg.n_beams))


def test_default_geometry_and_validation():
    cfg = LidarConfig()
    el = cfg.elevations_deg
    assert cfg.n_columns == 2083 and len(el) == 64
    assert el[0] == pytest.approx(2.0) and el[-1] == pytest.approx(-24.9)
    assert np.all(np.diff(el) < 0)
    with pytest.raises(ValueError, match="n_beams"):
        LidarConfig(n_beams=0)
    with pytest.raises(ValueError, match="dropout_rate"):
        LidarConfig(dropout_rate=(0.5, 0.1))
    with pytest.raises(ValueError, match="azimuth_step_deg"):
        LidarConfig(azimuth_step_deg=0.0)
    with pytest.raises(ValueError, match="z0"):
        Ground(z0=1.0)
    with pytest.raises(ValueError, match="rng"):
        LidarSimulator(cfg).scan(wall_scene(), 0)


def test_sloped_ground_points_lie_on_the_plane():
    g = Ground(z0=-1.8, slope=(0.03, -0.02))
    scene = Scene.from_boxes(np.zeros((0, 7)), [], ground=g)
    pts, owner = LidarSimulator(FAST_IDEAL).scan(scene, np.random.default_rng(0))
    assert np.all(owner == GROUND) and len(pts) > 1000
    np.testing.assert_allclose(pts[:, 2], g.height(pts[:, 0], pts[:, 1]), atol=1e-3)


def test_randomised_sensor_differs_between_scans_and_repeats_per_seed():
    scene = random_scene(np.random.default_rng(8), "highway")
    sim = LidarSimulator(LidarConfig.fast())
    a = sim.scan(scene, np.random.default_rng(1))[0]
    b = sim.scan(scene, np.random.default_rng(1))[0]
    c = sim.scan(scene, np.random.default_rng(2))[0]
    np.testing.assert_array_equal(a, b)
    assert len(a) != len(c) or not np.array_equal(a, c)


def test_synthetic_scan_resembles_real_kitti_scans():
    """Default geometry against the two real fixture scans: point count within a factor
    1.5, the same ring count, most rings nearly full, KITTI-like reflectance."""
    real = [np.fromfile(f, dtype="<f4").reshape(-1, 4) for f in sorted(FIXTURES.glob("*.bin"))]
    assert len(real) == 2
    res = LidarSimulator(LidarConfig()).cast(random_scene(np.random.default_rng(11), "urban"),
                                             np.random.default_rng(12))
    n_real = np.mean([len(r) for r in real])
    assert n_real / 1.5 < len(res.points) < n_real * 1.5
    counts = np.bincount(res.beam, minlength=64)
    assert len(counts) == 64
    assert np.median(counts) > 0.8 * 2083  # real scans: about 1850-2000 of 2083
    # reflectance is randomised per scan: the real medians (0.30, 0.26) lie inside the
    # spread of synthetic scans, and the typical synthetic scan is close to them
    med_real = [np.median(r[:, 3]) for r in real]
    sim = LidarSimulator(LidarConfig.fast())
    meds, zero_far = [], []
    for i in range(16):
        rng = np.random.default_rng([13, i])
        p = sim.scan(random_scene(rng, "urban" if i % 2 else "highway"), rng)[0]
        meds.append(np.median(p[:, 3]))
        far = np.linalg.norm(p[:, :3], axis=1) > 40
        zero_far.append(np.mean(p[far, 3] == 0))
    assert min(meds) < min(med_real) and max(meds) > max(med_real)
    assert abs(np.median(meds) - np.mean(med_real)) < 0.06
    assert np.median(zero_far) > 0.4  # real: 0.59 and 0.70 of returns beyond 40 m read 0


def test_number_plates_are_brighter_than_paint():
    box = np.array([8.0, 0.0, -0.98, 4.0, 1.7, 1.5, 0.0])  # rear face towards the sensor
    scene = Scene([box], ["Car"], np.full((1, 6), 0.5), [0.2])
    res = LidarSimulator(LidarConfig()).cast(scene, np.random.default_rng(6))
    p = res.points[res.owner == 0]
    plate_z = box[2] - box[5] / 2 + 0.19 + 0.2 + 0.075  # shape parameters all 0.5
    on_plate = (np.abs(p[:, 1]) < 0.24) & (np.abs(p[:, 2] - plate_z) < 0.05)
    on_plate &= p[:, 0] < box[0] - box[3] / 2 + 0.05
    assert on_plate.sum() >= 5
    assert np.median(p[on_plate, 3]) > 0.6 > np.median(p[~on_plate, 3])


def test_dropouts_remove_a_few_returns():
    ideal = LidarSimulator(FAST_IDEAL).cast(wall_scene(10.0), np.random.default_rng(0))
    noisy = LidarSimulator(LidarConfig.fast()).cast(wall_scene(10.0), np.random.default_rng(0))
    n_ideal = np.sum(ideal.owner == CLUTTER)
    n_noisy = np.sum(noisy.owner == CLUTTER)
    # random drop-out at most 6 % (times a per-beam log-normal) plus some grazing losses
    assert 0.75 * n_ideal < n_noisy < n_ideal


def test_points_on_the_real_pedestrian_match_the_simulated_one():
    """The unoccluded pedestrian of fixture 000000 (8.9 m, 377 returns inside its label
    box) against the same box scanned by the simulator: within a factor 1.5."""
    from detector.kitti import objects_to_velo_boxes, points_in_boxes, read_calib, read_labels

    root = FIXTURES.parent
    objs = [o for o in read_labels(root / "label_2" / "000000.txt") if o.type == "Pedestrian"]
    box = objects_to_velo_boxes(objs, read_calib(root / "calib" / "000000.txt"))
    real = points_in_boxes(np.fromfile(FIXTURES / "000000.bin", dtype="<f4").reshape(-1, 4),
                           box).sum()
    assert real == 377
    sim = LidarSimulator(LidarConfig())
    counts = [sim.cast(Scene.from_boxes(box, ["Pedestrian"], rng=s),
                       np.random.default_rng(s)).n_points[0] for s in range(5)]
    assert real / 1.5 < np.mean(counts) < real * 1.5

"""Detector perception: simulated 360-degree scans of highway scenes through the detector."""

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("torch")

from sim_harness.config import DetectorSettings, EnvConfig, SimConfig, default_config  # noqa: E402
from sim_harness.env_adapter import Scene  # noqa: E402
from sim_harness.episode import run_episode  # noqa: E402
from sim_harness.perception import make_perception  # noqa: E402


def _scene(ego_yaw: float) -> Scene:
    # cars ahead and behind in the ego lane and beside it; road frame, y to the left
    xy = np.array([[215.0, 0.0], [228.0, -4.0], [184.0, 0.0], [195.0, 4.0]])
    return Scene(time=0.0, ids=np.array([7, 3, 11, 5]), xy=xy, yaw=np.zeros(4),
                 length=np.array([3.9, 4.2, 3.7, 4.0]), width=np.array([1.6, 1.7, 1.6, 1.65]),
                 velocity=np.column_stack([np.full(4, 20.0), np.zeros(4)]),
                 ego=np.array([200.0, 0.0, ego_yaw, 20.0]), ego_length=5.0, ego_width=2.0,
                 lanes_y=np.array([4.0, 0.0, -4.0]), lane_width=4.0, crashed=False)


@pytest.mark.parametrize("ego_yaw", [0.0, 0.08])
def test_finds_cars_ahead_and_behind_in_the_road_frame(ego_yaw):
    cfg = SimConfig(perception="detector", detector=DetectorSettings(passes=3))
    perception = make_perception(cfg)
    sc = _scene(ego_yaw)
    d = perception.detect(sc, np.random.default_rng(0))
    found = set(d.ids[d.ids >= 0].tolist())
    assert {7, 11, 5} <= found  # within 16 m, in front, behind and beside
    for vid, xy in zip(sc.ids, sc.xy):
        k = np.flatnonzero(d.ids == vid)
        if k.size:  # matched ones lie where the car is, in the road frame
            assert np.hypot(*(d.mean[k[0], :2] - xy)) < 1.0
            yaw = 0.5 * np.arctan2(d.mean[k[0], 4], d.mean[k[0], 5])
            assert abs(np.sin(yaw)) < 0.15  # road-aligned, whatever the ego's yaw
    assert d.cov.shape == (len(d), 6, 6)
    assert np.all(np.linalg.eigvalsh(d.cov) > -1e-9)
    assert d.frame == "road" and np.allclose(d.origin, sc.ego[:2])  # the sensor is the ego
    assert set(perception.timings) == {"scan", "gridmap", "detector"}


def test_same_rng_same_detections_whatever_torch_state():
    import torch

    perception = make_perception(SimConfig(perception="detector",
                                           detector=DetectorSettings(passes=4)))
    runs = []
    for torch_seed in (1, 2):
        perception._look_seed = None
        torch.manual_seed(torch_seed)
        before = torch.random.get_rng_state()
        runs.append(perception.detect(_scene(0.0), np.random.default_rng(5)))
        assert torch.equal(torch.random.get_rng_state(), before)  # caller's state kept
    np.testing.assert_array_equal(runs[0].mean, runs[1].mean)
    np.testing.assert_array_equal(runs[0].cov, runs[1].cov)


def test_vehicle_looks_stay_fixed_over_an_episode():
    perception = make_perception(SimConfig(perception="detector",
                                           detector=DetectorSettings(passes=1)))
    rng = np.random.default_rng(1)
    a = perception._scene(_scene(0.0), rng)
    b = perception._scene(_scene(0.0), rng)
    np.testing.assert_array_equal(a.shape_params, b.shape_params)
    np.testing.assert_array_equal(a.reflectance, b.reflectance)


def test_detector_episode_with_the_calibrated_hull():
    base = default_config()
    cfg = replace(base, perception="detector",
                  env=EnvConfig(vehicles=4, duration=1.2, vehicle_size="kitti"),
                  detector=DetectorSettings(passes=2),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    r = run_episode(cfg, 0)
    from sim_harness.sweep import rows_to_csv

    assert rows_to_csv([run_episode(cfg, 0).row]) == rows_to_csv([r.row])  # same seed
    assert r.row["perception"] == "detector" and r.row["hull"] == "calibrated"
    assert r.row["calibrated_on"] == "detector"  # the detector's own calibration
    assert r.row["steps"] == 7 and r.row["faults_exception"] == 0
    for stage in ("scan", "gridmap", "detector"):
        assert 0 < r.timings[stage] <= r.timings["perceive"]


def test_bad_detector_settings_name_the_field():
    with pytest.raises(ValueError, match="passes"):
        DetectorSettings(passes=0)
    with pytest.raises(ValueError, match="lidar"):
        DetectorSettings(lidar="sparse")


def test_kitti_vehicle_sizes_are_drawn_per_vehicle_and_seeded():
    from sim_harness.env_adapter import HighwayAdapter

    def sizes(seed):
        ad = HighwayAdapter(EnvConfig(vehicles=30, duration=1.0, vehicle_size="kitti"),
                            ego="idm")
        sc = ad.reset(seed)
        ad.close()
        return sc.length, sc.width, sc.ego_length

    length, width, ego_length = sizes(4)
    assert ego_length == 5.0  # the ego keeps highway-env's size
    assert np.all((length >= 2.8) & (length <= 5.2)) and np.all((width >= 1.35) & (width <= 2.0))
    # the sample mean of n clipped normals lies within 4 standard errors of 3.88 m
    assert abs(length.mean() - 3.88) < 4 * 0.43 / np.sqrt(length.size)
    assert len(np.unique(length)) == length.size
    np.testing.assert_array_equal(sizes(4)[0], length)


def test_evidence_filter_acts_in_the_harness_path():
    """The harness's detections are those of ``detect_grid`` on the same grid that hold
    ``settings.min_points`` returns off the ground; a filter no detection can pass
    leaves none (the harness once skipped it)."""
    from detector.evidence import nonground_point_counts

    cfg = SimConfig(perception="detector", detector=DetectorSettings(passes=1))
    perception = make_perception(cfg)
    det = perception.detector
    sc = _scene(0.0)
    kept = perception.detect(sc, np.random.default_rng(3))
    assert len(kept) >= 3
    # the same scan, grid and MC draw, unfiltered
    import torch

    perception._look_seed = None
    rng = np.random.default_rng(3)
    points, _ = perception.lidar.scan(perception._scene(sc, rng), rng)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(rng.integers(2**62)))
        raw = det.detect_grid(det.grid(points, perception.spec), 1, None, perception.spec)
    raw = raw.select(np.flatnonzero(raw.scores >= cfg.detector.min_score))
    counts = nonground_point_counts(points, raw.boxes, perception.spec)
    assert det.settings.min_points > 0
    assert len(kept) == int(np.sum(counts >= det.settings.min_points))
    old = det.settings.min_points
    try:
        det.settings.min_points = 10**9
        assert len(perception.detect(sc, np.random.default_rng(3))) == 0
    finally:
        det.settings.min_points = old

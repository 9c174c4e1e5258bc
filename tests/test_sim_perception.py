"""Perception modes: oracle exactness, noise statistics, misses, false positives, faults."""

import numpy as np
import pytest

from sim_harness.config import FaultConfig, NoiseConfig, SimConfig
from sim_harness.env_adapter import Scene
from sim_harness.faults import FaultCounts, FaultInjector, guarded_detect
from sim_harness.perception import (
    NoisePerception,
    OraclePerception,
)


def _scene(n=4, spacing=10.0):
    x = 100.0 + spacing * np.arange(1, n + 1)
    return Scene(time=0.0, ids=np.arange(n), xy=np.column_stack([x, np.zeros(n)]),
                 yaw=np.full(n, 0.1), length=np.full(n, 5.0), width=np.full(n, 2.0),
                 velocity=np.column_stack([np.full(n, 20.0), np.zeros(n)]),
                 ego=np.array([100.0, 0.0, 0.0, 20.0]), ego_length=5.0, ego_width=2.0,
                 lanes_y=np.array([0.0, -4.0, -8.0]), lane_width=4.0, crashed=False)


def test_oracle_is_exact_with_zero_variance():
    sc = _scene()
    d = OraclePerception().detect(sc, np.random.default_rng(0))
    np.testing.assert_allclose(d.mean[:, :2], sc.xy)
    np.testing.assert_allclose(d.mean[:, 2:4], np.log([[5.0, 2.0]] * 4))
    np.testing.assert_allclose(d.mean[:, 4], np.sin(0.2))
    np.testing.assert_allclose(d.mean[:, 5], np.cos(0.2))
    assert np.all(d.cov == 0.0) and d.ids.tolist() == [0, 1, 2, 3]
    assert d.frame == "road" and d.origin.tolist() == [100.0, 0.0]
    np.testing.assert_allclose(d.heading, 0.1)  # the direction of travel is kept
    far = OraclePerception(range_m=25.0).detect(sc, np.random.default_rng(0))
    assert far.ids.tolist() == [0, 1]


@pytest.mark.parametrize("miscal", [1.0, 2.0])
def test_noise_std_over_reported_std_is_the_miscalibration(miscal):
    cfg = NoiseConfig(miscalibration=miscal, miss_prob0=0.0, miss_prob_slope=0.0,
                      false_positives=0.0)
    per = NoisePerception(cfg)
    sc = _scene(n=4, spacing=15.0)
    rng = np.random.default_rng(1)
    z = []
    for _ in range(500):
        d = per.detect(sc, rng)
        zx = (d.mean[:, 0] - sc.xy[d.ids, 0]) / np.sqrt(d.cov[:, 0, 0])
        zy = (d.mean[:, 1] - sc.xy[d.ids, 1]) / np.sqrt(d.cov[:, 1, 1])
        zl = (d.mean[:, 2] - np.log(5.0)) / np.sqrt(d.cov[:, 2, 2])
        z.append(np.concatenate([zx, zy, zl]))
    z = np.concatenate(z)
    n = z.size
    # std of a normal sample's std is about sigma / sqrt(2 n)
    assert abs(z.std() - miscal) < 3 * miscal / np.sqrt(2 * n)
    assert abs(z.mean()) < 3 * miscal / np.sqrt(n)


def test_reported_std_grows_with_distance():
    per = NoisePerception(NoiseConfig())
    sp, sy, se = per.stds(np.array([0.0, 50.0]))
    assert sp[1] > sp[0] and sy[1] > sy[0] and se[1] > se[0]
    assert sp[0] == pytest.approx(NoiseConfig().pos_std0)


def test_misses_and_false_positives_rates():
    cfg = NoiseConfig(miss_prob0=0.2, miss_prob_slope=0.0, false_positives=0.5)
    per = NoisePerception(cfg)
    sc = _scene(n=5)
    rng = np.random.default_rng(2)
    n_frames = 2000
    hits = fps = 0
    for _ in range(n_frames):
        d = per.detect(sc, rng)
        hits += int(np.sum(d.ids >= 0))
        fps += int(np.sum(d.ids < 0))
    p_hat = hits / (5 * n_frames)
    assert abs(p_hat - 0.8) < 3 * np.sqrt(0.8 * 0.2 / (5 * n_frames))
    assert abs(fps / n_frames - 0.5) < 3 * np.sqrt(0.5 / n_frames)


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="miscalibration"):
        NoiseConfig(miscalibration=0.0)
    with pytest.raises(ValueError, match="perception"):
        SimConfig(perception="lidar")
    with pytest.raises(ValueError, match="empty"):
        FaultConfig(empty=1.5)


def test_faults_are_handled_and_counted():
    sc = _scene()
    counts = FaultCounts()
    per = FaultInjector(OraclePerception(), FaultConfig(empty=0.2, nan=0.2, exception=0.2),
                        np.random.default_rng(3))
    degraded = 0
    for _ in range(200):
        d, bad = guarded_detect(per, sc, np.random.default_rng(0), counts)
        assert np.isfinite(d.mean).all() and np.isfinite(d.cov).all()
        degraded += bad
    c = counts.counts
    assert c["empty"] > 0 and c["nan"] > 0 and c["exception"] > 0
    assert degraded == c["empty"] + c["nan"] + c["exception"]


def test_a_nan_fault_drops_one_detection_and_keeps_the_rest():
    sc = _scene()
    counts = FaultCounts()
    per = FaultInjector(OraclePerception(), FaultConfig(nan=1.0), np.random.default_rng(5))
    d, bad = guarded_detect(per, sc, np.random.default_rng(0), counts)
    assert bad and counts.counts["nan"] == 1 and len(d) == len(sc) - 1
    assert set(d.ids.tolist()) < set(sc.ids.tolist())


def test_detections_equal_from_pose_box_by_box():
    """The vectorised road boxes are UncertainBox.from_pose one by one (log-extent std
    given as sigma_log: from_pose's std_length with the same sigma_log)."""
    from sim_harness.perception import road_boxes
    from uncertain_objects import UncertainBox

    sc = _scene()
    rng = np.random.default_rng(6)
    n = len(sc)
    sp, sy, se = rng.uniform(0.1, 0.5, n), rng.uniform(0.01, 0.1, n), rng.uniform(0.01, 0.1, n)
    d = road_boxes(sc, sc.xy[:, 0], sc.xy[:, 1], sc.yaw, sc.length, sc.width, sc.ids, sp, sy, se)
    for i in range(n):
        std_l = sc.length[i] * np.sqrt(np.expm1(se[i] ** 2))
        std_w = sc.width[i] * np.sqrt(np.expm1(se[i] ** 2))
        b = UncertainBox.from_pose(sc.xy[i, 0], sc.xy[i, 1], sc.yaw[i], sc.length[i],
                                   sc.width[i], sp[i], sp[i], sy[i], std_l, std_w)
        np.testing.assert_allclose(d.mean[i], b.mean, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(d.cov[i], b.cov, rtol=1e-9, atol=1e-15)

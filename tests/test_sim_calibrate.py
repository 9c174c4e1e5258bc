"""The calibrated hull: a calibrator fitted on held-out noise frames recovers the variance."""

from dataclasses import replace

import numpy as np
import pytest

from sim_harness.calibrate import fit_calibration
from sim_harness.config import EnvConfig, default_config
from sim_harness.episode import run_episode
from uncertain_objects import UncertainBoxes


@pytest.mark.parametrize("miscal", [1.0, 2.0])
def test_variance_scale_is_the_squared_miscalibration(miscal):
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=10.0),
                  noise=replace(base.noise, miscalibration=miscal),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    cal = fit_calibration(cfg, frames=40)
    fit = cal.for_label("Car")
    # position group: real variance over reported variance = miscal^2, within 3 SE
    assert abs(fit.scales[0] - miscal ** 2) < 3 * fit.scale_se[0] + 0.05 * miscal ** 2
    assert 0.0 < cal.level(0.9, "Car") < 1.0
    assert cal.distance_bins == (20.0, 40.0)
    mean = np.array([[10.0, 0.0, np.log(5.0), np.log(2.0), 0.0, 1.0]])
    cov = np.diag([0.01, 0.01, 0.001, 0.001, 0.001, 0.001])[None]
    np.testing.assert_allclose(cal.apply(UncertainBoxes(mean, cov=cov)).cov[0, 0, 0],
                               0.01 * fit.scales[0])


def test_calibrated_levels_use_the_sensor_origin_the_boxes_carry():
    """Boxes far down the road but near the ego (their sensor origin) get the near bin's
    level, the same as the same boxes in the ego-centred frame."""
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=10.0),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    cal = fit_calibration(cfg, frames=40)
    near = UncertainBoxes.from_poses([10.0, 50.0], [0.0, 0.0], 0.0, 5.0, 2.0, std_x=0.3,
                                     std_y=0.3)
    road = near.transform((200.0, -4.0, 0.0), frame="road")
    np.testing.assert_array_equal(cal.levels(road, 0.9), cal.levels(near, 0.9))
    assert cal.levels(near, 0.9)[0] == cal.level(0.9, "Car", 10.0)


def test_calibrated_episode_runs_and_reports_nominal_p():
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=6, duration=3.0),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    row = run_episode(cfg, 0).row
    assert row["hull"] == "calibrated" and row["p"] == 0.9 and row["steps"] == 16
    assert row["calibrated_on"] == "cruise"  # its horizon calibration's traffic
    assert run_episode(replace(cfg, planner=replace(cfg.planner, hull="joint")),
                       0).row["calibrated_on"] == ""


def test_calibrated_detections_make_the_filter_consistent():
    # detections of a car at 20 m/s whose real position noise is twice the reported
    # (miscalibration 2): the filter fed them as reported is overconfident (position
    # NEES well above its 2 degrees of freedom); fed them through the detection
    # calibrator it is consistent. Only the calibrated method with the option gets one.
    from sim_harness.calibrate import calibrated, detection_calibrator
    from sim_harness.config import TrackerConfig
    from sim_harness.tracker import Tracker
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=10.0),
                  noise=replace(base.noise, miscalibration=2.0),
                  planner=replace(base.planner, hull="calibrated", p=0.9),
                  tracker=replace(base.tracker, calibrate_detections=True))
    cal = detection_calibrator(cfg)
    assert cal is not None
    assert detection_calibrator(replace(cfg, tracker=base.tracker)) is None
    assert detection_calibrator(replace(cfg, perception="oracle")) is None
    assert detection_calibrator(replace(cfg, policy="idm")) is None
    # the horizon calibration's key drops the hull method; its held-out episodes must
    # still see calibrated detections, or the calibrated hulls would be fitted on tracks
    # unlike the ones they are applied to
    from sim_harness.horizon_calibration import calibration_key
    assert detection_calibrator(calibration_key(cfg)) is not None
    none = UncertainBoxes(np.zeros((0, 6)), frame="road")
    assert calibrated(cal, none) is none and calibrated(None, none) is none
    reported, real = 0.2, 0.4
    nees = {True: [], False: []}
    for seed in range(3):
        for use in (True, False):
            rng = np.random.default_rng(seed)
            tracker = Tracker(TrackerConfig())
            tracker.velocity_prior = np.array([20.0, 0.0])
            for k in range(100):
                truth = np.array([30.0 + 4.0 * k, 0.0])
                z = truth + real * rng.standard_normal(2)
                mean = np.array([[*z, np.log(4.5), np.log(1.9), 0.0, 1.0]])
                cov = np.diag([reported ** 2] * 2 + [1e-3] * 4)[None]
                dets = UncertainBoxes(mean, cov=cov, labels=["Car"], frame="road")
                tracker.step(calibrated(cal if use else None, dets), 0.2 if k else 0.0)
                if k >= 20 and len(tracker.tracks) == 1:
                    e = tracker.tracks.x[0, :2] - truth
                    nees[use].append(float(e @ np.linalg.solve(tracker.tracks.P[0, :2, :2], e)))
    assert len(nees[True]) == 3 * 80
    # a consistent filter's NEES is chi2(2): mean 2, std 2. Successive frames' errors are
    # correlated, so the mean's standard error is taken over the effective sample size
    # n / (1 + 2 sum of the lag-1..10 autocorrelations), each seed's run apart
    cal, raw = np.array(nees[True]).reshape(3, 80), np.array(nees[False])
    x = cal - cal.mean(axis=1, keepdims=True)
    rho = [np.sum(x[:, k:] * x[:, :-k]) / np.sum(x * x) for k in range(1, 11)]
    n_eff = cal.size / (1.0 + 2.0 * max(float(np.sum(rho)), 0.0))
    se = 2.0 / np.sqrt(n_eff)
    assert abs(cal.mean() - 2.0) < 3.0 * se, (cal.mean(), se)
    # the filter fed the reported noise is overconfident beyond that spread
    assert raw.mean() - 2.0 > 3.0 * se * np.sqrt(cal.size / raw.size), (raw.mean(), se)

"""The calibrated hull: a calibrator fitted on held-out noise frames recovers the variance."""

from dataclasses import replace

import numpy as np
import pytest

from sim_harness.calibrate import fit_calibration
from sim_harness.config import EnvConfig, default_config
from sim_harness.episode import run_episode


@pytest.mark.parametrize("miscal", [1.0, 2.0])
def test_variance_scale_is_the_squared_miscalibration(miscal):
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=10.0),
                  noise=replace(base.noise, miscalibration=miscal),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    cal = fit_calibration(cfg, frames=40)
    fit = cal.calibrator.for_label("Car")
    # position group: real variance over reported variance = miscal^2, within 3 SE
    assert abs(fit.scales[0] - miscal ** 2) < 3 * fit.scale_se[0] + 0.05 * miscal ** 2
    assert 0.0 < cal.level < 1.0
    mean = np.array([[10.0, 0.0, np.log(5.0), np.log(2.0), 0.0, 1.0]])
    cov = np.diag([0.01, 0.01, 0.001, 0.001, 0.001, 0.001])[None]
    np.testing.assert_allclose(cal.apply(mean, cov)[0, 0, 0], 0.01 * fit.scales[0])


def test_calibrated_episode_runs_and_reports_nominal_p():
    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=6, duration=3.0),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    row = run_episode(cfg, 0).row
    assert row["hull"] == "calibrated" and row["p"] == 0.9 and row["steps"] == 16

"""The ``calibrated`` hull's calibrator, fitted on held-out perception frames.

For detector perception the detector's own calibrator serves (fitted on held-out
synthetic scans; see :func:`fit_calibration`).

For noise perception the harness does what a deployment would: drive held-out traffic
(seeds disjoint from every episode's), match each detection to its true object, and fit
:class:`uncertain_objects.Calibrator` (a variance scale per parameter group, then a
conformal level per class and distance bin, distances from the ego, where the sensor
is). In the episode the planner builds ``confidence_hulls(..., method="calibrated",
calibrator=...)`` of the tracks' predictions: the calibrator scales their covariances
and sets each hull's level by its class and distance bin. The fit is cached per process
and setting.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from sim_harness.config import EnvConfig, NoiseConfig, SimConfig
from sim_harness.env_adapter import HighwayAdapter
from sim_harness.metrics import true_corners
from sim_harness.perception import NoisePerception
from uncertain_objects import Calibrator, UncertainBoxes

HELD_OUT_SEED = 1_000_000  # calibration traffic seeds start here; episodes use lower ones
#: Inner edges of the calibrator's distance bins [m] (as the detector's calibration).
DISTANCE_BINS = (20.0, 40.0)


def fit_calibration(cfg: SimConfig, frames: int = 80) -> Calibrator:
    """The calibrator of a setting: fitted on ``frames`` held-out perception frames of
    IDM-driven traffic for noise perception (cached), the detector's own for detector
    perception."""
    if cfg.perception == "detector":
        from sim_harness.detector_perception import detector_calibrator

        return detector_calibrator(cfg.detector)
    if cfg.perception != "noise":
        raise ValueError(f"hull 'calibrated' is fitted for perception 'noise' only here, "
                         f"got perception {cfg.perception!r}")
    return _fit(cfg.env, cfg.noise, float(cfg.planner.p), int(frames),
                bool(cfg.calibration_per_axis))


def detection_calibrator(cfg: SimConfig) -> Calibrator | None:
    """The calibrator applied to the detections before the tracker, or None: with
    ``cfg.tracker.calibrate_detections`` on noise or detector perception
    (:func:`fit_calibration`'s, cached), so that the filter weighs each detection by its
    calibrated covariance instead of the one reported. Episodes use it for the
    ``calibrated`` hull method only (:func:`sim_harness.episode.run_episode`); the
    horizon calibration's held-out episodes, which that method's hulls are fitted on,
    use it whenever the option is set."""
    if not (cfg.tracker.calibrate_detections and cfg.policy != "idm"
            and cfg.perception in ("noise", "detector")):
        return None
    return fit_calibration(replace(cfg, planner=replace(cfg.planner, hull="calibrated")))


def calibrated(calibrator: Calibrator | None, dets: UncertainBoxes) -> UncertainBoxes:
    """``dets`` with the calibrator's covariances (as they are without one or detections)."""
    return dets if calibrator is None or len(dets) == 0 else calibrator.apply(dets)


@lru_cache(maxsize=16)
def _fit(env: EnvConfig, noise: NoiseConfig, p: float, frames: int,
         per_axis: bool = False) -> Calibrator:
    perception = NoisePerception(noise)
    boxes, corners = [], []
    adapter = HighwayAdapter(env, ego="idm")
    seed = HELD_OUT_SEED
    scene = adapter.reset(seed)
    rng = np.random.default_rng([seed, 7])
    for _ in range(frames):
        dets = perception.detect(scene, rng)
        truth = true_corners(scene)
        dets = dets.select(dets.ids >= 0)
        # centred on the sensor, so that frames with different ego positions stack
        ex, ey = (float(v) for v in scene.ego[:2])
        boxes.append(dets.transform((-ex, -ey, 0.0), frame="ego-centred"))
        corners += [truth[int(t)] - [ex, ey] for t in dets.ids]
        if adapter.done:
            seed += 1
            scene = adapter.reset(seed)
        else:
            scene = adapter.step(None)
    adapter.close()
    return Calibrator.fit(UncertainBoxes.concatenate(boxes), np.array(corners),
                          p_levels=(p,), distance_bins=DISTANCE_BINS, per_axis=per_axis)

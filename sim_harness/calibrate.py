"""The ``calibrated`` hull: a calibrator fitted on held-out perception frames.

For detector perception the detector's own calibrator serves (see
:func:`fit_calibration`).

For noise perception the harness can do what a deployment would: drive held-out
traffic (seeds disjoint from every episode's), match each detection to its true object,
and fit :class:`uncertain_objects.calibration.Calibrator` (a variance scale per
parameter group, then a conformal level). In the episode the detection covariances are
scaled before they reach the tracker, and the planner uses joint hulls at the
calibrated level for the nominal p. The fit is cached per process and setting.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sim_harness.config import EnvConfig, NoiseConfig, SimConfig

HELD_OUT_SEED = 1_000_000  # calibration traffic seeds start here; episodes use lower ones


@dataclass(frozen=True)
class Calibration:
    """A fitted calibrator and the joint-hull level it gives for the nominal p."""

    calibrator: object
    level: float

    def apply(self, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
        """Scaled covariances (D, 6, 6) of detections (D, 6); unchanged without a
        calibrator (detector perception scales each box by its class itself)."""
        from uncertain_objects import UncertainBoxes

        if len(mean) == 0 or self.calibrator is None:
            return cov
        return np.asarray(self.calibrator.apply(UncertainBoxes(mean, cov=cov)).cov)


def fit_calibration(cfg: SimConfig, frames: int = 80) -> Calibration:
    """Fit on ``frames`` held-out perception frames of IDM-driven traffic (cached).

    For detector perception nothing is fitted here: the detector ships its calibrator
    (fitted on held-out synthetic scans), the perception applies its variance scales,
    and the level is the calibrator's for cars.
    """
    if cfg.perception == "detector":
        from sim_harness.detector_perception import calibrated_level

        return Calibration(None, calibrated_level(cfg.detector, float(cfg.planner.p)))
    if cfg.perception != "noise":
        raise ValueError(f"hull 'calibrated' is fitted for perception 'noise' only here, "
                         f"got perception {cfg.perception!r}")
    return _fit(cfg.env, cfg.noise, float(cfg.planner.p), int(frames))


@lru_cache(maxsize=16)
def _fit(env: EnvConfig, noise: NoiseConfig, p: float, frames: int) -> Calibration:
    from sim_harness.env_adapter import HighwayAdapter
    from sim_harness.metrics import true_corners
    from sim_harness.perception import NoisePerception
    from uncertain_objects import UncertainBoxes
    from uncertain_objects.calibration import Calibrator

    perception = NoisePerception(noise)
    means, covs, corners = [], [], []
    adapter = HighwayAdapter(env, ego="idm")
    seed = HELD_OUT_SEED
    scene = adapter.reset(seed)
    rng = np.random.default_rng([seed, 7])
    for _ in range(frames):
        dets = perception.detect(scene, rng)
        truth = true_corners(scene)
        keep = dets.truth >= 0
        means.append(dets.mean[keep])
        covs.append(dets.cov[keep])
        corners += [truth[int(t)] for t in dets.truth[keep]]
        if adapter.done:
            seed += 1
            scene = adapter.reset(seed)
        else:
            scene = adapter.step(None)
    adapter.close()
    boxes = UncertainBoxes(np.concatenate(means), cov=np.concatenate(covs))
    cal = Calibrator.fit(boxes, np.array(corners), p_levels=(p,))
    return Calibration(cal, float(cal.level(p)))

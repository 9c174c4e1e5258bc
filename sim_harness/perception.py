"""Perception modes: what the tracker is told about the scene at each frame.

Every mode implements :class:`Perception`: ``detect(scene, rng) -> Detections``, the
detections in the road frame (DESIGN.md orientation) in the paper's parametrisation
with a reported covariance. ``oracle`` reports the true boxes with zero variance;
``noise`` draws distance-dependent Gaussian noise, misses and false positives, and
reports a std that is the real one divided by ``miscalibration``; ``detector`` runs a
simulated 360-degree lidar scan through the bundled detector
(:mod:`sim_harness.detector_perception`, which needs the detector extra).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim_harness.config import NoiseConfig, SimConfig
from sim_harness.env_adapter import Scene


class PerceptionUnavailable(RuntimeError):
    """A perception mode that cannot run in this installation."""


@dataclass(frozen=True)
class Detections:
    """One frame of uncertain objects.

    Attributes
    ----------
    mean : (D, 6) [x, y, log l, log w, sin 2phi, cos 2phi], road frame [m].
    cov : (D, 6, 6) reported covariance.
    truth : (D,) id of the true object behind each detection, -1 for a false
        positive. Metrics use it; the tracker and planner never look at it.
    """

    mean: np.ndarray
    cov: np.ndarray
    truth: np.ndarray

    def __len__(self) -> int:
        return int(self.truth.size)

    @classmethod
    def empty(cls) -> Detections:
        return cls(np.zeros((0, 6)), np.zeros((0, 6, 6)), np.zeros(0, dtype=np.int64))

    def select(self, idx) -> Detections:
        return Detections(self.mean[idx], self.cov[idx], self.truth[idx])

    def to_boxes(self):
        """The detections as :class:`uncertain_objects.UncertainBoxes`."""
        from uncertain_objects import UncertainBoxes

        return UncertainBoxes(self.mean, cov=self.cov)


class Perception(Protocol):
    """What the episode loop needs from a perception mode."""

    def detect(self, scene: Scene, rng: np.random.Generator) -> Detections:
        """Detections of ``scene``; all randomness drawn from ``rng``."""
        ...


def pose_params(x, y, yaw, length, width, std_pos=0.0, std_yaw=0.0, std_log_extent=0.0):
    """Parameter means (N, 6) and covariances (N, 6, 6) from poses and stds (vectorised).

    The heading block uses the wrapped-normal moments of ``2 phi``
    (:func:`uncertain_objects.boxes.wrapped_heading_moments`), as
    ``UncertainBox.from_pose`` does; position and log-extent noise are isotropic.

    Parameters
    ----------
    x, y : (N,) centre [m]. yaw : (N,) [rad]. length, width : (N,) [m].
    std_pos : position std [m]. std_yaw : heading std [rad]. std_log_extent : std of
    log l and log w. Scalars or (N,).
    """
    from uncertain_objects.boxes import wrapped_heading_moments

    x = np.asarray(x, dtype=np.float64)
    n = x.size
    sp, sy, se = (np.broadcast_to(np.asarray(s, dtype=np.float64), (n,))
                  for s in (std_pos, std_yaw, std_log_extent))
    hm, hc = wrapped_heading_moments(np.asarray(yaw, dtype=np.float64), sy)
    mean = np.column_stack([x, y, np.log(length), np.log(width), hm[:, 0], hm[:, 1]])
    cov = np.zeros((n, 6, 6))
    cov[:, 0, 0] = cov[:, 1, 1] = sp ** 2
    cov[:, 2, 2] = cov[:, 3, 3] = se ** 2
    cov[:, 4:, 4:] = hc
    return mean.reshape(n, 6), cov


def _in_range(scene: Scene, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    d = np.hypot(*(scene.xy - scene.ego[None, :2]).T)
    return d <= range_m, d


class OraclePerception:
    """True boxes within range, zero variance."""

    def __init__(self, range_m: float = 80.0) -> None:
        self.range_m = range_m

    def detect(self, scene: Scene, rng: np.random.Generator) -> Detections:
        keep, _ = _in_range(scene, self.range_m)
        mean, cov = pose_params(scene.xy[keep, 0], scene.xy[keep, 1], scene.yaw[keep],
                                scene.length[keep], scene.width[keep])
        return Detections(mean, cov, scene.ids[keep].astype(np.int64))


class NoisePerception:
    """True boxes plus distance-dependent noise, misses and false positives.

    The reported std of each component at distance ``d`` is ``std0 + slope * d``;
    the drawn noise has ``miscalibration`` times that std. The reported distribution
    is centred on the noisy pose, so with ``miscalibration = 1`` the truth is
    distributed as reported (calibrated).
    """

    def __init__(self, cfg: NoiseConfig) -> None:
        self.cfg = cfg

    def stds(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reported (position [m], heading [rad], log-extent) stds at distances d [m]."""
        c = self.cfg
        return (c.pos_std0 + c.pos_std_slope * d, c.yaw_std0 + c.yaw_std_slope * d,
                c.extent_std0 + c.extent_std_slope * d)

    def detect(self, scene: Scene, rng: np.random.Generator) -> Detections:
        c = self.cfg
        keep, d = _in_range(scene, c.range_m)
        idx = np.flatnonzero(keep)
        # Draw every random number for every object in range, so the noise an object
        # gets does not depend on whether another one was missed.
        u_miss = rng.random(idx.size)
        z = rng.standard_normal((idx.size, 5))
        hit = u_miss >= np.clip(c.miss_prob0 + c.miss_prob_slope * d[idx], 0.0, 1.0)
        idx, z = idx[hit], z[hit]
        sp, sy, se = self.stds(d[idx])
        m = c.miscalibration
        x = scene.xy[idx, 0] + m * sp * z[:, 0]
        y = scene.xy[idx, 1] + m * sp * z[:, 1]
        yaw = scene.yaw[idx] + m * sy * z[:, 2]
        length = scene.length[idx] * np.exp(m * se * z[:, 3])
        width = scene.width[idx] * np.exp(m * se * z[:, 4])
        mean, cov = pose_params(x, y, yaw, length, width, sp, sy, se)
        truth = scene.ids[idx].astype(np.int64)
        n_fp = int(rng.poisson(c.false_positives))
        if n_fp:
            fx = scene.ego[0] + rng.uniform(-c.range_m, c.range_m, n_fp)
            lanes = scene.lanes_y[rng.integers(0, scene.lanes_y.size, n_fp)]
            fy = lanes + 0.3 * rng.standard_normal(n_fp)
            fd = np.hypot(fx - scene.ego[0], fy - scene.ego[1])
            fsp, fsy, fse = self.stds(fd)
            fm, fc = pose_params(fx, fy, np.zeros(n_fp), np.full(n_fp, 5.0),
                                 np.full(n_fp, 2.0), fsp, fsy, fse)
            mean, cov = np.concatenate([mean, fm]), np.concatenate([cov, fc])
            truth = np.concatenate([truth, np.full(n_fp, -1, dtype=np.int64)])
        return Detections(mean, cov, truth)


def make_perception(cfg: SimConfig) -> Perception:
    """The perception mode a setting names."""
    if cfg.perception == "oracle":
        return OraclePerception(cfg.noise.range_m)
    if cfg.perception == "noise":
        return NoisePerception(cfg.noise)
    from sim_harness.detector_perception import DetectorPerception

    return DetectorPerception(cfg)

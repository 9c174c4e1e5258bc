"""Perception modes: what the tracker is told about the scene at each frame.

Every mode implements :class:`Perception`: ``detect(scene, rng) -> UncertainBoxes``,
the detections in the road frame (``docs/design.md``, frames) with a reported
covariance, ``frame="road"``, the sensor origin at the ego's position, and as ``ids``
the id of the true object behind each detection (-1 for a false positive: metrics use
it, the tracker and planner never look at it). ``oracle`` reports the true boxes with zero variance;
``noise`` draws distance-dependent Gaussian noise, misses and false positives, and
reports a std that is the real one divided by ``miscalibration``; ``detector`` runs a
simulated 360-degree lidar scan through the bundled detector
(:mod:`sim_harness.detector_perception`, which needs the detector extra).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim_harness.config import NoiseConfig, SimConfig
from sim_harness.env_adapter import Scene
from sim_harness.errors import PerceptionUnavailable
from uncertain_objects import UncertainBoxes


class Perception(Protocol):
    """What the episode loop needs from a perception mode."""

    def detect(self, scene: Scene, rng: np.random.Generator) -> UncertainBoxes | None:
        """Detections of ``scene`` (None: a dropped frame); all randomness from ``rng``."""
        ...


def road_boxes(scene: Scene, x, y, yaw, length, width, ids, std_pos=0.0, std_yaw=0.0,
               std_log_extent=0.0) -> UncertainBoxes:
    """Detections in the road frame from poses and stds (vectorised).

    Position noise is isotropic (``std_pos`` [m]), the heading's ``std_yaw`` [rad] and
    the log-extents' ``std_log_extent``; scalars or (N,). The sensor origin is the ego's
    position, so distances from the sensor are the ego's distances.
    """
    return UncertainBoxes.from_poses(
        x, y, yaw, length, width, std_x=std_pos, std_y=std_pos, std_yaw=std_yaw,
        std_log_length=std_log_extent, std_log_width=std_log_extent,
        ids=np.asarray(ids, dtype=np.int64), frame="road", origin=scene.ego[:2])


def _in_range(scene: Scene, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    d = np.hypot(*(scene.xy - scene.ego[None, :2]).T)
    return d <= range_m, d


class OraclePerception:
    """True boxes within range, zero variance."""

    def __init__(self, range_m: float = 80.0) -> None:
        self.range_m = range_m

    def detect(self, scene: Scene, rng: np.random.Generator) -> UncertainBoxes:
        keep, _ = _in_range(scene, self.range_m)
        return road_boxes(scene, scene.xy[keep, 0], scene.xy[keep, 1], scene.yaw[keep],
                          scene.length[keep], scene.width[keep], scene.ids[keep])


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

    def detect(self, scene: Scene, rng: np.random.Generator) -> UncertainBoxes:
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
        dets = road_boxes(scene, x, y, yaw, length, width, scene.ids[idx], sp, sy, se)
        n_fp = int(rng.poisson(c.false_positives))
        if n_fp:
            fx = scene.ego[0] + rng.uniform(-c.range_m, c.range_m, n_fp)
            lanes = scene.lanes_y[rng.integers(0, scene.lanes_y.size, n_fp)]
            fy = lanes + 0.3 * rng.standard_normal(n_fp)
            fd = np.hypot(fx - scene.ego[0], fy - scene.ego[1])
            fsp, fsy, fse = self.stds(fd)
            false = road_boxes(scene, fx, fy, np.zeros(n_fp), np.full(n_fp, 5.0),
                               np.full(n_fp, 2.0), np.full(n_fp, -1), fsp, fsy, fse)
            dets = UncertainBoxes.concatenate([dets, false])
        return dets


__all__ = ["NoisePerception", "OraclePerception", "Perception", "PerceptionUnavailable",
           "make_perception", "road_boxes"]


def make_perception(cfg: SimConfig) -> Perception:
    """The perception mode a setting names (detector perception needs the detector
    extra; :class:`PerceptionUnavailable` says so)."""
    if cfg.perception == "oracle":
        return OraclePerception(cfg.noise.range_m)
    if cfg.perception == "noise":
        return NoisePerception(cfg.noise)
    from sim_harness.detector_perception import DetectorPerception

    return DetectorPerception(cfg)

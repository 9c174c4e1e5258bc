"""``UncertainHighway-v0``: highway-env seen through uncertain perception, for any policy.

The observation is what the harness's planner sees, relative to the ego (the ego frame:
origin at the ego's centre, x along its heading, y to its left; ``docs/design.md``,
frames), for up to ``max_objects`` confirmed tracks, nearest first:

- ``ego`` (3,): the ego's lateral position on the road ``y`` [m] (road frame), its
  heading against the road [rad] and its speed [m/s];
- ``mask`` (K,) int8: 1 for the slots holding a track;
- ``mean`` (K, 6), ``cov`` (K, 6, 6): each track's box ``[x, y, log l, log w,
  sin 2phi, cos 2phi]`` in the ego frame [m, log m] and its covariance;
- ``velocity`` (K, 2): each track's velocity relative to the ego's, in the ego frame
  [m/s];
- ``hulls`` (K, V, 2): the setting's confidence hull of each track (any hull method,
  ``calibrated`` included), ego frame [m], padded to ``max_vertices`` by repeating the
  last vertex.

Empty slots are zeros. The action
is highway-env's ContinuousAction in the road frame of docs/design.md: [acceleration, steering] in
[-1, 1], mapped piecewise linearly to [-8, 5] m/s^2 (0 coasts) and [-pi/4, pi/4] rad
(positive steering turns left).
Registration happens only in :func:`register_envs` (idempotent); importing this module
has no side effects.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim_harness.config import SimConfig, default_config
from sim_harness.env_adapter import ACCEL_RANGE, STEERING_RANGE

ENV_ID = "UncertainHighway-v0"


def register_envs() -> list[str]:
    """Register the harness's gymnasium ids (safe to call more than once)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="sim_harness.gym_env:UncertainHighwayEnv")
    return [ENV_ID]


def _make_class():
    import gymnasium as gym
    from gymnasium import spaces

    class _UncertainHighwayEnv(gym.Env):
        """See the module docstring.

        Parameters
        ----------
        config : the setting (perception, hull method and level, scene); default
            :func:`sim_harness.config.default_config` with a 20 s episode.
        max_objects : object slots in the observation.
        max_vertices : vertex slots per hull (a hull with more raises ValueError;
            joint hulls with ``n_directions=32`` have at most 36).
        """

        metadata = {"render_modes": []}

        def __init__(self, config: SimConfig | None = None, max_objects: int = 16,
                     max_vertices: int = 72) -> None:
            from sim_harness.calibrate import fit_calibration
            from sim_harness.episode import check_hull_method
            from sim_harness.perception import make_perception
            from sim_harness.tracker import Tracker

            cfg = config or replace(default_config(),
                                    env=replace(default_config().env, duration=20.0))
            check_hull_method(cfg.planner.hull, cfg.perception)
            self.cfg = cfg
            self.calibrator = (fit_calibration(cfg) if cfg.planner.hull == "calibrated"
                               else None)
            self.max_objects, self.max_vertices = max_objects, max_vertices
            self._perception = make_perception(cfg)
            self._tracker_cls = Tracker
            self._adapter = None
            self.last_hulls = None
            big = np.float64(1e6)
            k, v = max_objects, max_vertices
            self.observation_space = spaces.Dict({
                "ego": spaces.Box(-big, big, (3,), np.float64),
                "mask": spaces.MultiBinary(k),
                "mean": spaces.Box(-big, big, (k, 6), np.float64),
                "cov": spaces.Box(-big, big, (k, 6, 6), np.float64),
                "velocity": spaces.Box(-big, big, (k, 2), np.float64),
                "hulls": spaces.Box(-big, big, (k, v, 2), np.float64),
            })
            self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            from sim_harness.env_adapter import HighwayAdapter

            super().reset(seed=seed)
            if self._adapter is None:
                self._adapter = HighwayAdapter(self.cfg.env)
            episode_seed = int(self.np_random.integers(2 ** 31))
            self._rng = np.random.default_rng([episode_seed, 1])
            self._tracker = self._tracker_cls(self.cfg.tracker)
            self._scene = self._adapter.reset(episode_seed)
            self._dt = 0.0
            return self._observe()

        def step(self, action):
            a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
            accel = np.interp(a[0], [-1, 0, 1], [ACCEL_RANGE[0], 0.0, ACCEL_RANGE[1]])  # 0: coast
            steer = np.interp(a[1], [-1, 1], STEERING_RANGE)
            x0 = self._scene.ego[0]
            self._scene = self._adapter.step(np.array([accel, steer]))
            self._dt = self.cfg.env.dt
            obs, info = self._observe()
            crashed = self._scene.crashed
            reward = float((self._scene.ego[0] - x0) / (30.0 * self.cfg.env.dt)) - 10.0 * crashed
            return obs, reward, bool(self._adapter.terminated), bool(self._adapter.truncated), \
                info

        def _observe(self):
            from sim_harness.faults import FaultCounts, guarded_detect
            from uncertain_objects import confidence_hulls

            sc = self._scene
            dets, _ = guarded_detect(self._perception, sc, self._rng, FaultCounts())
            self._tracker.step(dets, self._dt)
            tracks = self._tracker.confirmed()
            ex, ey, eyaw, speed = (float(v) for v in sc.ego)
            c, s_ = np.cos(eyaw), np.sin(eyaw)
            # the road frame seen from the ego: p -> R(-yaw) (p - e)
            pose = (-(c * ex + s_ * ey), s_ * ex - c * ey, -eyaw)
            boxes = tracks.boxes(origin=sc.ego[:2]).transform(pose, frame="ego")
            order = np.argsort(np.hypot(boxes.mean[:, 0], boxes.mean[:, 1]), kind="stable")
            boxes = boxes[order[: self.max_objects]]
            opts = {"n_directions": self.cfg.planner.n_directions} \
                if self.cfg.planner.hull in ("joint", "sampled", "calibrated") else {}
            if self.calibrator is not None:
                opts["calibrator"] = self.calibrator
            hulls = confidence_hulls(boxes, self.cfg.planner.p, self.cfg.planner.hull, **opts)
            k, v = self.max_objects, self.max_vertices
            n = len(boxes)
            if n and hulls.vertices.shape[1] > v:
                raise ValueError(f"a hull has {int(hulls.counts.max())} vertices, more than "
                                 f"max_vertices={v}")
            obs = {
                "ego": np.array([ey, eyaw, speed]),
                "mask": np.zeros(k, dtype=np.int8),
                "mean": np.zeros((k, 6)),
                "cov": np.zeros((k, 6, 6)),
                "velocity": np.zeros((k, 2)),
                "hulls": np.zeros((k, v, 2)),
            }
            obs["mask"][:n] = 1
            if n:
                obs["mean"][:n], obs["cov"][:n] = boxes.mean, boxes.cov
                ego_v = np.array([speed, 0.0])  # the ego's velocity in its own frame
                obs["velocity"][:n] = boxes.velocity - ego_v
                hv = hulls.vertices
                obs["hulls"][:n, : hv.shape[1]] = hv
                obs["hulls"][:n, hv.shape[1]:] = hv[:, -1:]
            self.last_hulls = hulls  # the Hulls batch (with its boxes) behind obs["hulls"]
            info = {"hull_counts": hulls.counts.copy(), "hull_levels": hulls.levels.copy(),
                    "crashed": bool(sc.crashed),
                    "track_ids": tracks.ids[order[: self.max_objects]].copy()}
            return obs, info

        def close(self):
            if self._adapter is not None:
                self._adapter.close()
                self._adapter = None

    return _UncertainHighwayEnv


def __getattr__(name: str):
    if name == "UncertainHighwayEnv":  # built on first use, so import stays light
        cls = _make_class()
        cls.__name__ = cls.__qualname__ = "UncertainHighwayEnv"
        globals()["UncertainHighwayEnv"] = cls
        return cls
    raise AttributeError(name)

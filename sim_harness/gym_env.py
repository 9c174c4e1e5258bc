"""``UncertainHighway-v0``: highway-env seen through uncertain perception, for any policy.

The observation is what the harness's planner sees: the ego state and, for up to
``max_objects`` tracked objects, the parameter mean (6,) and covariance (6, 6) in the
road frame (DESIGN.md orientation) and the confidence hull's vertices, padded to
``max_vertices`` by repeating the last vertex, with a mask of valid slots. The action
is highway-env's ContinuousAction in DESIGN.md's frame: [acceleration, steering] in
[-1, 1], mapped to [-5, 5] m/s^2 and [-pi/4, pi/4] rad (positive steering turns left).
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
            from sim_harness.hulls import check_hull_method
            from sim_harness.perception import make_perception
            from sim_harness.tracker import Tracker

            cfg = config or replace(default_config(),
                                    env=replace(default_config().env, duration=20.0))
            check_hull_method(cfg.planner.hull, cfg.perception)
            if cfg.planner.hull == "calibrated":
                raise ValueError("UncertainHighway-v0 does not take hull 'calibrated' yet; "
                                 "use median, paper, joint or sampled")
            self.cfg = cfg
            self.max_objects, self.max_vertices = max_objects, max_vertices
            self._perception = make_perception(cfg)
            self._tracker_cls = Tracker
            self._adapter = None
            big = np.float64(1e6)
            k, v = max_objects, max_vertices
            self.observation_space = spaces.Dict({
                "ego": spaces.Box(-big, big, (4,), np.float64),
                "mask": spaces.MultiBinary(k),
                "mean": spaces.Box(-big, big, (k, 6), np.float64),
                "cov": spaces.Box(-big, big, (k, 6, 6), np.float64),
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
            accel = np.interp(a[0], [-1, 1], ACCEL_RANGE)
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
            from sim_harness.hulls import hull_vertices

            dets = self._perception.detect(self._scene, self._rng)
            self._tracker.step(dets.mean, dets.cov, dets.truth, self._dt)
            tracks = self._tracker.confirmed()
            mean, cov = tracks.box_params()
            order = np.argsort(np.hypot(*(mean[:, :2] - self._scene.ego[:2]).T), kind="stable")
            order = order[: self.max_objects]
            mean, cov = mean[order], cov[order]
            hulls = hull_vertices(mean, cov, self.cfg.planner.hull, self.cfg.planner.p,
                                  n_directions=self.cfg.planner.n_directions)
            k, v = self.max_objects, self.max_vertices
            obs = {
                "ego": self._scene.ego.astype(np.float64),
                "mask": np.zeros(k, dtype=np.int8),
                "mean": np.zeros((k, 6)),
                "cov": np.zeros((k, 6, 6)),
                "hulls": np.zeros((k, v, 2)),
            }
            n = len(order)
            obs["mask"][:n] = 1
            obs["mean"][:n], obs["cov"][:n] = mean, cov
            for i, h in enumerate(hulls):
                obs["hulls"][i] = _pad(h, v)
            info = {"hull_vertices": hulls, "crashed": bool(self._scene.crashed),
                    "track_ids": tracks.ids[order].copy()}
            return obs, info

        def close(self):
            if self._adapter is not None:
                self._adapter.close()
                self._adapter = None

    return _UncertainHighwayEnv


def _pad(vertices: np.ndarray, n: int) -> np.ndarray:
    """Vertices padded to n by repeating the last one (the polygon is unchanged)."""
    if len(vertices) > n:
        raise ValueError(f"a hull has {len(vertices)} vertices, more than max_vertices={n}")
    out = np.empty((n, 2))
    out[: len(vertices)] = vertices
    out[len(vertices):] = vertices[-1]
    return out


def __getattr__(name: str):
    if name == "UncertainHighwayEnv":  # built on first use, so import stays light
        cls = _make_class()
        cls.__name__ = cls.__qualname__ = "UncertainHighwayEnv"
        globals()["UncertainHighwayEnv"] = cls
        return cls
    raise AttributeError(name)

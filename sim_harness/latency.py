"""Perception latency: detections of the scene as it was ``latency_s`` ago (a delay line).

A perception frame handed to the tracker at time t was captured at t - L: the other
vehicles where they were then, seen from where the ego was then (the detections are in
the road frame, so only their age is wrong). :class:`DelayLine` keeps the recent true
scenes and returns the scene at t - L, interpolating linearly between the two recorded
scenes around it over the vehicles present in both (one that appeared or was removed
in between is not seen; before the episode's first scene, the first is moved back at
constant velocity). L = 0 returns the current scene itself. See docs/design.md,
"Scenarios".
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim_harness.env_adapter import Scene

#: The latencies the harness is meant for [s] (the CLI's range).
LATENCY_RANGE = (0.0, 1.0)


def _back(scene: Scene, tau: float) -> Scene:
    """A scene moved back ``tau`` [s] at constant velocity (the ego along its heading)."""
    ego = scene.ego.copy()
    ego[:2] -= tau * ego[3] * np.array([np.cos(ego[2]), np.sin(ego[2])])
    return replace(scene, time=scene.time - tau, xy=scene.xy - tau * scene.velocity, ego=ego)


def interpolate(older: Scene, newer: Scene, time: float) -> Scene:
    """The scene at ``time`` in [older.time, newer.time]: the vehicles of both scenes,
    their states interpolated linearly (headings along the shorter arc)."""
    span = newer.time - older.time
    if not span > 0 or not (older.time - 1e-9 <= time <= newer.time + 1e-9):
        raise ValueError(f"need older.time < newer.time and time between them, got "
                         f"{older.time!r}, {newer.time!r}, {time!r}")
    w = float(np.clip((newer.time - time) / span, 0.0, 1.0))  # weight of the older scene
    col = {int(i): k for k, i in enumerate(older.ids)}
    k = np.array([n for n, i in enumerate(newer.ids) if int(i) in col], dtype=np.int64)
    j = np.array([col[int(newer.ids[n])] for n in k], dtype=np.int64)
    xy = w * older.xy[j] + (1 - w) * newer.xy[k]
    yaw = older.yaw[j] + (1 - w) * np.angle(np.exp(1j * (newer.yaw[k] - older.yaw[j])))
    vel = w * older.velocity[j] + (1 - w) * newer.velocity[k]
    ego = w * older.ego + (1 - w) * newer.ego
    ego[2] = older.ego[2] + (1 - w) * np.angle(np.exp(1j * (newer.ego[2] - older.ego[2])))
    return replace(newer, time=float(time), ids=newer.ids[k], xy=xy.reshape(-1, 2),
                   yaw=yaw, velocity=vel.reshape(-1, 2), length=newer.length[k],
                   width=newer.width[k], ego=ego)


class DelayLine:
    """The true scenes of the last ``latency_s`` [s] and the scene perception sees.

    Parameters
    ----------
    latency_s : the age of every perception frame [s], in [0, 1).
    """

    def __init__(self, latency_s: float) -> None:
        lo, hi = LATENCY_RANGE
        if not (lo <= latency_s < hi):
            raise ValueError(f"latency_s must lie in [{lo}, {hi}) s, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._scenes: list[Scene] = []

    def __call__(self, scene: Scene) -> Scene:
        """Record the current true scene and return the one captured ``latency_s`` ago."""
        if self.latency_s == 0.0:
            return scene
        self._scenes.append(scene)
        t = scene.time - self.latency_s
        while len(self._scenes) > 2 and self._scenes[1].time <= t + 1e-9:
            self._scenes.pop(0)  # keep one scene at or before t
        first = self._scenes[0]
        if t <= first.time + 1e-9:
            return _back(first, first.time - t) if t < first.time - 1e-9 else first
        return interpolate(first, self._scenes[1], t)

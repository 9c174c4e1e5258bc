"""Drive a scenario with a simple ego and record its traffic and events.

Three egos, none of them the harness's planner (which an episode brings itself):

- ``constant``: the planner-mode ego with zero acceleration and steering: it holds its
  lane and speed, so the events' achieved gaps and speeds show the script alone;
- ``reference``: the planner-mode ego driven by an IDM law on the true lead in its lane
  (time gap 1 s, jam gap 2 m, up to 2 m/s^2 and -5 m/s^2, the adapter's limits), no
  lane changes: an oracle, latency-free longitudinal driver that measures whether an
  event can be survived at all (its severity);
- ``idm``: highway-env's own IDM/MOBIL ego.

:func:`drive` returns the events and, for every vehicle that existed, its recorded
road-frame states (x along the road, y to the left, as :mod:`sim_harness.env_adapter`
gives them), which the forecast fit and the conflict metrics read.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim_harness.env_adapter import HighwayAdapter, Scene
from sim_harness.scenarios.events import Event

EGOS = ("constant", "reference", "idm")
#: The reference ego's IDM: time gap [s], jam gap [m], acceleration, comfortable and
#: largest braking [m/s^2], speed exponent, desired speed [m/s].
REFERENCE_IDM = {"time_gap": 1.0, "jam_gap": 2.0, "accel": 2.0, "comfort": 3.0,
                 "brake": 5.0, "delta": 4.0, "speed": 30.0}


@dataclass(frozen=True)
class Traffic:
    """Recorded states of every vehicle of an episode, road frame.

    Attributes
    ----------
    time : (S,) [s]. ids : (N,) adapter ids of the other vehicles.
    xy : (S, N, 2) [m]. velocity : (S, N, 2) [m/s]. yaw : (S, N) [rad].
    lane, target_lane : (S, N) int, lane index (0 the leftmost; -1 absent); the target
        lane is highway-env's ``target_lane_index`` (its lane-change intention).
    present : (S, N) bool. length, width : (N,) [m].
    ego : (S, 4) [x, y, yaw, speed]. ego_accel : (S,) the acceleration commanded [m/s^2].
    lanes_y : (L,) lane centres [m]. dt : policy step [s].
    """

    time: np.ndarray
    ids: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    yaw: np.ndarray
    lane: np.ndarray
    target_lane: np.ndarray
    present: np.ndarray
    length: np.ndarray
    width: np.ndarray
    ego: np.ndarray
    ego_accel: np.ndarray
    lanes_y: np.ndarray
    dt: float


@dataclass(frozen=True)
class DriveResult:
    """Events met, whether and when the ego crashed, and the recorded traffic."""

    events: list[Event]
    crashed: bool
    crash_time: float
    traffic: Traffic

    def event_collisions(self, window_s: float = 5.0) -> int:
        """Scripted events followed by the ego's crash within ``window_s`` [s]."""
        if not self.crashed:
            return 0
        return sum(1 for e in self.events if e.scripted
                   and e.time - 1e-9 <= self.crash_time <= e.time + window_s)


def reference_accel(scene: Scene, idm: dict | None = None) -> float:
    """The reference ego's IDM acceleration [m/s^2] behind the true lead in its lane."""
    p = REFERENCE_IDM if idm is None else idm
    ex, ey, _, v = scene.ego
    a_free = p["accel"] * (1.0 - (max(v, 0.0) / p["speed"]) ** p["delta"])
    if len(scene):
        dx = scene.xy[:, 0] - ex
        band = np.abs(scene.xy[:, 1] - ey) < 0.5 * (scene.ego_width + scene.width)
        ahead = band & (dx > 0)
        if ahead.any():
            gaps = dx - 0.5 * (scene.ego_length + scene.length)
            i = np.flatnonzero(ahead)[np.argmin(gaps[ahead])]
            gap, dv = max(float(gaps[i]), 0.1), v - float(scene.velocity[i, 0])
            s_star = p["jam_gap"] + max(0.0, v * p["time_gap"]
                                        + v * dv / (2 * np.sqrt(p["accel"] * p["comfort"])))
            a_free -= p["accel"] * (s_star / gap) ** 2
    return float(np.clip(a_free, -p["brake"], p["accel"]))


def drive(scenario, seed: int, ego: str = "constant", duration: float | None = None
          ) -> DriveResult:
    """Run one episode of ``scenario`` with a simple ego.

    Parameters
    ----------
    scenario : a scenario config (:func:`sim_harness.scenarios.get_scenario`).
    seed : episode seed (traffic and events). ego : one of :data:`EGOS`.
    duration : override of the episode length [s].
    """
    if ego not in EGOS:
        raise ValueError(f"ego must be one of {', '.join(EGOS)}; got {ego!r}")
    env_cfg = scenario.env if duration is None else replace(scenario.env, duration=duration)
    adapter = HighwayAdapter(env_cfg, ego="idm" if ego == "idm" else "planner")
    script = scenario.script(seed)
    try:
        adapter.reset(seed)
        env = adapter.env.unwrapped
        script.reset(env)
        rec = _Recorder()
        scene = adapter.scene()
        while True:
            accel = 0.0
            if ego == "reference":
                accel = reference_accel(scene)
            elif ego == "idm":
                accel = float(getattr(adapter.vehicle, "action", {}).get("acceleration", 0.0))
            rec.add(scene, env, adapter, accel)
            if adapter.done:
                break
            script.update(env)
            scene = adapter.step(None if ego == "idm" else np.array([accel, 0.0]))
        script.finish(env)
        crashed = bool(scene.crashed)
        return DriveResult(list(script.events), crashed, scene.time if crashed else np.nan,
                           rec.traffic(env_cfg.dt))
    finally:
        adapter.close()


class _Recorder:
    """Collects per-step states keyed by the adapter's vehicle ids."""

    def __init__(self) -> None:
        self.steps: list[tuple] = []
        self.sizes: dict[int, tuple[float, float]] = {}

    def add(self, scene: Scene, env, adapter: HighwayAdapter, accel: float) -> None:
        ego = env.vehicle
        intent = {}
        for v in env.road.vehicles:
            if v is ego:
                continue
            vid = adapter._id(v)  # the adapter's own id of the vehicle, as in the scene
            target = getattr(v, "target_lane_index", v.lane_index)
            intent[vid] = (int(v.lane_index[2]), int(target[2]))
        self.steps.append((scene, intent, accel))
        for k, i in enumerate(scene.ids):
            self.sizes[int(i)] = (float(scene.length[k]), float(scene.width[k]))

    def traffic(self, dt: float) -> Traffic:
        ids = np.array(sorted(self.sizes), dtype=np.int64)
        col = {int(i): k for k, i in enumerate(ids)}
        s, n = len(self.steps), ids.size
        xy = np.full((s, n, 2), np.nan)
        vel = np.full((s, n, 2), np.nan)
        yaw = np.full((s, n), np.nan)
        lane = np.full((s, n), -1, dtype=np.int64)
        target = np.full((s, n), -1, dtype=np.int64)
        present = np.zeros((s, n), dtype=bool)
        ego = np.empty((s, 4))
        accel = np.empty(s)
        times = np.empty(s)
        for t, (scene, intent, a) in enumerate(self.steps):
            cols = np.array([col[int(i)] for i in scene.ids], dtype=np.int64)
            xy[t, cols], vel[t, cols], yaw[t, cols] = scene.xy, scene.velocity, scene.yaw
            present[t, cols] = True
            for i in scene.ids:
                lane[t, col[int(i)]], target[t, col[int(i)]] = intent[int(i)]
            ego[t], accel[t], times[t] = scene.ego, a, scene.time
        sizes = np.array([self.sizes[int(i)] for i in ids]).reshape(n, 2)
        last = self.steps[-1][0]
        return Traffic(time=times, ids=ids, xy=xy, velocity=vel, yaw=yaw, lane=lane,
                       target_lane=target, present=present, length=sizes[:, 0],
                       width=sizes[:, 1], ego=ego, ego_accel=accel, lanes_y=last.lanes_y,
                       dt=dt)

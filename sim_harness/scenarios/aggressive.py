"""``aggressive``: impolite traffic and faster cars arriving from behind.

Every traffic vehicle's MOBIL gets politeness 0, may impose up to
``max_braking_imposed`` of braking on its new follower (highway-env's default is
2 m/s^2) and reconsiders lanes every ``lane_change_delay`` (default 1 s); the ego has a
target speed, so MOBIL counts it as a follower that can brake. At each time in
``fast_times`` a car appears behind the ego (bumper gap from ``fast_gap_range``, in a
lane next to the ego's, the side drawn per event) at the ego's speed plus
``fast_relative_speed_range`` and drives under the same impolite IDM/MOBIL toward that
speed; the road's speed limit is raised
to ``speed_limit`` so that highway-env's IDM keeps it. The cut-ins these cars make are
traffic's own and are logged as observed events.

Such cut-ins rarely come near the ego on their own, so the scenario also scripts
overtaking cut-ins (``overtakes``, a :class:`~sim_harness.scenarios.cut_in.CutInConfig`
with positive relative speeds): a car appears behind the ego in a neighbouring lane,
passes it and cuts into its lane a few metres ahead, faster than the ego, the
manoeuvre that MOBIL with politeness 0 and 7 m/s^2 of allowed imposed braking makes.
See docs/design.md, "scenarios".
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from highway_env.vehicle.behavior import IDMVehicle

from sim_harness.config import EnvConfig
from sim_harness.scenarios.actors import clear, lane_count, lane_of, spawn
from sim_harness.scenarios.cut_in import CutInConfig, CutInScript
from sim_harness.scenarios.events import event_rng
from sim_harness.scenarios.validate import check_range, check_times


@dataclass(frozen=True)
class AggressiveConfig:
    """Impolite traffic.

    Parameters
    ----------
    env : the highway-env scene.
    politeness : MOBIL politeness of traffic. max_braking_imposed : [m/s^2].
    lane_change_delay : time between MOBIL decisions [s].
    fast_times : spawn times of the cars from behind [s].
    fast_gap_range : their bumper gap to the ego at spawn [m], negative: behind.
    fast_relative_speed_range : their speed minus the ego's [m/s].
    speed_limit : the road's speed limit [m/s] (highway-env's IDM clips targets to it).
    overtakes : the overtaking cut-ins (their ``times`` within ``env.duration``; their
        own ``env`` and ``ego_target_speed`` are not used).
    ego_target_speed : the ego's target speed for traffic's MOBIL [m/s].
    """

    env: EnvConfig = field(default_factory=lambda: EnvConfig(vehicles=20, duration=30.0))
    politeness: float = 0.0
    max_braking_imposed: float = 7.0
    lane_change_delay: float = 0.5
    fast_times: tuple[float, ...] = (3.0, 9.0, 15.0, 21.0)
    fast_gap_range: tuple[float, float] = (-40.0, -25.0)
    fast_relative_speed_range: tuple[float, float] = (5.0, 10.0)
    speed_limit: float = 40.0
    overtakes: CutInConfig = field(default_factory=lambda: CutInConfig(
        times=(8.0, 16.0, 24.0), gap_range=(4.0, 10.0), relative_speed_range=(3.0, 8.0),
        setup_s=6.0, lateral_tau_s=0.6, cross_delay_s=0.6, max_cross_s=3.0))
    ego_target_speed: float | None = 30.0

    name = "aggressive"

    def __post_init__(self) -> None:
        check_times("fast_times", self.fast_times, 0.0, self.env.duration)
        check_range("fast_gap_range", self.fast_gap_range)
        if self.fast_gap_range[1] >= 0:
            raise ValueError(f"fast_gap_range must lie behind the ego (< 0), got "
                             f"{self.fast_gap_range!r}")
        check_range("fast_relative_speed_range", self.fast_relative_speed_range, lo=0.0)
        check_times("overtakes.times", self.overtakes.times, self.overtakes.setup_s,
                    self.env.duration)
        if not 0.0 <= self.politeness <= 1.0:
            raise ValueError(f"politeness must lie in [0, 1], got {self.politeness!r}")
        for f in ("max_braking_imposed", "lane_change_delay", "speed_limit"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be positive, got {getattr(self, f)!r}")

    def script(self, seed: int) -> AggressiveScript:
        return AggressiveScript(self, seed)


def default_config() -> AggressiveConfig:
    """Politeness 0, up to 7 m/s^2 imposed, 0.5 s decisions, 4 fast cars from behind and
    3 overtaking cut-ins 4-10 m ahead at +3 to +8 m/s."""
    return AggressiveConfig()


class AggressiveScript(CutInScript):
    """Impolite traffic, the fast cars and the overtaking cut-ins of one episode."""

    def __init__(self, cfg: AggressiveConfig, seed: int) -> None:
        super().__init__(replace(cfg.overtakes, ego_target_speed=cfg.ego_target_speed), seed,
                         stream=f"{cfg.name}/overtakes")
        self.scenario = cfg
        rng = event_rng(seed, cfg.name)
        n = len(cfg.fast_times)
        self.fast_gaps = rng.uniform(*cfg.fast_gap_range, size=n)
        self.fast_rel_speeds = rng.uniform(*cfg.fast_relative_speed_range, size=n)
        self.fast_sides = rng.choice([-1, 1], size=n)
        self._done = [False] * n

    def _impolite(self, v) -> None:
        v.POLITENESS = self.scenario.politeness
        v.LANE_CHANGE_MAX_BRAKING_IMPOSED = self.scenario.max_braking_imposed
        v.LANE_CHANGE_DELAY = self.scenario.lane_change_delay

    def _on_reset(self, env, now: float) -> None:
        for lane in env.road.network.lanes_list():
            lane.speed_limit = self.scenario.speed_limit
        for v in env.road.vehicles:
            if v is not env.vehicle and isinstance(v, IDMVehicle):
                self._impolite(v)

    def _on_update(self, env, now: float) -> None:
        super()._on_update(env, now)  # the overtaking cut-ins
        road, ego = env.road, env.vehicle
        for i, t0 in enumerate(self.scenario.fast_times):
            if self._done[i] or now < t0 - 1e-9:
                continue
            self._done[i] = True
            lane = lane_of(ego) + int(self.fast_sides[i])  # next to the ego, to pass it
            if not 0 <= lane < lane_count(road):
                lane = lane_of(ego) - int(self.fast_sides[i])
            if not 0 <= lane < lane_count(road):
                lane = lane_of(ego)
            x = ego.position[0] - ego.LENGTH + float(self.fast_gaps[i])
            while any(abs(v.position[0] - x) < 2 * ego.LENGTH + 10.0 and lane_of(v) == lane
                      for v in self.actors + self.spawned):
                x -= ego.LENGTH + 10.0  # behind a scripted car still passing there
            gone = clear(road, lane, x - ego.LENGTH - 10.0, x + ego.LENGTH + 10.0,
                         keep=self.keep(env))
            self.removed += gone
            v = spawn(road, lane, x, ego.speed + float(self.fast_rel_speeds[i]), ego, now)
            v.enable_lane_change = True  # MOBIL, impolite
            self._impolite(v)
            v.release(v.speed)
            self.spawned.append(v)
            self.log("fast_from_behind", env, v, t0, cleared=len(gone))

"""``cut_in``: vehicles from a neighbouring lane cut in front of the ego at fixed times.

Each cut-in vehicle appears ``setup_s`` before its lane change in a lane next to the
ego's, escorted so that it enters the ego's lane ``cross_delay_s`` after the lane
change starts with a bumper gap and a speed relative to the ego drawn per event
(gap in ``gap_range``, relative speed in ``relative_speed_range``, negative: slower
than the ego), never slower than it was spawned (an ego that falls back meets it
further ahead). After entering it keeps its speed for ``hold_s`` and then drives on
under highway-env's IDM toward ``release_speed``. See docs/design.md, "scenarios".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_harness.config import EnvConfig
from sim_harness.scenarios.actors import clear, lane_count, lane_index, lane_of, spawn
from sim_harness.scenarios.events import EventScript, event_rng
from sim_harness.scenarios.validate import check_range, check_times


@dataclass(frozen=True)
class CutInConfig:
    """Scripted cut-ins.

    Parameters
    ----------
    env : the highway-env scene (today's traffic around the cut-ins).
    times : lane-change start of each cut-in [s].
    gap_range : bumper gap to the ego when the vehicle enters the ego's lane [m].
    relative_speed_range : its speed minus the ego's then [m/s] (negative: slower than
        the ego; positive: a car overtaking the ego, which appears behind it).
    setup_s : the vehicle appears this long before its lane change [s] (so that a
        tracker has confirmed it before it moves).
    cross_delay_s : nominal time from the lane-change start to entering the ego's lane
        [s]: the most common delay measured for highway-env's lane keeping at
        ``lateral_tau_s`` (0.6 s at both 1 s and 0.6 s, 0.2 s steps; it varies by a step
        with the speeds). The escort holds the final gap from then until the vehicle
        enters; one entering a step early does so ``|relative speed| x dt`` off the
        drawn gap, and the log records the gap actually met.
    lateral_tau_s : lateral time constant of the cut-in's steering [s] (highway-env's
        traffic uses 0.6 s).
    max_cross_s : a cut-in that has not entered the ego's lane this long after its
        start is logged as not completed [s].
    hold_s : the vehicle keeps its speed this long after entering [s].
    release_speed : then highway-env's IDM drives it toward this speed [m/s].
    ego_target_speed : the ego's target speed as traffic's MOBIL sees it [m/s].
    escort_speed_floor : a cut-in vehicle never drives slower than it was spawned, so an
        ego that falls back meets it further ahead instead of dragging it down
        (:meth:`~sim_harness.scenarios.actors.ScriptedVehicle.escort`); False: glued to
        the ego on the drawn gap reference whatever it does.
    hold_relative_speed : with the speed floor, a cut-in vehicle ahead of its reference
        drives at the larger of its floor and the ego's speed plus the drawn relative
        speed, so the relative speed met at the cut-in is never more severe than drawn;
        False: at its floor, and an ego that fell back and sped up again meets it closing
        at up to -13 m/s where -6 m/s was drawn (on 156 seeds of the must-show options,
        14 of the 18 cut-ins that our planner on true boxes crashed in).
    """

    env: EnvConfig = field(default_factory=lambda: EnvConfig(duration=30.0))
    times: tuple[float, ...] = (5.0, 12.0, 19.0, 26.0)
    gap_range: tuple[float, float] = (10.0, 20.0)
    relative_speed_range: tuple[float, float] = (-6.0, -2.0)
    setup_s: float = 3.0
    cross_delay_s: float = 0.6
    lateral_tau_s: float = 1.0
    max_cross_s: float = 3.0
    hold_s: float = 2.0
    release_speed: float = 30.0
    ego_target_speed: float | None = 30.0
    escort_speed_floor: bool = True
    hold_relative_speed: bool = True

    name = "cut_in"

    def __post_init__(self) -> None:
        check_times("times", self.times, self.setup_s, self.env.duration)
        check_range("gap_range", self.gap_range, lo=0.0)
        check_range("relative_speed_range", self.relative_speed_range)
        for f in ("setup_s", "cross_delay_s", "lateral_tau_s", "max_cross_s", "release_speed"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be positive, got {getattr(self, f)!r}")
        if self.hold_s < 0:
            raise ValueError(f"hold_s must be >= 0, got {self.hold_s!r}")
        if self.max_cross_s <= self.cross_delay_s:
            raise ValueError(f"max_cross_s ({self.max_cross_s}) must exceed cross_delay_s "
                             f"({self.cross_delay_s})")

    def script(self, seed: int) -> CutInScript:
        return CutInScript(self, seed)


def default_config() -> CutInConfig:
    """Four cut-ins in 30 s, gaps 10-20 m, 2-6 m/s slower than the ego."""
    return CutInConfig()


class CutInScript(EventScript):
    """The cut-ins of one episode; parameters drawn from the seed at construction."""

    def __init__(self, cfg: CutInConfig, seed: int, stream: str | None = None) -> None:
        super().__init__(seed, cfg.ego_target_speed)
        self.cfg = cfg
        rng = event_rng(seed, stream or cfg.name)
        n = len(cfg.times)
        self.gaps = rng.uniform(*cfg.gap_range, size=n)
        self.rel_speeds = rng.uniform(*cfg.relative_speed_range, size=n)
        self.sides = rng.choice([-1, 1], size=n)
        self._state = ["pending"] * n
        self._vehicle: list = [None] * n
        self._cleared = [0] * n
        self._entered_at = [0.0] * n

    def _gap_ref(self, i: int):
        t_cross = self.cfg.times[i] + self.cfg.cross_delay_s
        g, dv = float(self.gaps[i]), float(self.rel_speeds[i])
        return lambda t: g - dv * max(t_cross - t, 0.0)

    def _on_update(self, env, now: float) -> None:
        cfg = self.cfg
        road, ego = env.road, env.vehicle
        for i, t0 in enumerate(cfg.times):
            state, v = self._state[i], self._vehicle[i]
            if state == "pending" and now >= t0 - cfg.setup_s - 1e-9:
                ego_lane, n_lanes = lane_of(ego), lane_count(road)
                lane = ego_lane + int(self.sides[i])
                if not 0 <= lane < n_lanes:
                    lane = ego_lane - int(self.sides[i])
                if not 0 <= lane < n_lanes:  # a one-lane road: nowhere to come from
                    self._state[i] = "done"
                    continue
                ref = self._gap_ref(i)
                length = ego.LENGTH
                x = ego.position[0] + 0.5 * (ego.LENGTH + length) + ref(now)
                # room at the spawn point and in the ego's lane up to where it enters
                # (ahead of the ego: a cut-in from behind enters at its final gap)
                reach = ego.position[0] + 0.5 * (ego.LENGTH + length) + max(
                    ref(now), float(self.gaps[i]))
                gone = clear(road, lane, x - length - 10.0, x + length + 10.0, keep=self.keep(env))
                gone += clear(road, ego_lane, ego.position[0] + 0.5 * ego.LENGTH,
                              reach + length + 10.0, keep=self.keep(env))
                self.removed += gone
                self._cleared[i] = len(gone)
                v0 = max(ego.speed + self.rel_speeds[i], 0.0)
                v = spawn(road, lane, x, v0, ego, now, lateral_tau_s=cfg.lateral_tau_s)
                v.escort(ref, float(self.rel_speeds[i]),
                         speed_floor=v0 if cfg.escort_speed_floor else None,
                         hold_relative=cfg.hold_relative_speed)
                self.actors.append(v)
                self._vehicle[i], self._state[i] = v, "setup"
            elif state == "setup" and v.yielded:
                # the ego moved in front of it before the cut-in: not met as scripted
                self.log("cut_in", env, v, t0, completed=False, cleared=self._cleared[i])
                self.retire(v)
                self._state[i] = "done"
            elif state == "setup" and now >= t0 - 1e-9:
                v.target_lane_index = lane_index(road, lane_of(ego))
                self._state[i] = "crossing"
            elif state == "crossing":
                if lane_of(v) == lane_of(ego):
                    self.log("cut_in", env, v, t0, cleared=self._cleared[i])
                    v.release(v.speed)
                    self._entered_at[i] = now
                    self._state[i] = "holding"
                elif now >= t0 + cfg.max_cross_s - 1e-9:
                    self.log("cut_in", env, v, t0, completed=False, cleared=self._cleared[i])
                    v.release(cfg.release_speed)
                    self.retire(v)
                    self._state[i] = "done"
            elif state == "holding" and now >= self._entered_at[i] + cfg.hold_s - 1e-9:
                v.release(cfg.release_speed)
                self.retire(v)
                self._state[i] = "done"

    def _on_finish(self, env, now: float) -> None:
        for i, state in enumerate(self._state):
            if state == "crossing":
                self.log("cut_in", env, self._vehicle[i], self.cfg.times[i], completed=False,
                         cleared=self._cleared[i])
                self._state[i] = "done"

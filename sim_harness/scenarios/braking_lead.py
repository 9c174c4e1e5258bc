"""``braking_lead``: a lead brakes hard; later a lead cuts out in front of a stopped car.

Brake events: ``setup_s`` before each time in ``brake_times`` a lead appears in the
ego's lane (the lane between it and the ego cleared) and is escorted at the ego's
speed at a bumper gap drawn from ``gap_range`` (never slower than it was spawned, so the
gap only opens when the ego falls back); at the time it brakes at a rate drawn
from ``decel_range`` to ``final_speed``, holds that for ``hold_s`` and drives on under
highway-env's IDM.

Cut-out events: a lead escorted the same way at a gap from ``lead_gap_range`` changes
to a neighbouring lane at each time in ``cut_out_times``; at that moment a stopped
vehicle appears in the ego's lane at a bumper gap of the ego's speed times a time to
collision drawn from ``reveal_ttc_range`` (at least ``min_reveal_gap``). Perception
without an occlusion model would see a stopped car behind the lead long before the
reveal; placing it at the reveal stands in for that occlusion, and fixes the time to
collision every arm meets. See docs/design.md, "scenarios".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_harness.config import EnvConfig
from sim_harness.scenarios.actors import clear, lane_count, lane_index, lane_of, spawn
from sim_harness.scenarios.events import EventScript, event_rng
from sim_harness.scenarios.validate import check_range, check_times

#: The cut-out lead stays escorted this long after its lane change starts [s], so that
#: highway-env's IDM does not brake it for the stopped vehicle it is leaving.
LEAVE_S = 3.0


@dataclass(frozen=True)
class BrakingLeadConfig:
    """A braking lead and a cut-out revealing a stopped vehicle.

    Parameters
    ----------
    env : the highway-env scene.
    brake_times : braking onsets [s]. cut_out_times : reveals [s].
    gap_range : bumper gap of the braking lead at its onset [m].
    decel_range : its deceleration [m/s^2]. final_speed : the speed it brakes to [m/s].
    hold_s : it keeps ``final_speed`` this long, then IDM toward ``release_speed``.
    lead_gap_range : bumper gap of the cut-out lead [m].
    reveal_ttc_range : the stopped vehicle's time to collision at the reveal [s].
    min_reveal_gap : lower bound on its bumper gap [m] (a slow ego).
    cut_out_tau_s : lateral time constant of the cut-out [s].
    setup_s : leads appear this long before their event [s].
    release_speed : [m/s]. ego_target_speed : the ego's target speed for traffic's
        MOBIL [m/s] (see :class:`sim_harness.scenarios.events.EventScript`).
    escort_speed_floor : escorted leads never drive slower than they were spawned (the
        ego's speed then), so an ego that falls back opens the gap instead of dragging
        the lead down with it (:meth:`~sim_harness.scenarios.actors.ScriptedVehicle.
        escort`); False: glued to the ego at the drawn gap whatever it does.
    """

    env: EnvConfig = field(default_factory=lambda: EnvConfig(duration=30.0))
    brake_times: tuple[float, ...] = (6.0,)
    cut_out_times: tuple[float, ...] = (20.0,)
    gap_range: tuple[float, float] = (20.0, 30.0)
    decel_range: tuple[float, float] = (6.0, 8.0)
    final_speed: float = 4.0
    hold_s: float = 4.0
    lead_gap_range: tuple[float, float] = (15.0, 25.0)
    reveal_ttc_range: tuple[float, float] = (3.5, 4.0)
    min_reveal_gap: float = 30.0
    cut_out_tau_s: float = 0.6
    setup_s: float = 4.0
    release_speed: float = 30.0
    ego_target_speed: float | None = 30.0
    escort_speed_floor: bool = True

    name = "braking_lead"

    def __post_init__(self) -> None:
        check_times("brake_times", self.brake_times, self.setup_s, self.env.duration)
        check_times("cut_out_times", self.cut_out_times, self.setup_s, self.env.duration)
        check_range("gap_range", self.gap_range, lo=0.0)
        check_range("decel_range", self.decel_range, lo=0.0)
        check_range("lead_gap_range", self.lead_gap_range, lo=0.0)
        check_range("reveal_ttc_range", self.reveal_ttc_range, lo=0.0)
        for f in ("setup_s", "cut_out_tau_s", "release_speed"):
            if not getattr(self, f) > 0:
                raise ValueError(f"{f} must be positive, got {getattr(self, f)!r}")
        for f in ("final_speed", "hold_s", "min_reveal_gap"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"{f} must be >= 0, got {getattr(self, f)!r}")

    def script(self, seed: int) -> BrakingLeadScript:
        return BrakingLeadScript(self, seed)


def default_config() -> BrakingLeadConfig:
    """One hard-braking lead at 6 s and one cut-out at 20 s in a 30 s episode."""
    return BrakingLeadConfig()


class BrakingLeadScript(EventScript):
    """The braking leads and cut-outs of one episode."""

    def __init__(self, cfg: BrakingLeadConfig, seed: int) -> None:
        super().__init__(seed, cfg.ego_target_speed)
        self.cfg = cfg
        rng = event_rng(seed, cfg.name)
        nb, nc = len(cfg.brake_times), len(cfg.cut_out_times)
        self.gaps = rng.uniform(*cfg.gap_range, size=nb)
        self.decels = rng.uniform(*cfg.decel_range, size=nb)
        self.lead_gaps = rng.uniform(*cfg.lead_gap_range, size=nc)
        self.reveal_ttc = rng.uniform(*cfg.reveal_ttc_range, size=nc)
        self.sides = rng.choice([-1, 1], size=nc)
        self._brake = [{"state": "pending"} for _ in range(nb)]
        self._cut = [{"state": "pending"} for _ in range(nc)]

    def _lead(self, env, gap: float, now: float, tau: float | None = None):
        """Clear the ego lane up to ``gap`` + 15 m and place an escorted lead at ``gap``."""
        road, ego = env.road, env.vehicle
        lane = lane_of(ego)
        x = ego.position[0] + ego.LENGTH + gap
        gone = clear(road, lane, ego.position[0] + 0.5 * ego.LENGTH, x + ego.LENGTH + 15.0,
                     keep=self.keep(env))
        self.removed += gone
        v = spawn(road, lane, x, ego.speed, ego, now, lateral_tau_s=tau)
        v.escort(lambda t, g=gap: g, 0.0,
                 speed_floor=ego.speed if self.cfg.escort_speed_floor else None)
        self.actors.append(v)
        return v, len(gone)

    def _on_update(self, env, now: float) -> None:
        cfg, ego, road = self.cfg, env.vehicle, env.road
        for i, t0 in enumerate(cfg.brake_times):
            s = self._brake[i]
            if s["state"] == "pending" and now >= t0 - cfg.setup_s - 1e-9:
                s["v"], s["cleared"] = self._lead(env, float(self.gaps[i]), now)
                s["state"] = "setup"
            elif s["state"] == "setup" and now >= t0 - 1e-9:
                s["v"].brake(float(self.decels[i]), cfg.final_speed)
                self.log("brake", env, s["v"], t0, decel=float(self.decels[i]),
                         cleared=s["cleared"])
                s["state"] = "braking"
            elif s["state"] == "braking" and s["v"].speed <= cfg.final_speed + 1e-6:
                s["until"] = now + cfg.hold_s
                s["state"] = "holding"
            elif s["state"] == "holding" and now >= s["until"] - 1e-9:
                s["v"].release(cfg.release_speed)
                self.retire(s["v"])
                s["state"] = "done"
        for i, t0 in enumerate(cfg.cut_out_times):
            s = self._cut[i]
            if s["state"] == "pending" and now >= t0 - cfg.setup_s - 1e-9:
                s["v"], s["cleared"] = self._lead(env, float(self.lead_gaps[i]), now,
                                                  tau=cfg.cut_out_tau_s)
                s["state"] = "setup"
            elif s["state"] == "setup" and now >= t0 - 1e-9:
                lane, n_lanes = lane_of(ego), lane_count(road)
                side = lane + int(self.sides[i])
                if not 0 <= side < n_lanes:
                    side = lane - int(self.sides[i])
                lead = s["v"]
                if 0 <= side < n_lanes:
                    lead.target_lane_index = lane_index(road, side)
                gap = max(ego.speed * float(self.reveal_ttc[i]), cfg.min_reveal_gap)
                x = ego.position[0] + ego.LENGTH + gap
                gone = clear(road, lane, x - ego.LENGTH - 5.0, x + ego.LENGTH + 5.0,
                             keep=self.keep(env))
                self.removed += gone
                stopped = spawn(road, lane, x, 0.0, None, now)
                stopped.brake(0.0, 0.0)
                self.actors.append(stopped)
                self.log("cut_out", env, stopped, t0, cleared=s["cleared"] + len(gone))
                s["until"] = now + LEAVE_S
                s["state"] = "leaving"
            elif s["state"] == "leaving" and now >= s["until"] - 1e-9:
                s["v"].release(cfg.release_speed)  # escorted until it has left the lane
                self.retire(s["v"])
                s["state"] = "done"

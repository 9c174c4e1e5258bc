"""The event log and the script base class every scenario derives from.

An :class:`EventScript` is made per episode from a scenario config and the episode
seed; it draws every event parameter (time, gap, relative speed, deceleration) from a
generator seeded by the seed and the scenario alone, before the episode starts, so
every arm of a sweep that runs the seed meets the same events: fixed exposure
(docs/design.md, "scenarios"). The script then acts on the highway-env environment
between policy steps:

    adapter.reset(seed); script.reset(adapter.env.unwrapped); scene = adapter.scene()
    while ...:
        script.update(adapter.env.unwrapped)   # before each step
        scene = adapter.step(action)
    script.finish(adapter.env.unwrapped)       # events still open are logged

Every event is logged as an :class:`Event` with the time, kind, gap and relative speed
actually achieved. Besides the scripted events, any vehicle that changes into the ego's
lane within :data:`OBSERVED_CUT_IN_RANGE` ahead of the ego is logged as an observed
(unscripted) ``cut_in``: traffic's own hazards, which depend on the ego's driving and
are therefore not fixed exposure.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sim_harness.scenarios.actors import bumper_gap, lane_of

#: Observed cut-ins are logged within this bumper gap ahead of the ego [m].
OBSERVED_CUT_IN_RANGE = 30.0
EVENT_KINDS = ("cut_in", "brake", "cut_out", "fast_from_behind")


@dataclass(frozen=True)
class Event:
    """One hazard met by the ego.

    Attributes
    ----------
    kind : ``cut_in``, ``brake``, ``cut_out`` or ``fast_from_behind``.
    time : when the event happened [s] (a cut-in: when the vehicle entered the ego's
        lane; a brake: braking onset; a cut-out: the reveal; fast from behind: spawn).
    scheduled : the script's time for it [s] (NaN for observed events).
    gap : bumper gap between the ego and the vehicle [m] at ``time``; negative behind
        the ego.
    relative_speed : the vehicle's speed minus the ego's [m/s] at ``time``.
    scripted : part of the scenario's script (fixed exposure) or observed traffic.
    completed : the event happened as scripted (a cut-in vehicle reached the ego lane).
    decel : scripted deceleration [m/s^2] (NaN when none).
    cleared : vehicles removed to make room for the event's actors.
    lane : the ego's lane at ``time`` (highway-env's index, 0 the leftmost).
    """

    kind: str
    time: float
    scheduled: float
    gap: float
    relative_speed: float
    scripted: bool = True
    completed: bool = True
    decel: float = float("nan")
    cleared: int = 0
    lane: int = -1

    def row(self) -> dict:
        return asdict(self)


class EventScript:
    """Base class: observed cut-ins, the event log, vehicle bookkeeping.

    Subclasses implement :meth:`_on_reset` and :meth:`_on_update`; both get highway-env's
    unwrapped environment and the current simulated time [s].
    """

    def __init__(self, seed: int, ego_target_speed: float | None = None) -> None:
        if isinstance(seed, bool) or int(seed) != seed:
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        self.ego_target_speed = ego_target_speed
        self.events: list[Event] = []
        self.removed: list = []  # kept referenced: the adapter keys ids by id(vehicle)
        self.actors: list = []  # escorted by the script, their events not over
        self.retired: list = []  # actors whose events are over: ordinary traffic now
        self.spawned: list = []  # added by the script as ordinary traffic
        self._lanes: dict[int, int] = {}
        self._started = False

    # -- driver ---------------------------------------------------------------------
    def reset(self, env) -> None:
        """Prepare the episode's road (after ``adapter.reset``); once per script."""
        if self._started:
            raise RuntimeError("an EventScript drives one episode: make a new one with "
                               "scenario.script(seed)")
        self._started = True
        ego = env.vehicle
        if self.ego_target_speed is not None:
            # highway-env's MOBIL rates the ego as a follower through its IDM acceleration,
            # which reads ``target_speed``; the planner's ego has none (0 m/s), so MOBIL
            # would see any lane change in front of it as forcing infinite braking and
            # never make one. A target speed lets traffic cut in as it would in front of
            # any IDM driver. It is read only by the other vehicles' models.
            ego.target_speed = float(self.ego_target_speed)
        self._on_reset(env, float(env.time))
        self._remember_lanes(env)

    def update(self, env) -> None:
        """Fire the events due now (before each policy step)."""
        now = float(env.time)
        self._observe_cut_ins(env)
        self._on_update(env, now)
        self._remember_lanes(env)

    def finish(self, env) -> None:
        """Log what is still open at the episode's end."""
        self._on_finish(env, float(env.time))

    # -- hooks ----------------------------------------------------------------------
    def _on_reset(self, env, now: float) -> None:
        pass

    def _on_update(self, env, now: float) -> None:
        pass

    def _on_finish(self, env, now: float) -> None:
        pass

    # -- helpers --------------------------------------------------------------------
    def retire(self, vehicle) -> None:
        """An actor's event is over: it becomes traffic that a later event may clear."""
        self.actors = [v for v in self.actors if v is not vehicle]
        self.retired.append(vehicle)

    def keep(self, env) -> tuple:
        """Vehicles that clearing room for an event never removes: the ego and the actors."""
        return (env.vehicle, *self.actors, *self.spawned)

    def log(self, kind: str, env, vehicle, scheduled: float, **extra) -> Event:
        ego = env.vehicle
        gap = bumper_gap(ego, vehicle) if vehicle.position[0] >= ego.position[0] else \
            -bumper_gap(vehicle, ego)
        event = Event(kind=kind, time=float(env.time), scheduled=float(scheduled),
                      gap=float(gap), relative_speed=float(vehicle.speed - ego.speed),
                      lane=lane_of(ego), **extra)
        self.events.append(event)
        return event

    def _remember_lanes(self, env) -> None:
        self._lanes = {id(v): lane_of(v) for v in env.road.vehicles if v is not env.vehicle}

    def _observe_cut_ins(self, env) -> None:
        ego = env.vehicle
        ego_lane = lane_of(ego)
        scripted = {id(v) for v in self.actors}
        for v in env.road.vehicles:
            if v is ego or id(v) in scripted or id(v) not in self._lanes:
                continue
            if self._lanes[id(v)] != ego_lane and lane_of(v) == ego_lane:
                gap = bumper_gap(ego, v)
                if 0.0 <= gap <= OBSERVED_CUT_IN_RANGE:
                    self.log("cut_in", env, v, float("nan"), scripted=False)


def event_rng(seed: int, scenario: str) -> np.random.Generator:
    """The generator of a scenario's event parameters for one episode seed."""
    tag = int.from_bytes(scenario.encode(), "little") % (2 ** 32)
    return np.random.default_rng([int(seed), 12, tag])

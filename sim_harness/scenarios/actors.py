"""highway-env vehicles driven by a scenario's event script, and road helpers.

A :class:`ScriptedVehicle` is highway-env's IDM/MOBIL vehicle with MOBIL switched off
and the longitudinal command optionally taken over by the script:

- ``escort``: at every simulation step, put the actor at a bumper gap to the ego that
  follows a reference in time, at the ego's speed along the road plus a relative speed
  (a kinematic placement: the actor's acceleration is the ego's own). This places an
  actor relative to the ego whatever the ego does, so every arm of a sweep meets the
  same gap and relative speed at the event (docs/design.md, "scenarios"); from the
  event on the actor is an ordinary highway-env vehicle. An escorted actor behind the
  ego whose lane the ego enters (the ego becomes its IDM leader) *yields*: it is
  handed to highway-env's IDM at once (:attr:`ScriptedVehicle.yielded`), because a
  kinematic placement would drive into the ego from behind, a crash no driver
  could avoid and no traffic would cause. With a speed floor the actor
  never drives slower than the floor: an ego that falls back (brakes for the actor, or
  is slower than the traffic it set up with) leaves the actor ahead of its reference,
  driving on at the floor until the ego closes up to the reference gap again, so the
  gap met is never smaller than the scripted one and a cautious ego is not dragged
  down by an actor glued to it. With ``hold_relative`` the actor ahead of its reference
  drives at the larger of the floor and the ego's speed plus the relative speed, so an
  ego that speeds up again never closes in faster than scripted either;
- ``brake``: decelerate at a fixed rate to a final speed and hold it;
- ``idm``: highway-env's own IDM toward ``target_speed``.

Lateral motion is always highway-env's lane-following steering toward
``target_lane_index``; a lane change is a change of that index, at a lateral time
constant set per actor.

All positions here are highway-env's own frame (y to the right); this module, like
:mod:`sim_harness.env_adapter`, touches highway-env objects, and the events it reports
are frame-free scalars (gaps, relative speeds).
"""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

#: Gain of the speed-holding law after braking [1/s].
ESCORT_KV = 1.4


class ScriptedVehicle(IDMVehicle):
    """An IDM vehicle whose longitudinal command a script may take over."""

    def __init__(self, road, position, heading: float = 0.0, speed: float = 0.0,
                 target_lane_index=None, target_speed: float | None = None,
                 ego: Vehicle | None = None, clock: float = 0.0,
                 lateral_tau_s: float | None = None, accel_limit: float = 8.0) -> None:
        super().__init__(road, position, heading=heading, speed=speed,
                         target_lane_index=target_lane_index, target_speed=target_speed,
                         enable_lane_change=False)
        self.ego = ego
        self.clock = float(clock)
        self.mode = "idm"
        self.accel_limit = float(accel_limit)
        self.check_collisions = False  # like highway-fast's traffic: only the ego checks
        if lateral_tau_s is not None:
            self.KP_LATERAL = 1.0 / float(lateral_tau_s)
        self._gap_ref = None
        self._rel_speed = 0.0
        self._floor: float | None = None
        self._hold_relative = False
        self._decel = 0.0
        self._final_speed = 0.0
        #: the ego entered the escorted actor's lane ahead of it; IDM drives it since
        self.yielded = False

    def escort(self, gap_ref, rel_speed: float, speed_floor: float | None = None,
               hold_relative: bool = False) -> None:
        """Hold the bumper gap ``gap_ref(clock)`` [m] to the ego at ego speed + ``rel_speed``;
        with ``speed_floor`` [m/s], at least that gap and at least that speed (see the
        module docstring). ``hold_relative``: ahead of the reference (the ego fell back),
        drive at the larger of the floor and the ego's speed + ``rel_speed`` instead of
        at the floor, so that an ego speeding up again never closes in faster than
        ``-rel_speed``: the relative speed met is never more severe than the one drawn."""
        if speed_floor is not None and not (np.isfinite(speed_floor) and speed_floor >= 0):
            raise ValueError(f"speed_floor must be finite and >= 0, got {speed_floor!r}")
        self.mode = "escort"
        self._gap_ref = gap_ref
        self._rel_speed = float(rel_speed)
        self._floor = None if speed_floor is None else float(speed_floor)
        self._hold_relative = bool(hold_relative)

    def brake(self, decel: float, final_speed: float) -> None:
        """Decelerate at ``decel`` [m/s^2] to ``final_speed`` [m/s], then hold it."""
        self.mode = "brake"
        self._decel = float(decel)
        self._final_speed = float(final_speed)
        self.target_speed = float(final_speed)

    def release(self, target_speed: float) -> None:
        """Hand the vehicle to highway-env's IDM toward ``target_speed`` [m/s]."""
        self.mode = "idm"
        self.target_speed = float(target_speed)

    def act(self, action=None) -> None:
        super().act()
        if self.crashed:
            return
        if self.mode == "escort" and self.ego is not None and self._ego_leads():
            # the ego moved into the actor's lane ahead of it: yield, keeping the IDM
            # command that super().act() computed with the ego as the leader
            self.mode, self.yielded = "idm", True
        elif self.mode == "escort" and self.ego is not None:
            # kinematic escort: placed at the reference gap and speed, so that the gap and
            # relative speed at the event do not depend on how the ego drives
            ego = self.ego
            x_ref = (ego.position[0] + 0.5 * (ego.LENGTH + self.LENGTH)
                     + self._gap_ref(self.clock))
            along = ego.speed * np.cos(ego.heading)
            cos_h = max(np.cos(self.heading), 0.5)
            speed = max(along + self._rel_speed, 0.0)
            if self._floor is None:
                self.position[0] = x_ref
            elif x_ref >= self.position[0] or self._hold_relative:
                # at the reference (escorted there), or ahead of it holding the relative
                # speed: ego + rel_speed, at least the floor
                if x_ref >= self.position[0]:
                    self.position[0] = x_ref
                speed = max(speed, self._floor)
            else:  # ahead of it (the ego fell back): the floor, until the ego closes up
                speed = self._floor
            self.speed = speed / cos_h
            self.action["acceleration"] = 0.0
        elif self.mode == "brake":
            if self.speed > self._final_speed + 1e-9:
                a = -self._decel
            else:
                a = ESCORT_KV * (self._final_speed - self.speed)
            self.action["acceleration"] = float(np.clip(a, -self.accel_limit, self.accel_limit))

    def _ego_leads(self) -> bool:
        """The ego is ahead of the actor and is its leader in its lane (highway-env's
        own neighbour search: the ego within a metre of the lane's edge counts)."""
        if self.ego.position[0] <= self.position[0]:
            return False
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        return front is self.ego

    def step(self, dt: float) -> None:
        if self.mode == "brake" and self.speed + self.action["acceleration"] * dt \
                < self._final_speed:
            # land on the final speed instead of overshooting below it
            self.action["acceleration"] = (self._final_speed - self.speed) / dt
        if self.speed + self.action["acceleration"] * dt < 0:  # a scripted actor never reverses
            self.action["acceleration"] = -self.speed / dt
        self.clock += dt
        super().step(dt)


def longitudinal(vehicle) -> float:
    """Position along the (straight) road [m]."""
    return float(vehicle.position[0])


def bumper_gap(rear, front) -> float:
    """Bumper-to-bumper gap from ``rear``'s front to ``front``'s rear along the road [m]."""
    return longitudinal(front) - longitudinal(rear) - 0.5 * (rear.LENGTH + front.LENGTH)


def lane_of(vehicle) -> int:
    """Lane id of the lane the vehicle is on (highway-env's: 0 is the leftmost)."""
    return int(vehicle.lane_index[2])


def lane_count(road) -> int:
    return len(road.network.lanes_list())


def lane_index(road, lane: int) -> tuple:
    """highway-env's lane index of lane ``lane`` of the straight road."""
    _from = next(iter(road.network.graph))
    _to = next(iter(road.network.graph[_from]))
    return (_from, _to, int(lane))


def spawn(road, lane: int, x: float, speed: float, ego, clock: float,
          lateral_tau_s: float | None = None, length: float | None = None,
          width: float | None = None) -> ScriptedVehicle:
    """Add a :class:`ScriptedVehicle` on ``lane`` with its centre at ``x`` [m]."""
    idx = lane_index(road, lane)
    ln = road.network.get_lane(idx)
    v = ScriptedVehicle(road, ln.position(x, 0.0), heading=ln.heading_at(x), speed=speed,
                        target_lane_index=idx, target_speed=speed, ego=ego, clock=clock,
                        lateral_tau_s=lateral_tau_s)
    if length is not None:
        v.LENGTH = float(length)
    if width is not None:
        v.WIDTH = float(width)
    v.diagonal = float(np.hypot(v.LENGTH, v.WIDTH))
    road.vehicles.append(v)
    return v


def clear(road, lane: int, x_lo: float, x_hi: float, keep: tuple = ()) -> list:
    """Remove the vehicles whose footprint reaches into ``[x_lo, x_hi]`` on ``lane``.

    Returns the removed vehicles (the caller keeps them referenced, so that Python
    never reuses their ``id`` for a new vehicle: the adapter keys track ids by it).
    """
    gone = []
    for v in list(road.vehicles):
        if any(v is k for k in keep):
            continue
        x = longitudinal(v)
        on_lane = lane_of(v) == lane or int(getattr(v, "target_lane_index", v.lane_index)[2]) \
            == lane
        if on_lane and x + 0.5 * v.LENGTH >= x_lo and x - 0.5 * v.LENGTH <= x_hi:
            road.vehicles.remove(v)
            gone.append(v)
    return gone

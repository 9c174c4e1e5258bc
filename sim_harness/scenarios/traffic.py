"""``cruise`` and ``dense``: unscripted traffic; only observed cut-ins are logged.

``cruise`` is the harness's traffic as it has been (3 lanes, 15 vehicles, density 1),
kept for continuity: the ego has no target speed for traffic's MOBIL, which therefore
never changes lane directly in front of the planner's ego (see
:class:`sim_harness.scenarios.events.EventScript`). ``dense`` is highway-env's own
default density on 4 lanes: about 50 vehicles at density 2.5, and the ego is given a
target speed so that traffic cuts in in front of it as it would in front of any
driver. See docs/design.md, "scenarios".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_harness.config import EnvConfig
from sim_harness.scenarios.events import EventScript


@dataclass(frozen=True)
class CruiseConfig:
    """Today's traffic. Parameters: env, the highway-env scene; ego_target_speed [m/s]."""

    env: EnvConfig = field(default_factory=EnvConfig)
    ego_target_speed: float | None = None

    name = "cruise"

    def script(self, seed: int) -> EventScript:
        return EventScript(seed, self.ego_target_speed)


@dataclass(frozen=True)
class DenseConfig:
    """Dense traffic on 4 lanes. Parameters: env; ego_target_speed [m/s]."""

    env: EnvConfig = field(default_factory=lambda: EnvConfig(lanes=4, vehicles=50,
                                                             density=2.5))
    ego_target_speed: float | None = 30.0

    name = "dense"

    def script(self, seed: int) -> EventScript:
        return EventScript(seed, self.ego_target_speed)


def cruise_config() -> CruiseConfig:
    """The harness's traffic so far: 3 lanes, 15 vehicles, density 1, 30 s."""
    return CruiseConfig()


def dense_config() -> DenseConfig:
    """4 lanes, 50 vehicles, density 2.5, 30 s."""
    return DenseConfig()

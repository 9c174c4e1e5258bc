"""``cruise`` and ``dense``: unscripted traffic; only observed cut-ins are logged.

``cruise`` is the harness's traffic as it has been (3 lanes, 15 vehicles, density 1),
kept for continuity: the ego has no target speed for traffic's MOBIL, which therefore
never changes lane directly in front of the planner's ego (see
:class:`sim_harness.scenarios.events.EventScript`). ``dense`` is highway-env's own
default density on 4 lanes: about 50 vehicles at density 2.5, and the ego is given a
target speed so that traffic cuts in in front of it as it would in front of any
driver. At that density highway-env places cars 3-5 m apart, the first one ahead of the
ego included, up to 4 m/s slower than it: no planner that needs a frame to see
it can stop in time, so ``dense`` starts the ego with its lane clear for
``start_headway_s`` of its speed (the cars there are removed at reset). See
docs/design.md, "scenarios".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_harness.config import EnvConfig
from sim_harness.scenarios.actors import clear, lane_of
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
    """Dense traffic on 4 lanes.

    Parameters
    ----------
    env : the highway-env scene. ego_target_speed : [m/s], for traffic's MOBIL.
    start_headway_s : at reset, the ego's lane is cleared ahead of its front bumper for
        this time gap at its speed [s] (0: as highway-env placed it).
    """

    env: EnvConfig = field(default_factory=lambda: EnvConfig(lanes=4, vehicles=50,
                                                             density=2.5))
    ego_target_speed: float | None = 30.0
    start_headway_s: float = 1.0

    name = "dense"

    def __post_init__(self) -> None:
        if not (self.start_headway_s >= 0 and self.start_headway_s < float("inf")):
            raise ValueError(f"start_headway_s must be finite and >= 0, got "
                             f"{self.start_headway_s!r}")

    def script(self, seed: int) -> EventScript:
        return DenseScript(self, seed)


class DenseScript(EventScript):
    """Observed cut-ins, and the ego's lane cleared ahead of it at reset."""

    def __init__(self, cfg: DenseConfig, seed: int) -> None:
        super().__init__(seed, cfg.ego_target_speed)
        self.cfg = cfg

    def _on_reset(self, env, now: float) -> None:
        ego = env.vehicle
        front = float(ego.position[0]) + 0.5 * ego.LENGTH
        reach = self.cfg.start_headway_s * float(ego.speed)
        if reach > 0:
            self.removed += clear(env.road, lane_of(ego), front, front + reach,
                                  keep=self.keep(env))


def cruise_config() -> CruiseConfig:
    """The harness's traffic so far: 3 lanes, 15 vehicles, density 1, 30 s."""
    return CruiseConfig()


def dense_config() -> DenseConfig:
    """4 lanes, 50 vehicles, density 2.5, 30 s."""
    return DenseConfig()

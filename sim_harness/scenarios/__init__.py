"""Closed-loop scenarios: typed configs, event scripts that drive highway-env, a registry.

Each scenario is a frozen config with ``default_config()`` (see the registry
:data:`SCENARIOS`): the highway-env scene it runs on (``env``, an
:class:`sim_harness.config.EnvConfig`) and ``script(seed)``, the episode's
:class:`~sim_harness.scenarios.events.EventScript`. Event parameters depend on the seed
and the scenario only, so every arm of a sweep meets the same events (fixed exposure);
each event is logged with its time, kind, gap and relative speed
(:class:`~sim_harness.scenarios.events.Event`). See docs/design.md, "scenarios".

- ``cruise``: today's traffic, kept for continuity.
- ``dense``: 4 lanes, about 50 vehicles, density 2.5.
- ``cut_in``: scripted cut-ins relative to the ego at fixed times.
- ``braking_lead``: a lead braking hard to 4 m/s, and a cut-out revealing a stopped car.
- ``aggressive``: impolite MOBIL traffic and faster cars arriving from behind.

No merge: :mod:`sim_harness.env_adapter` describes the road by straight, parallel lane
centre lines (``Scene.lanes_y``, read from each lane's start) and the harness's road
frame is highway-env's Cartesian frame reflected, so x is the distance along every
lane. highway-env's ``merge-v0`` joins an on-ramp made of a sine-shaped lane that ends;
its lanes are neither straight nor parallel nor infinite, so lanes_y, the lattice's
lane offsets and the tracker's along-road frame would all be wrong on it. A merge needs
a curvilinear (Frenet) frame in the adapter first.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_harness.scenarios.aggressive import AggressiveConfig
from sim_harness.scenarios.aggressive import default_config as aggressive_config
from sim_harness.scenarios.braking_lead import BrakingLeadConfig
from sim_harness.scenarios.braking_lead import default_config as braking_lead_config
from sim_harness.scenarios.cut_in import CutInConfig
from sim_harness.scenarios.cut_in import default_config as cut_in_config
from sim_harness.scenarios.events import Event, EventScript
from sim_harness.scenarios.traffic import CruiseConfig, DenseConfig, cruise_config, dense_config

ScenarioConfig = CruiseConfig | DenseConfig | CutInConfig | BrakingLeadConfig | AggressiveConfig

#: Scenario name -> its ``default_config``.
SCENARIOS: dict[str, Callable[[], ScenarioConfig]] = {
    "cruise": cruise_config,
    "dense": dense_config,
    "cut_in": cut_in_config,
    "braking_lead": braking_lead_config,
    "aggressive": aggressive_config,
}


def get_scenario(name: str) -> ScenarioConfig:
    """The default config of scenario ``name``."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}; got {name!r}")
    return SCENARIOS[name]()


__all__ = ["SCENARIOS", "AggressiveConfig", "BrakingLeadConfig", "CruiseConfig",
           "CutInConfig", "DenseConfig", "Event", "EventScript", "ScenarioConfig",
           "get_scenario"]

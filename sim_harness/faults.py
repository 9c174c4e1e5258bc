"""Fault injection (``--faults``) and the guard that turns faults into safe braking.

:class:`FaultInjector` wraps a perception mode and, from its own random stream, makes
frames come back empty, makes a detection NaN, raises, or tells the episode to wipe
the tracker. :func:`guarded_detect` is what the episode loop calls for every frame
with or without injection: an exception or non-finite detections are handled, logged
as one line and counted, never propagated.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from sim_harness.config import FaultConfig
from sim_harness.env_adapter import Scene
from sim_harness.perception import Perception
from uncertain_objects import UncertainBoxes

log = logging.getLogger("sim_harness.faults")

FAULT_KINDS = ("empty", "nan", "exception", "tracker_reset")


class InjectedFault(RuntimeError):
    """The exception a faulty perception frame raises."""


class NonFiniteFrame(RuntimeError):
    """A frame in which some detections came out non-finite (NaN or inf).

    ``UncertainBoxes`` cannot hold them, so a perception stage reports the frame this
    way: ``boxes`` are the finite detections, ``dropped`` the number left out.
    """

    def __init__(self, boxes: UncertainBoxes, dropped: int) -> None:
        super().__init__(f"{dropped} non-finite detection(s)")
        self.boxes, self.dropped = boxes, int(dropped)


@dataclass
class FaultCounts:
    """Faults handled in one episode, by kind."""

    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FAULT_KINDS, 0))

    def add(self, kind: str, message: str) -> None:
        self.counts[kind] += 1
        log.warning("fault %s: %s", kind, message)

    def row(self) -> dict[str, int]:
        return {f"faults_{k}": v for k, v in self.counts.items()}


class FaultInjector:
    """A perception mode that misbehaves on purpose.

    An empty-frame fault is a dropped frame (``None``); a NaN fault makes one
    detection non-finite (or delivers one non-finite detection when there is none),
    raised as :class:`NonFiniteFrame` with the finite rest.

    Parameters
    ----------
    inner : the perception being wrapped. cfg : per-frame fault probabilities.
    rng : the injector's own random stream (so injected faults do not shift the
        perception noise).
    """

    def __init__(self, inner: Perception, cfg: FaultConfig, rng: np.random.Generator) -> None:
        self.inner, self.cfg, self.rng = inner, cfg, rng
        self.reset_tracker = False

    def detect(self, scene: Scene, rng: np.random.Generator) -> UncertainBoxes | None:
        u = self.rng.random(4)
        self.reset_tracker = bool(u[3] < self.cfg.tracker_reset)
        dets = self.inner.detect(scene, rng)
        if u[2] < self.cfg.exception:
            raise InjectedFault("injected perception failure")
        if u[0] < self.cfg.empty:
            return None  # a dropped frame
        if u[1] < self.cfg.nan:
            if len(dets):
                bad = int(self.rng.integers(len(dets)))
                self.rng.integers(6)  # the parameter made NaN (kept: the same stream)
                raise NonFiniteFrame(dets.select(np.arange(len(dets)) != bad), 1)
            raise NonFiniteFrame(dets, 1)
        return dets


def guarded_detect(perception: Perception, scene: Scene, rng: np.random.Generator,
                   counts: FaultCounts) -> tuple[UncertainBoxes, bool]:
    """One perception frame that cannot raise.

    A perception mode returns ``None`` for a dropped frame (no message: distinct from a
    frame that saw no objects, which is an empty ``UncertainBoxes``) and raises
    :class:`NonFiniteFrame` for non-finite detections.

    Returns
    -------
    detections : the finite detections of the frame (empty after an exception).
    degraded : True when the frame was faulty, so the planner should brake.
    """
    t = f"t={scene.time:.1f}s"
    empty = UncertainBoxes(np.zeros((0, 6)), ids=np.zeros(0, dtype=np.int64), frame="road",
                           origin=scene.ego[:2])
    try:
        dets = perception.detect(scene, rng)
    except NonFiniteFrame as exc:
        counts.add("nan", f"{t} dropped {exc.dropped} non-finite detection(s)")
        return exc.boxes, True
    except Exception as exc:  # noqa: BLE001 - any perception failure is handled here
        counts.add("exception", f"{t} perception raised {type(exc).__name__}: {exc}")
        return empty, True
    if dets is None:
        counts.add("empty", f"{t} perception frame dropped (no detections delivered)")
        return empty, True
    return dets, False

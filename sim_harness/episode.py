"""One closed-loop episode -> one row of metrics.

Per policy step: the perception frame (guarded against faults), the tracker, the
horizon prediction of every track, a plan every ``replan_every`` steps (or comfortable
braking when the frame was faulty), one control of the plan sent to highway-env, and
the metrics. The IDM peer skips perception and planning and lets highway-env drive.
Before every step the scenario's event script (:mod:`sim_harness.scenarios`) acts on
the road; its events are drawn from the seed and the scenario alone, so every arm of a
sweep meets the same events (fixed exposure, docs/design.md, "scenarios"). Every random
stream is derived from the episode seed, so a seed gives the same row.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim_harness.calibrate import calibrated, detection_calibrator, fit_calibration
from sim_harness.config import SimConfig
from sim_harness.conflict_log import ConflictLog
from sim_harness.conflict_metrics import collisions_per_km
from sim_harness.env_adapter import HighwayAdapter, Scene
from sim_harness.errors import HullUnavailable
from sim_harness.faults import FaultCounts, FaultInjector, guarded_detect
from sim_harness.forecast import predict_tracks
from sim_harness.forecast_model import forecast_label
from sim_harness.horizon_calibration import fit_horizon_calibration
from sim_harness.latency import DelayLine
from sim_harness.metrics import EpisodeMetrics
from sim_harness.perception import make_perception
from sim_harness.planner import Plan, Planner
from sim_harness.scenarios import Event, get_scenario
from sim_harness.tracker import Tracker
from uncertain_objects import Hulls, UncertainBoxes
from uncertain_objects.boxes import box_corners

STAGES = ("env", "perceive", "tracker", "prediction", "planner", "metrics")
#: The columns that name an episode's setting and seed (the first of every row).
KEY_COLUMNS = ("scenario", "perception", "hull", "p", "miscalibration", "latency_s", "seed")
#: A scripted event counts as met by a collision when the ego crashes within this many
#: seconds after it [s].
EVENT_COLLISION_WINDOW_S = 5.0


def check_hull_method(method: str, perception: str = "noise") -> None:
    """Refuse, before an episode starts, a hull method that cannot run here."""
    if method == "calibrated" and perception == "oracle":
        raise HullUnavailable(
            "hull 'calibrated' needs uncertain perception (noise or detector), not "
            "'oracle'; use median, paper, joint or sampled")


@dataclass
class Frame:
    """What the video draws at one step: the scene, the confirmed tracks' boxes, their
    current hulls and the rest of the driven plan's states."""

    scene: Scene
    tracks: UncertainBoxes
    hulls: Hulls
    plan: np.ndarray


@dataclass
class EpisodeResult:
    """Metrics row (deterministic), stage timings [s], optional frames and the events met."""

    row: dict
    timings: dict
    frames: list[Frame] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


def event_collisions(events: list[Event], crash_time: float,
                     window_s: float = EVENT_COLLISION_WINDOW_S) -> int:
    """Scripted events followed by the ego's crash (at ``crash_time`` [s], NaN: none)
    within ``window_s`` [s]."""
    if not np.isfinite(crash_time):
        return 0
    return sum(1 for e in events if e.scripted
               and e.time - 1e-9 <= crash_time <= e.time + window_s)


def _true_future(scene: Scene, times: np.ndarray) -> np.ndarray:
    """True footprints (J, N, 4, 2) extrapolated at constant velocity to ``times``."""
    xy = scene.xy[None] + times[:, None, None] * scene.velocity[None]
    return box_corners(xy[..., 0], xy[..., 1], scene.yaw[None], scene.length[None],
                       scene.width[None])


def run_episode(cfg: SimConfig, seed: int, record: bool = False,
                on_step: Callable[[int], None] | None = None) -> EpisodeResult:
    """Run one episode of a setting on the traffic of ``seed``.

    Parameters
    ----------
    cfg : the setting. seed : episode seed (traffic, perception noise, faults).
    record : keep a :class:`Frame` per step for the video.
    """
    check_hull_method(cfg.planner.hull, cfg.perception)
    calibrator = None
    if cfg.policy != "idm" and cfg.planner.hull == "calibrated":
        # noise: one calibration per check time, on track forecasts; detector: the
        # detector's own (a horizon fit costs minutes of detector time per setting;
        # ``sim horizon --perception detector`` measures one)
        calibrator = (fit_calibration(cfg) if cfg.perception == "detector"
                      else fit_horizon_calibration(cfg))
    # the calibrated method's tracker takes calibrated detections (with the option)
    det_calibrator = detection_calibrator(cfg) if cfg.planner.hull == "calibrated" else None
    timings = dict.fromkeys(STAGES, 0.0)
    clock = time.perf_counter
    t0 = clock()
    script = get_scenario(cfg.scenario).script(seed)
    adapter = HighwayAdapter(cfg.env, ego="idm" if cfg.policy == "idm" else "planner")
    adapter.reset(seed)
    script.reset(adapter.env.unwrapped)
    scene = adapter.scene()
    timings["env"] += clock() - t0
    counts = FaultCounts()
    horizon_steps = int(round(cfg.planner.horizon_s / cfg.env.dt))
    metrics = EpisodeMetrics(cfg.env.dt, horizon_steps)
    log = ConflictLog(cfg.env.dt, max(int(round(cfg.planner.check_dt / cfg.env.dt)), 1))
    frames: list[Frame] = []
    if cfg.policy == "idm":
        while True:
            metrics.observe(scene, float(getattr(adapter.vehicle, "action", {}).get(
                "acceleration", 0.0)))
            log.observe(scene)
            if adapter.done:
                break
            t = clock()
            script.update(adapter.env.unwrapped)
            scene = adapter.step(None)
            timings["env"] += clock() - t
            metrics.advance()
        script.finish(adapter.env.unwrapped)
        adapter.close()
        return EpisodeResult(_row(cfg, seed, metrics, counts, log, script.events, scene),
                             timings, events=list(script.events))

    rng = np.random.default_rng([seed, 1])
    perception = make_perception(cfg)
    injector = None
    if cfg.faults.any:
        injector = FaultInjector(perception, cfg.faults, np.random.default_rng([seed, 2]))
        perception = injector
    tracker = Tracker(cfg.tracker)
    delay = DelayLine(cfg.latency_s)
    planner = Planner(cfg.planner, cfg.env, rng=np.random.default_rng([seed, 3]),
                      calibrator=calibrator)
    times = planner.check_times
    plan: Plan | None = None
    step_in_plan = 0
    lost_tracks = 0
    planned = np.zeros(0, dtype=np.int64)  # the track ids of the last plan
    dt = 0.0
    while True:
        log.observe(scene)
        t = clock()
        confirmed = int(np.sum((tracker.tracks.hits >= 2) & (tracker.tracks.misses == 0)))
        dets, degraded = guarded_detect(perception, delay(scene), rng, counts)
        dets = calibrated(det_calibrator, dets)
        timings["perceive"] += clock() - t
        t = clock()
        ego_v = scene.ego[3] * np.array([np.cos(scene.ego[2]), np.sin(scene.ego[2])])
        tracker.velocity_prior = ego_v
        if injector is not None and injector.reset_tracker:
            tracker.reset()
        tracker.step(dets, dt)
        tracks = tracker.checked()
        if confirmed > 0 and not np.any(tracker.tracks.hits >= 2):
            counts.add("tracker_reset", f"t={scene.time:.1f}s tracker lost all "
                       f"{confirmed} confirmed tracks")
            lost_tracks = cfg.tracker.confirm_hits
        elif lost_tracks:
            lost_tracks -= 1
        degraded |= lost_tracks > 0
        timings["tracker"] += clock() - t
        fresh = cfg.tracker.tentative_checks and bool(np.setdiff1d(tracks.ids, planned).size)
        replan = plan is None or step_in_plan >= cfg.planner.replan_every \
            or plan.kind == "brake" or degraded or fresh
        if degraded:
            t = clock()
            plan = planner.brake(scene.ego, scene.ego_length, scene.lanes_y)
            step_in_plan = 0
            timings["planner"] += clock() - t
        elif replan:
            t = clock()
            preds = predict_tracks(tracks, times, cfg.tracker.noise,
                                   origin=scene.ego[:2], forecast=cfg.tracker.forecast,
                                   braking=cfg.tracker.braking_forecast,
                                   model=cfg.tracker.forecast_model,
                                   lanes_y=scene.lanes_y if cfg.tracker.lane_forecast
                                   else None)
            timings["prediction"] += clock() - t
            t = clock()
            plan = planner.plan(scene.ego, scene.ego_length, scene.ego_width, scene.lanes_y,
                                preds, _true_future(scene, times))
            planned = tracks.ids.copy()
            step_in_plan = 0
            timings["planner"] += clock() - t
            t = clock()
            metrics.observe_hulls(scene, tracks.truth, plan.hulls_now, plan.hulls_end)
            metrics.observe_plan(plan.hull_blocked_only, plan.kind == "emergency", plan.risk)
            log.observe_plan(plan.candidates, plan.conflicts, plan.chosen)
            timings["metrics"] += clock() - t
        action = plan.controls[step_in_plan]
        metrics.observe(scene, float(action[0]))
        if record:
            frames.append(Frame(scene, tracks.boxes(origin=scene.ego[:2]), plan.hulls_now,
                                plan.states[step_in_plan:].copy()))
        if adapter.done:
            break
        t = clock()
        script.update(adapter.env.unwrapped)
        scene = adapter.step(action)
        timings["env"] += clock() - t
        step_in_plan += 1
        dt = cfg.env.dt
        metrics.advance()
        if on_step is not None:
            on_step(metrics.step)
    script.finish(adapter.env.unwrapped)
    adapter.close()
    for stage, seconds in getattr(_inner(perception), "timings", {}).items():
        timings[stage] = seconds  # parts of "perceive" (detector perception)
    t = clock()
    row = _row(cfg, seed, metrics, counts, log, script.events, scene)
    timings["metrics"] += clock() - t
    return EpisodeResult(row, timings, frames, list(script.events))


def _inner(perception):
    """The perception mode behind a fault injector."""
    return getattr(perception, "inner", perception)


def _row(cfg: SimConfig, seed: int, metrics: EpisodeMetrics, counts: FaultCounts,
         log: ConflictLog, events: list[Event], last: Scene) -> dict:
    level_free = cfg.policy == "idm" or cfg.planner.hull == "median"
    row = {
        "scenario": cfg.scenario,
        "perception": cfg.perception,
        "hull": cfg.hull_label,
        "p": float("nan") if level_free else cfg.planner.p,
        "miscalibration": cfg.noise.miscalibration,
        "latency_s": cfg.latency_s,
        "seed": int(seed),
        "forecast": forecast_label(cfg.tracker.forecast),
        # noise: the horizon calibration's traffic; detector: the detector's own fit
        "calibrated_on": ("" if cfg.policy == "idm" or cfg.planner.hull != "calibrated"
                          else "detector" if cfg.perception == "detector"
                          else cfg.calibrated_on),
    }
    row.update(metrics.row())
    row.update(counts.row())
    crash_time = last.time if last.crashed else float("nan")
    row["events"] = sum(1 for e in events if e.scripted)
    row["observed_events"] = sum(1 for e in events if not e.scripted)
    row["event_collisions"] = event_collisions(events, crash_time)
    row["collisions_per_km"] = collisions_per_km(int(row["collided"]),
                                                 max(row["distance_m"], 0.0))
    row.update(log.row(last.ego_length, last.ego_width))
    return row

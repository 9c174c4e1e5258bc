"""One closed-loop episode -> one row of metrics.

Per policy step: the perception frame (guarded against faults), the tracker, the
horizon prediction of every track, a plan every ``replan_every`` steps (or comfortable
braking when the frame was faulty), one control of the plan sent to highway-env, and
the metrics. The IDM peer skips perception and planning and lets highway-env drive.
Every random stream is derived from the episode seed, so a seed gives the same row.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sim_harness.config import SimConfig
from sim_harness.env_adapter import HighwayAdapter, Scene
from sim_harness.faults import FaultCounts, FaultInjector, guarded_detect
from sim_harness.forecast import predict_tracks
from sim_harness.hulls import check_hull_method
from sim_harness.metrics import EpisodeMetrics
from sim_harness.perception import make_perception
from sim_harness.planner import Plan, Planner
from sim_harness.tracker import Tracker
from uncertain_objects.boxes import box_corners

STAGES = ("env", "perceive", "tracker", "prediction", "planner", "metrics")


@dataclass
class Frame:
    """What the video draws at one step."""

    scene: Scene
    track_mean: np.ndarray
    hulls: list
    plan: np.ndarray


@dataclass
class EpisodeResult:
    """Metrics row (deterministic), stage timings [s] and optional frames."""

    row: dict
    timings: dict
    frames: list[Frame] = field(default_factory=list)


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
    calibration = None
    if cfg.policy != "idm" and cfg.planner.hull == "calibrated":
        from sim_harness.calibrate import fit_calibration

        calibration = fit_calibration(cfg)
    timings = dict.fromkeys(STAGES, 0.0)
    clock = time.perf_counter
    t0 = clock()
    adapter = HighwayAdapter(cfg.env, ego="idm" if cfg.policy == "idm" else "planner")
    scene = adapter.reset(seed)
    timings["env"] += clock() - t0
    counts = FaultCounts()
    horizon_steps = int(round(cfg.planner.horizon_s / cfg.env.dt))
    metrics = EpisodeMetrics(cfg.env.dt, horizon_steps)
    frames: list[Frame] = []
    if cfg.policy == "idm":
        while True:
            metrics.observe(scene, float(getattr(adapter.vehicle, "action", {}).get(
                "acceleration", 0.0)))
            if adapter.done:
                break
            t = clock()
            scene = adapter.step(None)
            timings["env"] += clock() - t
            metrics.advance()
        adapter.close()
        return EpisodeResult(_row(cfg, seed, metrics, counts), timings)

    rng = np.random.default_rng([seed, 1])
    perception = make_perception(cfg)
    injector = None
    if cfg.faults.any:
        injector = FaultInjector(perception, cfg.faults, np.random.default_rng([seed, 2]))
        perception = injector
    tracker = Tracker(cfg.tracker)
    planner_cfg = cfg.planner
    if calibration is not None:  # joint hulls at the calibrated level
        planner_cfg = replace(cfg.planner, hull="joint", p=calibration.level)
    planner = Planner(planner_cfg, cfg.env, rng=np.random.default_rng([seed, 3]))
    times = planner.check_times
    plan: Plan | None = None
    step_in_plan = 0
    lost_tracks = 0
    dt = 0.0
    while True:
        t = clock()
        confirmed = int(np.sum((tracker.tracks.hits >= 2) & (tracker.tracks.misses == 0)))
        dets, degraded = guarded_detect(perception, scene, rng, counts)
        timings["perceive"] += clock() - t
        t = clock()
        ego_v = scene.ego[3] * np.array([np.cos(scene.ego[2]), np.sin(scene.ego[2])])
        tracker.velocity_prior = ego_v
        if injector is not None and injector.reset_tracker:
            tracker.reset()
        det_cov = dets.cov if calibration is None else calibration.apply(dets.mean, dets.cov)
        tracker.step(dets.mean, det_cov, dets.truth, dt)
        tracks = tracker.confirmed()
        if confirmed > 0 and not np.any(tracker.tracks.hits >= 2):
            counts.add("tracker_reset", f"t={scene.time:.1f}s tracker lost all "
                       f"{confirmed} confirmed tracks")
            lost_tracks = cfg.tracker.confirm_hits
        elif lost_tracks:
            lost_tracks -= 1
        degraded |= lost_tracks > 0
        timings["tracker"] += clock() - t
        replan = plan is None or step_in_plan >= cfg.planner.replan_every \
            or plan.kind == "brake" or degraded
        if degraded:
            t = clock()
            plan = planner.brake(scene.ego, scene.ego_length, scene.lanes_y)
            step_in_plan = 0
            timings["planner"] += clock() - t
        elif replan:
            t = clock()
            pm, pc = predict_tracks(tracks, times, cfg.tracker.process_noise)
            timings["prediction"] += clock() - t
            t = clock()
            plan = planner.plan(scene.ego, scene.ego_length, scene.ego_width, scene.lanes_y,
                                pm, pc, _true_future(scene, times))
            step_in_plan = 0
            timings["planner"] += clock() - t
            t = clock()
            metrics.observe_hulls(scene, tracks.truth, plan.hulls_now, plan.hulls_end)
            metrics.observe_plan(plan.hull_blocked_only, plan.kind == "emergency", plan.risk)
            timings["metrics"] += clock() - t
        action = plan.controls[step_in_plan]
        metrics.observe(scene, float(action[0]))
        if record:
            frames.append(Frame(scene, tracks.box_params()[0], list(plan.hulls_now),
                                plan.states[step_in_plan:].copy()))
        if adapter.done:
            break
        t = clock()
        scene = adapter.step(action)
        timings["env"] += clock() - t
        step_in_plan += 1
        dt = cfg.env.dt
        metrics.advance()
        if on_step is not None:
            on_step(metrics.step)
    adapter.close()
    for stage, seconds in getattr(_inner(perception), "timings", {}).items():
        timings[stage] = seconds  # parts of "perceive" (detector perception)
    return EpisodeResult(_row(cfg, seed, metrics, counts), timings, frames)


def _inner(perception):
    """The perception mode behind a fault injector."""
    return getattr(perception, "inner", perception)


def _row(cfg: SimConfig, seed: int, metrics: EpisodeMetrics, counts: FaultCounts) -> dict:
    level_free = cfg.policy == "idm" or cfg.planner.hull == "median"
    row = {
        "perception": cfg.perception,
        "hull": cfg.hull_label,
        "p": float("nan") if level_free else cfg.planner.p,
        "miscalibration": cfg.noise.miscalibration,
        "seed": int(seed),
    }
    row.update(metrics.row())
    row.update(counts.row())
    return row

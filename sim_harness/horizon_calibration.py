"""The ``calibrated`` hull fitted on the tracks' forecasts, one calibration per horizon step.

A planner checks its candidates against hulls of the tracks *predicted* to each check
time, not of detections. What those hulls must cover is where the vehicle really is at
that time, so the harness calibrates them on exactly that (docs/design.md, "horizon
calibration"): it drives held-out traffic of the setting's scenario (seeds from
:data:`~sim_harness.calibrate.HELD_OUT_SEED`, disjoint from every episode's) with the
reference driver of :mod:`sim_harness.scenarios.drive` (true lead, IDM braking, no lane
changes), runs the setting's own perception (noise with its miscalibration, or the
detector), latency, tracker and forecast, and pairs every confirmed track's box
predicted to check time ``tau_j`` with the footprint its true vehicle has at that time.
Per horizon step ``j`` one :class:`uncertain_objects.Calibrator` is fitted on those pairs
(variance scales per class, then a conformal level per class and distance bin, the
distance from the ego when the forecast was made).

Exchangeability, which the conformal level rests on, holds only approximately: pairs of
one episode are correlated (consecutive forecasts of one vehicle), so the held-out
coverage (:func:`horizon_coverage`) is the check, reported per step with intervals.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from sim_harness.calibrate import DISTANCE_BINS, HELD_OUT_SEED, calibrated, detection_calibrator
from sim_harness.config import FaultConfig, PlannerConfig, SimConfig
from sim_harness.env_adapter import HighwayAdapter
from sim_harness.forecast import predict_tracks
from sim_harness.latency import DelayLine
from sim_harness.metrics import true_corners
from sim_harness.perception import make_perception
from sim_harness.risk_allocation import horizon_levels
from sim_harness.scenarios import get_scenario
from sim_harness.scenarios.drive import reference_accel
from sim_harness.tracker import Tracker
from uncertain_objects import Calibrator, UncertainBoxes, confidence_hulls
from uncertain_objects.stats import cluster_interval, wilson

#: Held-out episodes the horizon calibration drives, each this long whatever the
#: setting's episodes are. Detector perception (only ``sim horizon`` fits it; closed-loop
#: episodes use the detector's own calibration): 32, about 25 s each on 2 cores. One
#: episode's pairs share its vehicles and scenes, so few episodes are few independent
#: draws: in `cruise` (nominal 0.9, the must-show options, the same 16 other episodes
#: scored) calibrated hulls held 0.866-0.899 per step fitted on 16 (0.4 s 3.4 points
#: under) and 0.907-0.928 fitted on 32; at nominal 0.95 on an older code 0.70-0.89
#: fitted on 1, 0.88-0.91 on 4, 0.925-0.944 on 16.
FIT_EPISODES = {"noise": 3, "detector": 32}
FIT_DURATION_S = 30.0


@dataclass(frozen=True)
class HorizonCalibrator:
    """One :class:`uncertain_objects.Calibrator` per forecast time.

    Attributes
    ----------
    times : (J + 1,) forecast times [s] from now, the planner's check times.
    calibrators : one per time, fitted on forecasts to that time.
    pairs : the (forecast, truth) pairs each was fitted on.
    """

    times: tuple[float, ...]
    calibrators: tuple[Calibrator, ...]
    pairs: tuple[int, ...]

    def at(self, j: int) -> Calibrator:
        """The calibrator of horizon step ``j`` (0: now)."""
        if not 0 <= j < len(self.calibrators):
            raise ValueError(f"horizon step must lie in [0, {len(self.calibrators) - 1}], "
                             f"got {j}")
        return self.calibrators[j]


@dataclass
class ForecastPairs:
    """Per horizon step: forecast boxes (centred on the ego at forecast time, the sensor
    origin they carry kept at the ego), the true footprints (K, 4, 2) at that time and
    the episode (index into the seeds driven) of each block of pairs."""

    times: np.ndarray
    boxes: list[list[UncertainBoxes]]
    corners: list[list[np.ndarray]]
    episodes: list[list[int]]

    def episode_of(self, j: int) -> np.ndarray:
        """(K,) the episode of each of step j's stacked pairs."""
        return np.concatenate([np.full(len(b), e, dtype=np.int64)
                               for b, e in zip(self.boxes[j], self.episodes[j])]
                              or [np.zeros(0, dtype=np.int64)])

    def step(self, j: int) -> tuple[UncertainBoxes | None, np.ndarray]:
        """Step j's boxes and footprints, stacked (None and no rows when there are none)."""
        if not self.boxes[j]:
            return None, np.zeros((0, 4, 2))
        return UncertainBoxes.concatenate(self.boxes[j]), np.concatenate(self.corners[j])


def forecast_pairs(cfg: SimConfig, seeds) -> ForecastPairs:
    """Drive ``seeds`` of the setting's scenario with the reference driver and pair
    each confirmed track's forecast to every check time with its vehicle's true
    footprint then (see the module docstring)."""
    planner = cfg.planner
    dt = cfg.env.dt
    every = int(round(planner.check_dt / dt))
    n_checks = int(round(planner.horizon_s / planner.check_dt))
    times = planner.check_dt * np.arange(n_checks + 1)
    boxes: list[list[UncertainBoxes]] = [[] for _ in times]
    corners: list[list[np.ndarray]] = [[] for _ in times]
    episodes: list[list[int]] = [[] for _ in times]
    scenario = get_scenario(cfg.scenario)
    det_calibrator = detection_calibrator(cfg)
    for episode, seed in enumerate(seeds):
        adapter = HighwayAdapter(cfg.env, ego="planner")
        script = scenario.script(int(seed))
        try:
            adapter.reset(int(seed))
            env = adapter.env.unwrapped
            script.reset(env)
            perception = make_perception(cfg)
            tracker = Tracker(cfg.tracker)
            delay = DelayLine(cfg.latency_s)
            rng = np.random.default_rng([int(seed), 11])
            scene, step, step_dt = adapter.scene(), 0, 0.0
            truth_at: list[dict[int, np.ndarray]] = []
            made: list[tuple[int, np.ndarray, list[UncertainBoxes], np.ndarray]] = []
            while True:
                truth_at.append(true_corners(scene))
                ego_v = scene.ego[3] * np.array([np.cos(scene.ego[2]), np.sin(scene.ego[2])])
                tracker.velocity_prior = ego_v
                tracker.step(calibrated(det_calibrator,
                                        perception.detect(delay(scene), rng)), step_dt)
                if step % planner.replan_every == 0:
                    tracks = tracker.confirmed()
                    if len(tracks):
                        preds = predict_tracks(tracks, times, cfg.tracker.noise,
                                               origin=scene.ego[:2],
                                               forecast=cfg.tracker.forecast,
                                               braking=cfg.tracker.braking_forecast,
                                               model=cfg.tracker.forecast_model,
                                               lanes_y=scene.lanes_y
                                               if cfg.tracker.lane_forecast else None)
                        made.append((step, scene.ego[:2].copy(), preds,
                                     np.asarray(tracks.truth)))
                if adapter.done:
                    break
                script.update(env)
                scene = adapter.step(np.array([reference_accel(scene), 0.0]))
                step, step_dt = step + 1, dt
            script.finish(env)
        finally:
            adapter.close()
        for s, ego_xy, preds, truth in made:
            for j in range(times.size):
                at = s + j * every
                if at >= len(truth_at):
                    break
                seen = truth_at[at]
                keep = [k for k, t in enumerate(truth) if int(t) in seen]
                if not keep:
                    continue
                shift = (-float(ego_xy[0]), -float(ego_xy[1]), 0.0)
                boxes[j].append(preds[j].select(np.asarray(keep)).transform(
                    shift, frame="ego-centred"))
                corners[j].append(np.stack([seen[int(truth[k])] for k in keep]) - ego_xy)
                episodes[j].append(episode)
    return ForecastPairs(times, boxes, corners, episodes)


def planner_levels(planner: PlannerConfig) -> np.ndarray:
    """The planner's hull level per check time (its risk allocation)."""
    n_checks = int(round(planner.horizon_s / planner.check_dt))
    return horizon_levels(planner.p, planner.check_dt, n_checks, planner.risk_allocation)


def calibration_key(cfg: SimConfig) -> SimConfig:
    """The part of a setting the horizon calibration depends on (the hull method,
    faults, the label and the episodes' length do not count), with the scenario it
    drives (``cfg.calibrated_on``: the setting's own, or its ``calibration_scenario``
    on the setting's scene)."""
    p = cfg.planner
    planner = replace(PlannerConfig(), p=p.p, horizon_s=p.horizon_s, check_dt=p.check_dt,
                      replan_every=p.replan_every, risk_allocation=p.risk_allocation)
    return replace(cfg, planner=planner, faults=FaultConfig(), label="", policy="planner",
                   env=replace(cfg.env, duration=FIT_DURATION_S),
                   scenario=cfg.calibrated_on, calibration_scenario=None)


def fit_episode_count(cfg: SimConfig, episodes: int | None = None) -> int:
    """Held-out episodes a horizon fit of ``cfg`` drives: ``episodes``, or
    :data:`FIT_EPISODES` for its perception."""
    return FIT_EPISODES[cfg.perception] if episodes is None else int(episodes)


def fit_horizon_calibration(cfg: SimConfig, episodes: int | None = None) -> HorizonCalibrator:
    """The setting's horizon calibrator, fitted on held-out episodes (cached per
    process and setting; ``episodes`` None: :data:`FIT_EPISODES`)."""
    if cfg.perception not in FIT_EPISODES:
        raise ValueError(f"hull 'calibrated' is fitted for perception noise or detector, got "
                         f"{cfg.perception!r}")
    n = fit_episode_count(cfg, episodes)
    if n < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    return _fit(calibration_key(cfg), n)


@lru_cache(maxsize=16)
def _fit(cfg: SimConfig, episodes: int) -> HorizonCalibrator:
    pairs = forecast_pairs(cfg, range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    levels = planner_levels(cfg.planner)
    cals, counts = [], []
    for j in range(pairs.times.size):
        bx, truth = pairs.step(j)
        if bx is None:
            raise ValueError(f"no forecast pairs at {pairs.times[j]:g} s: the held-out "
                             f"episodes confirmed no track; drive more of them")
        cals.append(Calibrator.fit(bx, truth, p_levels=(float(levels[j]),),
                                   distance_bins=DISTANCE_BINS,
                                   per_axis=cfg.calibration_per_axis))
        counts.append(len(bx))
    return HorizonCalibrator(tuple(float(t) for t in pairs.times), tuple(cals), tuple(counts))


def horizon_coverage(cfg: SimConfig, methods, seeds, calibrator: HorizonCalibrator | None = None
                     ) -> dict:
    """Held-out coverage of each hull method's forecast hulls per horizon step.

    Parameters
    ----------
    cfg : the setting (its scenario, perception, tracker, forecast and level p).
    methods : hull methods (``calibrated`` needs ``calibrator``, fitted on other seeds).
    seeds : episodes to drive (disjoint from the calibrator's).

    Returns
    -------
    dict: ``times`` (J + 1,), ``levels`` (the hull level per step) and per method
    ``coverage``, ``lo``, ``hi`` (95 % cluster-robust interval over episodes,
    :func:`uncertain_objects.stats.cluster_interval`: pairs of one episode share its
    vehicles and scenes and are far from independent), ``wilson_lo``, ``wilson_hi``
    (the interval over pairs as if they were independent, narrower), ``n`` (pairs)
    and ``per_episode`` (each episode's coverage) per step.
    """
    seeds = list(seeds)
    pairs = forecast_pairs(cfg, seeds)
    levels = planner_levels(cfg.planner)
    out = {"times": pairs.times.tolist(), "levels": levels.tolist()}
    for method in methods:
        cov, lo, hi, wlo, whi, ns, per = [], [], [], [], [], [], []
        for j in range(pairs.times.size):
            bx, truth = pairs.step(j)
            if bx is None:
                for col in (cov, lo, hi, wlo, whi):
                    col.append(float("nan"))
                ns.append(0), per.append([])
                continue
            opts = {}
            if method == "calibrated":
                if calibrator is None:
                    raise ValueError("method 'calibrated' needs a calibrator")
                opts["calibrator"] = calibrator.at(j)
            hulls = confidence_hulls(bx, float(levels[j]), method, **opts)
            inside = np.asarray(hulls.contains(truth), dtype=bool)
            k, n = int(inside.sum()), int(inside.size)
            ep = pairs.episode_of(j)
            ke = np.bincount(ep, weights=inside, minlength=len(seeds))
            ne = np.bincount(ep, minlength=len(seeds))
            a, b = cluster_interval(ke, ne)
            wa, wb = wilson(k, n)
            cov.append(k / n), lo.append(a), hi.append(b), ns.append(n)
            wlo.append(float(wa)), whi.append(float(wb))
            per.append([float(x / m) if m else float("nan") for x, m in zip(ke, ne)])
        out[method] = {"coverage": cov, "lo": lo, "hi": hi, "wilson_lo": wlo,
                       "wilson_hi": whi, "n": ns, "per_episode": per}
    return out

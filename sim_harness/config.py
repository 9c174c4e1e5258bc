"""Typed configuration of the closed-loop harness: frozen dataclasses, one default each.

Every bundle is a frozen dataclass with a ``default_config()`` constructor; changes go
through :func:`dataclasses.replace`, so a configuration is a value that can be sent to
a worker process, hashed into a setting key and written next to its results.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sim_harness.forecast_model import MODELS as FORECAST_MODELS
from sim_harness.forecast_model import ForecastFit
from uncertain_objects import HullMethod

ENV_IDS = ("highway-fast-v0", "highway-v0")
PERCEPTION_MODES = ("oracle", "noise", "detector")
#: The ego's actuator limits [m/s^2]: emergency braking about 0.8 g (a passenger car on
#: dry asphalt, as hard as the scripted leads brake) and highway-env's default +5. The
#: planner brakes at most ``PlannerConfig.brake_max`` of it.
ACCEL_RANGE = (-8.0, 5.0)
VEHICLE_SIZES = ("highway-env", "kitti")
#: KITTI car sizes (length, width) [m]: mean, std, lower and upper clip, as in the
#: synthetic data the detector trained on (detector.synth.layout).
KITTI_CAR_SIZE = ((3.88, 1.63), (0.43, 0.10), (2.8, 1.35), (5.2, 2.0))
#: The hull methods: the library's, one name meaning one construction everywhere.
HULL_METHODS = tuple(m.value for m in HullMethod)
#: The scenarios' names, the keys of :data:`sim_harness.scenarios.SCENARIOS` (named here
#: because the scenarios' configs import this module).
SCENARIO_NAMES = ("cruise", "dense", "cut_in", "braking_lead", "aggressive")
#: How the planner spreads its miss budget over the horizon (:class:`PlannerConfig`).
RISK_ALLOCATIONS = ("uniform", "linear")


def _choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def _positive(name: str, value: float) -> None:
    if not (value > 0):
        raise ValueError(f"{name} must be positive, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """The highway-env scene.

    Parameters
    ----------
    env_id : ``highway-fast-v0`` (default) or ``highway-v0``.
    lanes : number of lanes.
    vehicles : number of other vehicles.
    density : highway-env's ``vehicles_density``.
    duration : episode length [s].
    policy_frequency : ego decisions per second [Hz].
    simulation_frequency : integration steps per second [Hz]; a multiple of
        ``policy_frequency``.
    vehicle_size : ``highway-env`` (every vehicle 5.0 x 2.0 m, highway-env's own) or
        ``kitti`` (each other vehicle drawn from KITTI's car sizes, the sizes the
        detector was trained on: length 3.88 +- 0.43 m in [2.8, 5.2], width
        1.63 +- 0.10 m in [1.35, 2.0]; the ego keeps highway-env's size).
    """

    env_id: str = "highway-fast-v0"
    lanes: int = 3
    vehicles: int = 15
    density: float = 1.0
    duration: float = 30.0
    policy_frequency: int = 5
    simulation_frequency: int = 5
    vehicle_size: str = "highway-env"

    def __post_init__(self) -> None:
        _choice("env_id", self.env_id, ENV_IDS)
        _choice("vehicle_size", self.vehicle_size, VEHICLE_SIZES)
        if self.lanes < 1:
            raise ValueError(f"lanes must be >= 1, got {self.lanes!r}")
        if self.vehicles < 0:
            raise ValueError(f"vehicles must be >= 0, got {self.vehicles!r}")
        _positive("density", self.density)
        _positive("duration", self.duration)
        _positive("policy_frequency", self.policy_frequency)
        if self.simulation_frequency % self.policy_frequency:
            raise ValueError(
                f"simulation_frequency must be a multiple of policy_frequency "
                f"({self.policy_frequency}), got {self.simulation_frequency!r}")

    @property
    def dt(self) -> float:
        """Policy step [s]."""
        return 1.0 / self.policy_frequency

    @property
    def substeps(self) -> int:
        """Integration steps per policy step."""
        return self.simulation_frequency // self.policy_frequency


@dataclass(frozen=True)
class NoiseConfig:
    """Noise perception: true boxes plus distance-dependent Gaussian noise.

    The reported standard deviation at distance ``d`` [m] from the ego is
    ``std0 + slope * d`` per component; the noise actually drawn has
    ``miscalibration`` times that std (1 = calibrated, 2 = variance under-reported
    fourfold).

    Parameters
    ----------
    range_m : detection range [m] around the ego.
    pos_std0, pos_std_slope : position std [m] and its growth [m/m].
    yaw_std0, yaw_std_slope : heading std [rad] and its growth [rad/m].
    extent_std0, extent_std_slope : std of log length and log width, and its growth [1/m].
    miss_prob0, miss_prob_slope : probability of missing an object, and its growth [1/m].
    false_positives : mean number of false detections per frame (Poisson).
    miscalibration : real std over reported std.
    """

    range_m: float = 80.0
    pos_std0: float = 0.1
    pos_std_slope: float = 0.005
    yaw_std0: float = 0.02
    yaw_std_slope: float = 0.0005
    extent_std0: float = 0.03
    extent_std_slope: float = 0.0005
    miss_prob0: float = 0.02
    miss_prob_slope: float = 0.002
    false_positives: float = 0.1
    miscalibration: float = 1.0

    def __post_init__(self) -> None:
        _positive("range_m", self.range_m)
        _positive("miscalibration", self.miscalibration)
        for name in ("pos_std0", "pos_std_slope", "yaw_std0", "yaw_std_slope", "extent_std0",
                     "extent_std_slope", "miss_prob0", "miss_prob_slope", "false_positives"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class TrackerConfig:
    """Constant-velocity Kalman tracker.

    Parameters
    ----------
    process_noise : spectral density of the white-noise acceleration [m^2/s^3].
    gate_chi2 : Mahalanobis gate on the position innovation (chi2, 2 dof).
    birth_speed_std : std of a new track's velocity around the ego's [m/s].
    max_misses : a track dies after this many frames without a detection.
    confirm_hits : detections before a track is handed to the planner (a new track's
        velocity is still the prior's, and its predicted hull would span lanes).
    min_measurement_std : floor on a detection's position noise [m] in the filter
        (:func:`sim_harness.tracker.measurement_floor`). With zero reported variance
        (oracle perception) the filter would trust every position exactly, its
        predicted covariance would shrink to the process noise, and a braking or
        lane-changing car would fall out of the gate, its track re-born and never
        confirmed. Reported noise above the floor is used as it is.
    position_floor : keep each track's position covariance at least its last
        detection's (:func:`sim_harness.tracker.position_floor`): for detectors whose
        errors repeat from frame to frame (a lidar detector sees a car's same near side
        in consecutive scans), which the filter's averaging would otherwise hide.
    lateral_noise : the filter's spectral density across the road [m^2/s^3] (None:
        ``process_noise`` on both axes). Highway traffic accelerates far less across
        the road than along it, so a smaller lateral density gives a steadier lateral
        velocity and narrower forecasts; it must still follow a lane change
        (about 1 m/s^2 across the road for 2-3 s) within the gate.
    forecast : the forecast over the planning horizon (:func:`sim_harness.forecast.
        predict_tracks`): None (default) predicts with the filter's own white-noise
        model at ``process_noise``; a :class:`~sim_harness.forecast_fit.ForecastFit`
        adds the fitted traffic's longitudinal and lateral (lane-change) forecast
        error to each track's estimation uncertainty instead.
    maneuver_noise : spectral density along the road [m^2/s^3] of the association's
        second pass (None: no second pass): a track that no detection fits within the
        gate is predicted again from its previous state at this density along the road
        (the filter's own across it) and offered the detections left over, and updated
        from that prediction when one fits. Without it a lead braking at 6-8 m/s^2
        leaves the constant-velocity gate within a second at every noise level, its
        track dies after ``max_misses`` frames and the new one is not confirmed for
        ``confirm_hits`` more: the planner loses the lead while it brakes. Its price:
        under-reported noise (miscalibration 2) lets outliers that the gate would drop
        pull the velocity (docs/design.md, "tracker").
    maneuver_lateral_noise : the maneuver pass's density across the road [m^2/s^3]
        (None: the filter's own). highway-env's MOBIL cars start a lane change at up to
        6-7 m/s across the road within one 0.2 s frame; with a lateral density small
        enough for steady lanes (``lateral_noise`` 0.02) the car leaves the gate across
        the road in the frame it starts, its track coasts in its old lane and dies,
        and the planner sees no car in the lane it enters until the new track is
        confirmed (docs/design.md, "tracker").
    tentative_checks : the planner also checks against tentative tracks seen in the
        current frame with at least two hits (:meth:`sim_harness.tracker.Tracker.checked`),
        and replans at once when such a track first appears: a car met at a short gap
        (a dense start, a car revealed by occlusion) acts on the plan one frame after
        it is first seen instead of after ``confirm_hits`` frames and the next planning
        step. Off by default: such a track's velocity rests on two frames.
    initiation_speed_std : along-road speed std [m/s] of the two-point initiation
        pass (None: off; :func:`sim_harness.tracker.tracker_step`): a track born last
        frame that no detection fits within the gate of its birth prior (the ego's
        velocity, ``birth_speed_std``) is offered the detections left over as if its
        speed were unknown within this std, and takes the two positions' difference as
        its velocity. Without it a stopped car seen from 25 m/s falls 5 m outside its
        predicted position one frame after birth, is born again every frame and is
        never confirmed.
    braking_forecast : forecast a track that brakes harder than
        :data:`sim_harness.forecast.BRAKING_THRESHOLD` (its smoothed acceleration
        estimate, :func:`sim_harness.tracker.update_accel`) at that deceleration down
        to standstill instead of at constant velocity (the mean only; the covariance is
        the forecast's). A constant-velocity forecast of a lead braking at 7 m/s^2
        tells the planner that comfortable braking leaves room when it does not.
    calibrate_detections : with the ``calibrated`` hull method, the detections' covariances
        are calibrated before the tracker as well (:func:`sim_harness.calibrate.
        detection_calibrator`: the detection calibrator's variance scales, fitted on
        held-out frames), so that the filter weighs them by their real noise; the
        other methods' trackers take the detections as reported.
    lane_forecast : the forecast's lateral mean stops at the lane centre a track moves
        towards (:func:`sim_harness.forecast.lane_bound`) instead of crossing it at
        constant lateral velocity: a car ending its lane change is not forecast into
        the lane beyond.
    forecast_model : the fitted forecast's error model (``mixture``, default: lateral
        lane-change mode moment-matched; ``lane_keep``: lane keeping only, lane changes
        left to the hull's level; ``quantile``; :func:`sim_harness.forecast_model.
        predicted_covariance`). Not used without ``forecast``.
    """

    process_noise: float = 0.5
    gate_chi2: float = 13.8
    birth_speed_std: float = 6.0
    max_misses: int = 3
    confirm_hits: int = 3
    min_measurement_std: float = 0.1
    position_floor: bool = False
    forecast: ForecastFit | None = None
    lateral_noise: float | None = None
    maneuver_noise: float | None = 50.0
    maneuver_lateral_noise: float | None = None
    tentative_checks: bool = False
    braking_forecast: bool = False
    initiation_speed_std: float | None = 20.0
    lane_forecast: bool = False
    calibrate_detections: bool = False
    forecast_model: str = "mixture"

    def __post_init__(self) -> None:
        _positive("process_noise", self.process_noise)
        _choice("forecast_model", self.forecast_model, FORECAST_MODELS)
        if self.lateral_noise is not None:
            _positive("lateral_noise", self.lateral_noise)
        if self.maneuver_noise is not None:
            _positive("maneuver_noise", self.maneuver_noise)
        if self.maneuver_lateral_noise is not None:
            _positive("maneuver_lateral_noise", self.maneuver_lateral_noise)
        if self.initiation_speed_std is not None:
            _positive("initiation_speed_std", self.initiation_speed_std)
        if self.forecast is not None and not isinstance(self.forecast, ForecastFit):
            raise ValueError(f"forecast must be a ForecastFit or None, got "
                             f"{type(self.forecast).__name__}")
        _positive("gate_chi2", self.gate_chi2)
        _positive("birth_speed_std", self.birth_speed_std)
        if not (self.min_measurement_std >= 0):
            raise ValueError(f"min_measurement_std must be >= 0, got "
                             f"{self.min_measurement_std!r}")
        if self.max_misses < 0:
            raise ValueError(f"max_misses must be >= 0, got {self.max_misses!r}")


    @property
    def maneuver(self):
        """The maneuver pass's density (along, across) the road: ``maneuver_noise``
        along it; across it ``maneuver_lateral_noise``, or the filter's own."""
        if self.maneuver_lateral_noise is not None:
            return (self.maneuver_noise, self.maneuver_lateral_noise)
        n = self.noise
        across = n if np.isscalar(n) else n[1]
        return (self.maneuver_noise, across)

    @property
    def noise(self):
        """The filter's spectral density: one number, or (along, across) the road."""
        if self.lateral_noise is None:
            return self.process_noise
        return (self.process_noise, self.lateral_noise)


@dataclass(frozen=True)
class PlannerConfig:
    """Sampling planner over lanes and target speeds, with a QP-smoothed speed profile.

    Parameters
    ----------
    hull : ``median | paper | joint | sampled | calibrated``.
    p : confidence level of the hulls.
    horizon_s : planning horizon [s].
    check_dt : time between collision checks [s]; the ego and the objects are swept
        between checks.
    speed_deltas : target speeds relative to the current one [m/s].
    max_speed : speed limit [m/s].
    accel_max, brake_comfort, brake_max : acceleration limits [m/s^2].
    replan_every : policy steps between plans (the plan's controls drive in between).
    gap_margin : longitudinal margin kept behind a hull in the QP [m].
    headway_s : the checked ego footprint reaches this time headway ahead [s].
    standstill_gap : the checked ego footprint reaches this much further ahead at every
        speed [m] (0, default: none), so the ego stops at least this far behind a hull:
        far enough to steer out from behind a stopped car (docs/design.md, "Standstill
        gap").
    standstill_gap_speed : the gap shrinks linearly from ``standstill_gap`` at standstill
        to none at this speed [m/s] (inf, default: the full gap at every speed), so that it
        keeps the ego back from a stopped car without making it brake for a cut-in at speed.
    risk_weight : metres of progress one unit of ``risk_bound`` is worth [m].
    risk_top_k : number of best safe candidates (by progress) scored with
        ``risk_bound`` (0: none; 1: only the chosen plan's bound is computed and
        reported; >= 2, default 3: the bound takes part in the choice, progress minus
        ``risk_weight`` times the bound).
    n_directions : support directions of joint and sampled hulls.
    mc_samples : Monte Carlo samples per hull of the sampled and paper methods (the
        library defaults, 1062 at p = 0.95 and 10000, cost too much per planning step; fewer
        samples make sampled hulls larger, never less covering, at the same delta).
    risk_allocation : how the plan's miss budget, ``J (1 - p)`` over the J check steps,
        is spread over them (:func:`sim_harness.risk_allocation.horizon_levels`):
        ``uniform`` (default: level p at every step) or ``linear`` (a step's miss
        probability proportional to its time ahead, so near steps get higher levels and
        far ones, which are replanned before they come, lower levels).
    hard_horizon_s : conflicts up to this time ahead make a candidate unsafe [s] (None:
        the whole horizon); a conflict later only costs ``far_conflict_cost`` metres of
        progress per check interval, since the plan is replanned every
        ``replan_every`` steps long before it gets there. The QP's gaps come from the
        hulls within this time too.
    far_conflict_cost : see ``hard_horizon_s`` [m].
    contingency_s : commit time [s] of contingency checks (None, default: each candidate
        is checked as planned over the whole horizon). With it a candidate is checked
        as its own speed profile for ``contingency_s``, then braking at ``brake_max`` in
        the same lateral path (:func:`sim_harness.controller.fallback_profile`), and
        scored by its own progress: a plan is accepted when the ego can drive it until
        the next plans and still brake clear of every hull, so a far step's wide hull
        asks for a way out, not for slowing down now. A multiple of the policy step, at
        least the replanning interval, at most the horizon.
    ignore_unavoidable_beside : conflicts with a vehicle beside the ego (its mean box
        outside the ego's lane band) that every candidate has, the stop included, do
        not block (:meth:`sim_harness.planner.Planner.unavoidable_beside`): wide hulls
        of neighbours under poor perception would otherwise make the ego brake, which
        cannot avoid them; the speed QP then takes its gaps from the leads only (mean
        box in the ego's band).
    forward_only : clip each object's hulls at later check times to the half-plane
        ahead of the rear of its hull now (:func:`sim_harness.check_sets.forward_only`):
        vehicles never reverse, so the clip keeps the plan's union bound and removes
        the backward tail of a stopped car's forecast hull.
    fallback_brake : the deceleration [m/s^2] of the contingency fallbacks and of the
        stopping reach they are checked with (None, default: ``brake_max``); between
        ``brake_comfort`` and ``brake_max``. Below ``brake_max`` it keeps a reserve: a
        plan is accepted only if the ego can still stop at this rate, while the hard
        stop and the emergency brake at ``brake_max``, so a fallback that stops being
        clear (a lane it swerves into fills, a forecast is wrong) leaves harder braking
        to fall back on (docs/design.md, "Contingency checks").
    lead_brake : with contingency checks, the deceleration [m/s^2] every other vehicle
        is assumed able to brake at from now to standstill when the fallbacks are
        checked (None, default: the forecast as it is). Each object's hull at a check
        time is stretched back along the road by how far short of its forecast a
        vehicle braking that hard stops (:func:`sim_harness.check_sets.braking_envelope`):
        a fallback clear of it brakes clear of a lead that brakes at up to that rate at
        any moment, the responsibility-sensitive-safety assumption on the vehicle
        ahead, which a constant-velocity forecast does not make.
    lattice : the candidates of :func:`sim_harness.lattice.generate` instead of
        ``speed_deltas`` x lanes (False, default): target speeds every ``speed_step``
        m/s within what ``accel_max`` and ``brake_comfort`` reach over the horizon, lane
        keeping and a change to each neighbouring lane over each of
        ``lane_change_durations`` [s] (minimum-jerk paths the controller tracks with
        their heading fed forward), and an IDM follower of the lead in the current lane.
    speed_step : spacing of the lattice's target speeds [m/s].
    lane_change_durations : the lattice's lane-change durations [s].
    lane_value_s : time beyond the horizon [s] over which a candidate's end lane is
        valued (0, default: progress within the horizon only). A candidate then scores
        its progress plus the distance it could still cover in that time in its target
        lane, at most ``max_speed`` and no further than the lane's nearest predicted
        lead ahead reaches (:meth:`sim_harness.planner.Planner.lane_values`): without
        it a lane change that pays off only after the horizon, such as moving out from
        behind a slow lead at the same speed, is never chosen.
    """

    hull: str = "joint"
    p: float = 0.95
    horizon_s: float = 3.2
    check_dt: float = 0.4
    speed_deltas: tuple[float, ...] = (-5.0, 0.0, 5.0)
    max_speed: float = 30.0
    accel_max: float = 2.0
    brake_comfort: float = 3.0
    brake_max: float = 5.0
    replan_every: int = 2
    gap_margin: float = 2.0
    headway_s: float = 0.8
    standstill_gap: float = 0.0
    standstill_gap_speed: float = float("inf")
    risk_weight: float = 20.0
    risk_top_k: int = 3
    n_directions: int = 32
    mc_samples: int = 1000
    risk_allocation: str = "uniform"
    hard_horizon_s: float | None = None
    far_conflict_cost: float = 10.0
    ignore_unavoidable_beside: bool = False
    contingency_s: float | None = None
    lane_value_s: float = 0.0
    forward_only: bool = False
    lead_brake: float | None = None
    fallback_brake: float | None = None
    lattice: bool = False
    speed_step: float = 1.0
    lane_change_durations: tuple[float, ...] = (3.0, 4.0, 5.0)

    def __post_init__(self) -> None:
        _choice("hull", self.hull, HULL_METHODS)
        _positive("speed_step", self.speed_step)
        if not (np.isfinite(self.standstill_gap) and self.standstill_gap >= 0):
            raise ValueError(f"standstill_gap must be finite and >= 0 [m], got "
                             f"{self.standstill_gap!r}")
        if not self.standstill_gap_speed > 0:  # nan fails too
            raise ValueError(f"standstill_gap_speed must be > 0 [m/s] (inf: every speed), "
                             f"got {self.standstill_gap_speed!r}")
        durations = tuple(self.lane_change_durations)
        if not durations or not all(np.isfinite(d) and d > 0 for d in durations):
            raise ValueError(f"lane_change_durations must be positive durations [s], got "
                             f"{self.lane_change_durations!r}")
        if self.lead_brake is not None:
            if not (np.isfinite(self.lead_brake) and self.lead_brake > 0):
                raise ValueError(f"lead_brake must be a positive deceleration [m/s^2], "
                                 f"got {self.lead_brake!r}")
            if self.contingency_s is None:
                raise ValueError("lead_brake needs contingency checks (contingency_s): it "
                                 "is what the fallbacks are checked against")
        if not (np.isfinite(self.lane_value_s) and self.lane_value_s >= 0):
            raise ValueError(f"lane_value_s must be finite and >= 0, got {self.lane_value_s!r}")
        if self.contingency_s is not None:
            _positive("contingency_s", self.contingency_s)
            if self.contingency_s > self.horizon_s:
                raise ValueError(f"contingency_s must be at most horizon_s {self.horizon_s}, "
                                 f"got {self.contingency_s!r}")
        _choice("risk_allocation", self.risk_allocation, RISK_ALLOCATIONS)
        if not (0.0 < self.p < 1.0):
            raise ValueError(f"p must lie in (0, 1), got {self.p!r}")
        for name in ("horizon_s", "check_dt", "max_speed", "accel_max", "brake_comfort",
                     "brake_max"):
            _positive(name, getattr(self, name))
        if self.brake_max > -ACCEL_RANGE[0] or self.brake_max < self.brake_comfort:
            raise ValueError(f"brake_max must lie in [brake_comfort {self.brake_comfort:g}, "
                             f"{-ACCEL_RANGE[0]:g}] (the actuator's), got {self.brake_max!r}")
        if self.fallback_brake is not None and not (
                self.brake_comfort <= self.fallback_brake <= self.brake_max):
            raise ValueError(f"fallback_brake must lie in [brake_comfort {self.brake_comfort:g}, "
                             f"brake_max {self.brake_max:g}], got {self.fallback_brake!r}")
        if self.hard_horizon_s is not None:
            _positive("hard_horizon_s", self.hard_horizon_s)
        if not (self.far_conflict_cost >= 0):
            raise ValueError(f"far_conflict_cost must be >= 0, got {self.far_conflict_cost!r}")
        if self.replan_every < 1:
            raise ValueError(f"replan_every must be >= 1, got {self.replan_every!r}")


def fallback_decel(planner: PlannerConfig) -> float:
    """The contingency fallbacks' deceleration [m/s^2]: ``fallback_brake``, else
    ``brake_max``."""
    return planner.brake_max if planner.fallback_brake is None else planner.fallback_brake


def contingency_steps(planner: PlannerConfig, dt: float) -> int | None:
    """Policy steps of ``dt`` [s] a candidate is driven before its contingency brakes
    (None: no contingency checks); ValueError unless ``contingency_s`` is a multiple of
    ``dt`` and at least the replanning interval."""
    c = planner.contingency_s
    if c is None:
        return None
    n = int(round(c / dt))
    if abs(n * dt - c) > 1e-9 or n < planner.replan_every:
        raise ValueError(f"contingency_s must be a multiple of the policy step {dt:g} s "
                         f"and at least the replanning interval "
                         f"{planner.replan_every * dt:g} s, got {c!r}")
    return n


@dataclass(frozen=True)
class FaultConfig:
    """Injected faults, each a per-frame probability (all zero: no faults).

    Parameters
    ----------
    empty : the perception frame comes back empty.
    nan : a detection comes back with NaN entries.
    exception : perception raises.
    tracker_reset : the tracker loses all its tracks.
    """

    empty: float = 0.0
    nan: float = 0.0
    exception: float = 0.0
    tracker_reset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("empty", "nan", "exception", "tracker_reset"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], got {v!r}")

    @property
    def any(self) -> bool:
        return any((self.empty, self.nan, self.exception, self.tracker_reset))

    @classmethod
    def standard(cls) -> FaultConfig:
        """The ``--faults`` mix: each fault on about 3% of frames."""
        return cls(empty=0.03, nan=0.03, exception=0.03, tracker_reset=0.03)


@dataclass(frozen=True)
class DetectorSettings:
    """Detector perception (:mod:`sim_harness.detector_perception`).

    Parameters
    ----------
    model : registry key or checkpoint path of the detector (None: the bundled
        default, L1 & Dropout, with its calibration).
    passes : MC passes T per frame (ignored by configurations without dropout).
    mode : MC scheme (None: the configuration's own).
    min_score : detections scoring below are dropped before tracking.
    lidar : ``default`` (the sensor the detector was trained on) or ``fast`` (32 beams,
        coarser azimuth; quicker, but not what the detector saw in training).
    half_extent : half side of the square 360-degree grid map [m].
    threads : torch CPU threads.
    """

    model: str | None = None
    passes: int = 15
    mode: str | None = None
    min_score: float = 0.5
    lidar: str = "default"
    half_extent: float = 51.2
    threads: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.passes, bool) or not isinstance(self.passes, int) or self.passes < 1:
            raise ValueError(f"passes must be an integer >= 1, got {self.passes!r}")
        if not (0.0 <= self.min_score < 1.0):
            raise ValueError(f"min_score must lie in [0, 1), got {self.min_score!r}")
        _choice("lidar", self.lidar, ("default", "fast"))
        _positive("half_extent", self.half_extent)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads!r}")


@dataclass(frozen=True)
class SimConfig:
    """One episode setting: scene, perception, tracker, planner, faults.

    Parameters
    ----------
    perception : ``oracle | noise | detector``.
    policy : ``planner`` (ours) or ``idm`` (highway-env's own IDM/MOBIL ego).
    scenario : the scenario whose event script the episode runs
        (:func:`sim_harness.scenarios.get_scenario`; ``cruise``, the default, scripts
        nothing). ``env`` is the scene it runs on: the CLI fills it from the
        scenario's own ``env`` (docs/design.md, "scenarios").
    latency_s : age of every perception frame [s] (:mod:`sim_harness.latency`; 0: none).
    label : the value written to the ``hull`` column (the hull method, ``oracle``
        or ``idm``).
    calibration_scenario : whose traffic the ``calibrated`` hull's horizon calibration
        drives (:mod:`sim_harness.horizon_calibration`): None (default) the setting's
        own scenario, hazards included; a name, that scenario's script on the setting's
        scene, e.g. ``cruise`` to calibrate on nominal traffic and meet the scripted
        hazards only in the episodes, as a fleet calibrated on everyday logs would.
    calibration_per_axis : the ``calibrated`` hull's calibrations (the horizon
        calibration and, with ``tracker.calibrate_detections``, the detections') fit one
        position variance scale per road axis, along and across, instead of one for
        both (:meth:`uncertain_objects.Calibrator.fit`, ``per_axis``): a forecast errs
        more along the road than across it.
    """

    env: EnvConfig = field(default_factory=EnvConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    detector: DetectorSettings = field(default_factory=DetectorSettings)
    perception: str = "noise"
    policy: str = "planner"
    label: str = ""
    scenario: str = "cruise"
    latency_s: float = 0.0
    calibration_scenario: str | None = None
    calibration_per_axis: bool = False

    def __post_init__(self) -> None:
        _choice("perception", self.perception, PERCEPTION_MODES)
        _choice("policy", self.policy, ("planner", "idm"))
        _choice("scenario", self.scenario, SCENARIO_NAMES)
        if self.calibration_scenario is not None:
            _choice("calibration_scenario", self.calibration_scenario, SCENARIO_NAMES)
        if not (0.0 <= self.latency_s < 1.0):
            raise ValueError(f"latency_s must lie in [0, 1) s, got {self.latency_s!r}")
        contingency_steps(self.planner, self.env.dt)

    @property
    def hull_label(self) -> str:
        return self.label or self.planner.hull

    @property
    def calibrated_on(self) -> str:
        """The scenario whose traffic the horizon calibration drives."""
        return self.calibration_scenario or self.scenario

    def to_dict(self) -> dict:
        return asdict(self)


def default_config() -> SimConfig:
    """The default setting: noise perception, joint hulls at p = 0.95, highway-fast-v0."""
    return SimConfig()


def oracle_peer(cfg: SimConfig) -> SimConfig:
    """Our planner on oracle perception (true boxes, zero variance): the ``oracle`` row."""
    return replace(cfg, perception="oracle", planner=replace(cfg.planner, hull="median"),
                   noise=replace(cfg.noise, miscalibration=1.0), label="oracle",
                   latency_s=0.0)


def idm_peer(cfg: SimConfig) -> SimConfig:
    """highway-env's own IDM/MOBIL ego: the ``idm`` row."""
    return replace(cfg, perception="oracle", policy="idm",
                   planner=replace(cfg.planner, hull="median"),
                   noise=replace(cfg.noise, miscalibration=1.0), label="idm", latency_s=0.0)

"""Sampling planner: lanes x target speeds, FCL checks against swept hulls, a QP speed profile.

Each plan rolls out the tracking controller (:mod:`sim_harness.controller`) for every
candidate (keep lane, change left, change right, each at a few target speeds; or the
finer lattice of :mod:`sim_harness.lattice`) over the horizon, sweeps the ego footprint
between collision-check times, and checks it against the confidence hulls of the tracked
objects' predictions, swept between the same times, through
:class:`uncertain_objects.CollisionChecker`. The best safe candidate's speed
profile is smoothed by :class:`sim_harness.speed_qp.SpeedQP` under the gaps the hulls
leave; the smoothed trajectory is rolled out and checked again, and is driven only if it
is safe (else the raw candidate is). With no safe candidate the ego brakes at full
deceleration in its lane. All geometry is in the road frame (``docs/design.md``,
frames) [m]. Hulls come from :func:`uncertain_objects.confidence_hulls` as one
:class:`uncertain_objects.Hulls` batch per planning step; the planner builds no hull.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from sim_harness.check_sets import (
    boxes_of,
    braking_envelope,
    forward_only,
    meets_any,
    per_step,
    swept_sets,
)
from sim_harness.config import EnvConfig, PlannerConfig, contingency_steps, fallback_decel
from sim_harness.controller import (
    ControllerGains,
    Rollout,
    fallback_profile,
    rollout,
    speed_profile,
)
from sim_harness.lattice import LatticeConfig, generate
from sim_harness.risk_allocation import horizon_levels
from sim_harness.speed_qp import NO_GAP, SpeedQP
from uncertain_objects import (
    CollisionChecker,
    Hulls,
    UncertainBoxes,
    confidence_hulls,
    risk_bounds,
)
from uncertain_objects.boxes import box_corners
from uncertain_objects.polygons import Rings, point_bounds

LANE_CHANGE_COST = 3.0  # [m] of progress a lane change must buy
#: [m] of progress per second a lattice lane change is slower than the fastest pace: the
#: slower changes are chosen when the fastest is blocked, not for the few centimetres
#: of progress their smaller heading buys.
LANE_PACE_COST = 1.0
FALLBACK_MIN_S = 1.2  # [s] conflict-free time a fallback candidate must keep
REACH_MARGIN = 15.0  # [m] around the candidates' centres within which objects are checked


class References(NamedTuple):
    """The candidates' references for the tracking controller.

    Attributes
    ----------
    lane : (C,) target lane. y : (C,) lane centres, or (C, K) a path's offset at the
    middle of each policy step [m]. v : (C, K) speeds at the end of each policy step
    [m/s]. yaw : (C, K) the path's heading fed forward, or None (lane centres) [rad].
    pace : (C,) seconds a lane change is slower than the lattice's fastest (0 for
    the others).
    """

    lane: np.ndarray
    y: np.ndarray
    v: np.ndarray
    yaw: np.ndarray | None
    pace: np.ndarray


@dataclass(frozen=True)
class Plan:
    """The trajectory to drive.

    Attributes
    ----------
    controls : (K, 2) [accel [m/s^2], steer [rad]] per policy step.
    states : (K + 1, 4) rolled-out ego states [x, y, yaw, speed].
    lane : target lane index. kind : ``candidate``, ``smoothed``, ``emergency`` or
    ``brake`` (a fault fallback).
    blocked : (C,) candidates the hulls blocked. blocked_true : (C,) candidates the true
    boxes blocked (None when no truth was given).
    hulls_now, hulls_end : Hulls, each track's hull at the plan's start and at the end
    of the horizon.
    risk : ``risk_bound`` of the driven plan when it was computed, else NaN.
    candidates : (C, K + 1, 4) rolled-out candidate states (for drawing and the conflict
    metrics, :mod:`sim_harness.conflict_log`).
    conflicts : (C, J) the hulls block candidate c in check interval j (None for the
    fault fallback, which checks nothing).
    chosen : index of the candidate driven (before smoothing); -1 for a brake that is no
    candidate.
    """

    controls: np.ndarray
    states: np.ndarray
    lane: int
    kind: str
    blocked: np.ndarray
    blocked_true: np.ndarray | None
    hulls_now: Hulls
    hulls_end: Hulls
    risk: float
    candidates: np.ndarray
    conflicts: np.ndarray | None = None
    chosen: int = -1

    @property
    def hull_blocked_only(self) -> bool:
        """Whether a candidate was blocked by the hulls but allowed by the true boxes."""
        if self.blocked_true is None:
            return False
        return bool(np.any(self.blocked & ~self.blocked_true))


_QP_CACHE: dict[tuple, SpeedQP] = {}


def _speed_qp(n: int, dt: float, accel_max: float, brake_max: float) -> SpeedQP:
    key = (n, dt, accel_max, brake_max)
    if key not in _QP_CACHE:  # compiled once per process and shape
        _QP_CACHE[key] = SpeedQP(n, dt, accel_max, brake_max)
    return _QP_CACHE[key]


class Planner:
    """Plans an ego trajectory against predicted uncertain objects.

    Parameters
    ----------
    cfg : planner settings (hull method, level p, horizon, limits).
    env : the scene's timing (policy step and integration substeps).
    rng : randomness for the sampled and paper hull methods.
    calibrator : the ``calibrated`` hull method's calibrator (required for it): a
        :class:`~sim_harness.horizon_calibration.HorizonCalibrator` (one per horizon
        step, fitted on track forecasts; what episodes use) or one
        :class:`uncertain_objects.Calibrator` for every step.
    """

    def __init__(self, cfg: PlannerConfig, env: EnvConfig,
                 rng: np.random.Generator | None = None, calibrator=None) -> None:
        self.cfg, self.env = cfg, env
        self.dt = env.dt
        self.K = int(round(cfg.horizon_s / self.dt))
        self.check_every = int(round(cfg.check_dt / self.dt))
        if self.check_every < 1 or abs(self.check_every * self.dt - cfg.check_dt) > 1e-9:
            raise ValueError(f"check_dt must be a multiple of the policy step {self.dt}, "
                             f"got {cfg.check_dt!r}")
        if self.K % self.check_every:
            raise ValueError(f"horizon_s must be a multiple of check_dt {cfg.check_dt}, "
                             f"got {cfg.horizon_s!r}")
        self.J = self.K // self.check_every
        self.rng = rng if rng is not None else np.random.default_rng(0)
        # The QP brakes at most comfortably; harder braking is the emergency fallback's.
        self.qp = _speed_qp(self.K, self.dt, cfg.accel_max, cfg.brake_comfort)
        self._ego_size = (5.0, 2.0)
        if cfg.hull == "calibrated" and calibrator is None:
            raise ValueError("hull 'calibrated' needs a calibrator")
        self.calibrator = calibrator
        self.levels = horizon_levels(cfg.p, cfg.check_dt, self.J, cfg.risk_allocation)
        #: check intervals whose conflicts block a candidate (the rest cost progress)
        self.n_hard = self.J if cfg.hard_horizon_s is None else min(
            self.J, max(1, int(np.ceil(cfg.hard_horizon_s / cfg.check_dt - 1e-9))))
        #: policy steps a candidate is driven before its contingency brakes (None: off)
        self.commit = contingency_steps(cfg, self.dt)
        #: the lane the last plan drove to (None before the first): candidates pay the
        #: lane-change cost for leaving it, so a lane change once begun is not undone
        #: for free at the next plan because the ego has not yet crossed the lane line
        self.target_lane: int | None = None

    @property
    def check_times(self) -> np.ndarray:
        """Collision-check times (J + 1,) from now [s]."""
        return self.cfg.check_dt * np.arange(self.J + 1)

    # -- geometry ---------------------------------------------------------------------
    def ego_swept(self, ro: Rollout, length: float, width: float,
                  against: list[tuple[np.ndarray, np.ndarray]] | None = None) -> Rings:
        """Per candidate, per check interval: hull of the ego footprints within it, as one
        :class:`uncertain_objects.polygons.Rings` batch of C x J sets, candidate by
        candidate.

        ``against``: optionally, per check interval, the bounding boxes (lo, hi), each
        (M_j, 2), of everything the sets will be checked against. A set whose bounding
        box meets none of its interval's (touching counts as meeting) is handed on as
        that box, a rectangle that meets none of those obstacles either, so every such
        check has the answer the hull would give, at a fraction of the cost.
        """
        c = ro.fine.shape[0]
        m = self.check_every * self.env.substeps
        f = ro.fine
        corners = box_corners(f[..., 0], f[..., 1], f[..., 2], length, width)  # (C, F, 4, 2)
        # The footprint reaches a time headway ahead, so a plan keeps a following gap
        # and does not close in on a slower vehicle just beyond the horizon. With
        # contingency checks every step of the fallback is checked itself, so only the
        # last interval reaches ahead, by the distance the fallback still needs to stop.
        reach = self.reach(f[..., 3])[..., None] * np.stack([np.cos(f[..., 2]),
                                                             np.sin(f[..., 2])], axis=-1)
        ahead = corners[:, :, :2] + reach[:, :, None, :]  # the two front corners, moved
        pts = np.concatenate([corners, ahead], axis=2)  # (C, F, 6, 2)
        # interval j holds fine steps j m .. (j + 1) m: one gather for every candidate
        steps = np.arange(self.J)[:, None] * m + np.arange(m + 1)[None, :]  # (J, m + 1)
        sets = pts[:, steps].reshape(c * self.J, -1, 2)
        if against is None:
            return swept_sets(sets)
        lo, hi = point_bounds(sets)
        need = meets_any(lo.reshape(c, self.J, 2), hi.reshape(c, self.J, 2), against)
        return swept_sets(sets, need.ravel(), lo, hi)

    def reach(self, v: np.ndarray) -> np.ndarray:
        """How far ahead of its front the checked footprint reaches [m], per fine step of
        speeds v (C, F) [m/s]: ``headway_s`` times the speed; with contingency checks
        zero, except in the last check interval, where it is the fallback's stopping
        distance ``v^2 / (2 a)``, ``a`` its deceleration (:func:`~sim_harness.config.
        fallback_decel`; the fallback has not stopped by the horizon's end when it
        started fast); plus the standstill gap, ``standstill_gap`` at standstill and
        shrinking linearly to 0 at ``standstill_gap_speed`` (:meth:`gap`)."""
        v = np.maximum(v, 0.0)
        gap = self.gap(v)
        if self.commit is None:
            return self.cfg.headway_s * v + gap
        m = self.check_every * self.env.substeps
        last = np.arange(v.shape[-1]) >= (self.J - 1) * m
        return np.where(last, v * v / (2.0 * fallback_decel(self.cfg)), 0.0) + gap

    def gap(self, v: np.ndarray) -> np.ndarray | float:
        """The standstill gap [m] at speeds v >= 0 [m/s]: ``standstill_gap`` times
        ``1 - v / standstill_gap_speed``, not below 0 (the full gap when that speed is
        inf)."""
        g, vs = self.cfg.standstill_gap, self.cfg.standstill_gap_speed
        if g == 0.0 or not np.isfinite(vs):
            return g
        return g * np.clip(1.0 - v / vs, 0.0, 1.0)

    def object_swept(self, hulls: list[Hulls]) -> list[Hulls]:
        """Per check interval j: each object's hulls at j and j + 1 together
        (:meth:`uncertain_objects.Hulls.swept_over`: one hull computation for all)."""
        return Hulls.swept_over(hulls[:self.J + 1])

    def truth_swept(self, corners: np.ndarray) -> list[Rings]:
        """Per check interval j: each true footprint (J + 1, N, 4, 2) at j and j + 1
        together (one hull computation for every interval)."""
        n = corners.shape[1]
        if n == 0:
            return [Rings(np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64))] * self.J
        flat = swept_sets(np.concatenate([corners[:-1], corners[1:]], axis=2).reshape(
            self.J * n, -1, 2))
        return [flat[j * n:(j + 1) * n] for j in range(self.J)]

    def select(self, ego: Rings, rows) -> Rings:
        """The swept sets of candidates ``rows`` from :meth:`ego_swept`'s batch."""
        rows = np.atleast_1d(np.asarray(rows, dtype=np.int64))
        return ego[(rows[:, None] * self.J + np.arange(self.J)[None, :]).ravel()]

    def _n_candidates(self, ego) -> int:
        return len(ego) // self.J if isinstance(ego, Rings) else len(ego)

    def blocked(self, ego: Rings | list[list[np.ndarray]], obstacles: list) -> np.ndarray:
        """(C,) whether any swept ego polygon of a candidate meets a swept obstacle."""
        return self.conflicts(ego, obstacles).any(axis=1)

    def conflicts(self, ego: Rings | list[list[np.ndarray]], obstacles: list) -> np.ndarray:
        """(C, J) whether a candidate's swept polygon meets a swept obstacle per interval:
        one time-indexed :class:`uncertain_objects.CollisionChecker` for all steps.
        ``ego``: :meth:`ego_swept`'s batch, or per candidate a list of J polygons."""
        if len(ego) == 0 or sum(len(o) for o in obstacles) == 0:
            return np.zeros((self._n_candidates(ego), len(obstacles)), dtype=bool)
        checker = CollisionChecker(per_step(obstacles))
        return np.asarray(checker.query_trajectories(ego).by_step, dtype=bool)

    def conflict_hits(self, ego: Rings | list[list[np.ndarray]], obstacles: list
                      ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`conflicts` and, per candidate, interval and obstacle, whether they meet
        (C, J, M), M the obstacles per interval (the same tracks in each)."""
        n_obj = max((len(o) for o in obstacles), default=0)
        per = np.zeros((self._n_candidates(ego), len(obstacles), n_obj), dtype=bool)
        if len(ego) == 0 or n_obj == 0:
            return per.any(axis=2), per
        checker = CollisionChecker(per_step(obstacles))
        res = checker.query_trajectories(ego)
        for c, hits in enumerate(res.hits):
            for j, m in hits:
                per[c, int(j), int(m)] = True
        return np.asarray(res.by_step, dtype=bool), per

    def unavoidable_beside(self, per: np.ndarray, predictions: list[UncertainBoxes],
                           near: list[int], ego: np.ndarray, width: float) -> np.ndarray:
        """(J, M) conflicts with a vehicle beside the ego that every candidate has, the
        stop in lane included: no choice avoids them (braking does not move a vehicle
        beside), so they should not make the planner brake.

        A vehicle is beside when its predicted mean box at both ends of the interval
        lies outside the ego's lane band (lateral offset from the ego now of more than
        half the two widths): a cut-in that enters the band is a conflict like any
        other.
        """
        shared = per.all(axis=0)  # (J, M)
        if not shared.any():
            return shared
        y = np.stack([b.mean[near, 1] for b in predictions])  # (J + 1, M)
        w = np.stack([b.width[near] for b in predictions])
        outside = np.abs(y - ego[1]) > 0.5 * (width + w)
        return shared & outside[:-1] & outside[1:]

    # -- planning ---------------------------------------------------------------------
    def checked_profiles(self, v_ref: np.ndarray) -> np.ndarray:
        """The speed profiles (C, K) the collision checks see: the candidates' own, or
        with contingency checks each one's fallback (:func:`fallback_profile`)."""
        if self.commit is None:
            return v_ref
        return fallback_profile(v_ref, self.commit, self.dt, fallback_decel(self.cfg))

    def candidates(self, ego: np.ndarray, lanes_y: np.ndarray,
                   predictions: list[UncertainBoxes] | None = None) -> References:
        """The candidates' :class:`References`.

        Every lane (current, left, right) at every target speed (``speed_deltas`` from
        the current one), or with ``lattice`` the candidates of
        :func:`sim_harness.lattice.generate` (target speeds every ``speed_step`` m/s,
        lane keeping and lane changes at each pace of ``lane_change_durations``, an IDM
        follower of the lead in the current lane, judged on ``predictions[0]``); then a
        comfortable stop in the current lane and, last, a stop at full braking
        (``brake_max``): the choice when a lead brakes harder than the comfortable stop
        can answer (it makes the least progress, so it is driven only when every
        gentler candidate is blocked).
        """
        cur = int(np.argmin(np.abs(lanes_y - ego[1])))
        hard = np.maximum(ego[3] - self.cfg.brake_max * self.dt * np.arange(1, self.K + 1),
                          0.0)
        stop = speed_profile(ego[3], np.zeros(1), self.K, self.dt, self.cfg.accel_max,
                             self.cfg.brake_comfort)
        if self.cfg.lattice:
            gap, speed = self._lead(ego, predictions)
            lat = generate(np.r_[ego[:3], max(float(ego[3]), 0.0)], lanes_y,
                           self.lattice_config, gap, speed)
            # Poses every half policy step: the controller steers to the path's offset at
            # the middle of each step and is fed its heading one heading time constant
            # after the step's start (it lags the command by about that): within about
            # 0.1 m of a 3 s lane change at 25 m/s, against 0.6 m fed the step's end.
            t = np.r_[0.0, lat.times]
            lead = self.dt * np.arange(self.K) + ControllerGains().tau_heading
            yaw = _interp_rows(lead, t, np.column_stack([np.full(len(lat.poses), ego[2]),
                                                         lat.poses[:, :, 2]]))
            pace = np.where(lat.kind == "change",
                            lat.duration - min(self.cfg.lane_change_durations), 0.0)
            return References(
                lane=np.r_[lat.target_lane, cur, cur],
                y=np.vstack([lat.poses[:, 0::2, 1], np.full((2, self.K), lanes_y[cur])]),
                v=np.vstack([lat.speed[:, 1::2], stop, hard[None]]),
                yaw=np.vstack([yaw, np.zeros((2, self.K))]), pace=np.r_[pace, 0.0, 0.0])
        lanes = [ln for ln in (cur, cur - 1, cur + 1) if 0 <= ln < lanes_y.size]
        speeds = np.clip(ego[3] + np.asarray(self.cfg.speed_deltas), 0.0, self.cfg.max_speed)
        speeds = np.unique(np.round(speeds, 6))
        lane_idx = np.r_[np.repeat(lanes, speeds.size), cur, cur]
        v_ref = speed_profile(ego[3], np.tile(speeds, len(lanes)), self.K, self.dt,
                              self.cfg.accel_max, self.cfg.brake_comfort)
        return References(lane_idx, lanes_y[lane_idx], np.vstack([v_ref, stop, hard[None]]),
                          None, np.zeros(lane_idx.size))

    @property
    def lattice_config(self) -> LatticeConfig:
        """The lattice of the setting: the planner's horizon, half its policy step, its
        speed limit and comfortable limits, ``speed_step`` and ``lane_change_durations``."""
        return LatticeConfig(horizon_s=self.K * self.dt, dt=0.5 * self.dt,
                             speed_step=self.cfg.speed_step, max_speed=self.cfg.max_speed,
                             accel_max=self.cfg.accel_max, brake=self.cfg.brake_comfort,
                             lane_change_durations=tuple(self.cfg.lane_change_durations))

    def _lead(self, ego: np.ndarray, predictions: list[UncertainBoxes] | None
              ) -> tuple[float, float]:
        """Bumper gap [m] and speed [m/s] of the nearest track ahead whose mean box now is
        in the ego's lane band (inf, 0 without one)."""
        if not predictions or len(predictions[0]) == 0:
            return float("inf"), 0.0
        b = predictions[0]
        length, width = self._ego_size
        dx = b.mean[:, 0] - ego[0]
        band = np.abs(b.mean[:, 1] - ego[1]) < 0.5 * (width + b.width)
        gap = dx - 0.5 * (length + b.length)
        ahead = np.flatnonzero(band & (dx > 0))
        if ahead.size == 0:
            return float("inf"), 0.0
        k = ahead[np.argmin(gap[ahead])]
        v = 0.0 if b.velocity is None else float(b.velocity[k, 0])
        return float(max(gap[k], 0.0)), max(v, 0.0)

    def hull_options(self) -> dict:
        """The options of :func:`uncertain_objects.confidence_hulls` for the setting."""
        method, opts = self.cfg.hull, {}
        if method in ("joint", "sampled", "calibrated"):
            opts["n_directions"] = self.cfg.n_directions
        if method in ("sampled", "paper"):
            opts["rng"] = self.rng
            if self.cfg.mc_samples is not None:
                opts["n_samples"] = int(self.cfg.mc_samples)
        if method == "calibrated":
            opts["calibrator"] = self.calibrator
        return opts

    def hulls(self, boxes: UncertainBoxes, step: int | None = None) -> Hulls:
        """The setting's confidence hulls of some boxes (one library call); ``step``:
        the horizon step the boxes are forecast to, which picks the calibrator of a
        :class:`~sim_harness.horizon_calibration.HorizonCalibrator`."""
        opts = self.hull_options()
        if self.per_step and step is None:
            raise ValueError("hulls that differ by horizon step need the boxes' step")
        if "calibrator" in opts and hasattr(opts["calibrator"], "at"):
            opts["calibrator"] = opts["calibrator"].at(step)
        p = self.cfg.p if step is None else float(self.levels[step])
        return confidence_hulls(boxes, p, self.cfg.hull, **opts)

    @property
    def per_step(self) -> bool:
        """Whether the hulls depend on the horizon step: a horizon calibrator, or a
        level per step (:attr:`levels`, the risk allocation)."""
        return (self.cfg.hull == "calibrated" and hasattr(self.calibrator, "at")) \
            or bool(np.any(self.levels != self.cfg.p))

    def step_hulls(self, predictions: list[UncertainBoxes], near: list[int]
                   ) -> tuple[list[Hulls], list[Hulls]]:
        """Every track's hulls now and at the horizon's end, and the ``near`` tracks'
        hulls at the check times between."""
        if self.per_step:
            ends = [self.hulls(predictions[0], 0), self.hulls(predictions[-1], self.J)]
            mid = [self.hulls(b[near], j) for j, b in enumerate(predictions[1:-1], start=1)]
            return ends, mid
        # One library call for all hulls: its per-call cost dominates at this size.
        n_obj = len(predictions[0])
        flat = self.hulls(UncertainBoxes.concatenate(
            [predictions[0], predictions[-1]] + [b[near] for b in predictions[1:-1]]))
        ends = [flat[:n_obj], flat[n_obj:2 * n_obj]]
        m = len(near)
        mid = [flat[2 * n_obj + j * m: 2 * n_obj + (j + 1) * m] for j in range(self.J - 1)]
        return ends, mid

    def plan(self, ego: np.ndarray, ego_length: float, ego_width: float, lanes_y: np.ndarray,
             predictions: list[UncertainBoxes], true_corners: np.ndarray | None = None) -> Plan:
        """:meth:`_plan`, remembering the plan's lane in :attr:`target_lane`."""
        plan = self._plan(ego, ego_length, ego_width, lanes_y, predictions, true_corners)
        self.target_lane = int(plan.lane)
        return plan

    def _plan(self, ego: np.ndarray, ego_length: float, ego_width: float, lanes_y: np.ndarray,
              predictions: list[UncertainBoxes], true_corners: np.ndarray | None = None) -> Plan:
        """Choose and smooth a trajectory.

        Parameters
        ----------
        ego : (4,) [x, y, yaw, speed]. ego_length, ego_width : [m].
        lanes_y : (L,) lane centres [m].
        predictions : J + 1 UncertainBoxes, the tracks' boxes predicted to
            :attr:`check_times` (the same tracks in each).
        true_corners : optional (J + 1, N, 4, 2) true footprints at the same times (for
            the blocked-share metric only; they never steer the plan).
        """
        self._ego_size = (ego_length, ego_width)
        lane_idx, y_ref, v_ref, yaw_ref, pace = self.candidates(ego, lanes_y, predictions)
        ro = rollout(ego, y_ref, self.checked_profiles(v_ref), self.dt, self.env.substeps,
                     length=ego_length, yaw_ref=yaw_ref)
        # Objects within reach, judged on their mean boxes (hulls are built for them only,
        # except now and at the horizon's end, which the metrics score for every track).
        near = self._near(np.stack([b.corners() for b in predictions]), ro)
        ends, mid = self.step_hulls(predictions, near)
        steps = [ends[0][near]] + mid + [ends[1][near]]
        if self.cfg.lead_brake is not None and near:
            x = np.stack([b.mean[near, 0] for b in predictions])
            vel = predictions[0].velocity
            v = vel[near, 0] if vel is not None else (x[1] - x[0]) / self.check_times[1]
            steps = braking_envelope(steps, x, v, self.check_times, self.cfg.lead_brake)
        if self.cfg.forward_only and near:
            steps = forward_only(steps)
        obstacles = self.object_swept(steps)
        # The ego's swept sets are exact where they may meet a hull or, for the metrics,
        # a true footprint; elsewhere their bounding boxes (the same check answers).
        against = [boxes_of(o) for o in obstacles]
        if true_corners is not None and true_corners.shape[1]:
            cmin, cmax = true_corners.min(axis=2), true_corners.max(axis=2)  # (J + 1, N, 2)
            tlo, thi = np.minimum(cmin[:-1], cmin[1:]), np.maximum(cmax[:-1], cmax[1:])
            hull_only = against
            against = [(np.concatenate([a, tlo[j]]), np.concatenate([b, thi[j]]))
                       for j, (a, b) in enumerate(hull_only)]
        else:
            hull_only = against
        ego_polys = self.ego_swept(ro, ego_length, ego_width, against)
        mask = None
        if self.cfg.ignore_unavoidable_beside:
            raw, per = self.conflict_hits(ego_polys, obstacles)
            mask = self.unavoidable_beside(per, predictions, near, ego, ego_width)
            conflicts = _without(raw, per, mask)
        else:
            conflicts = self.conflicts(ego_polys, obstacles)
        blocked = conflicts[:, :self.n_hard].any(axis=1)
        blocked_true = None
        if true_corners is not None:
            blocked_true = blocked.copy()  # only hull-blocked candidates can differ
            if blocked.any():
                tnear = self._near(true_corners, ro)
                truth = self.truth_swept(true_corners[:, tnear])
                sub = np.flatnonzero(blocked)
                blocked_true[sub] = self.conflicts(self.select(ego_polys, sub),
                                                   truth)[:, :self.n_hard].any(axis=1)
        hulls_now, hulls_end = ends[0], ends[1]
        cur = int(np.argmin(np.abs(lanes_y - ego[1])))
        safe = np.flatnonzero(~blocked)
        if safe.size == 0:
            # No candidate is safe over the whole horizon: drive the one whose first
            # conflict is latest if that leaves time to replan, else brake hard. Among
            # candidates whose first conflicts fall in the same interval the one that
            # travels least wins (it meets the conflict slowest): with contingency
            # checks a comfortable stop and the hard stop often tie, and the comfortable
            # one, replanned before its fallback begins, would never brake hard.
            first = np.argmax(conflicts, axis=1)
            travel = ro.states[:, -1, 0] - ego[0]
            best = int(np.lexsort((travel, -first))[0])
            if first[best] * self.cfg.check_dt >= FALLBACK_MIN_S:
                return Plan(ro.controls[best], ro.states[best], int(lane_idx[best]),
                            "emergency", blocked, blocked_true, hulls_now, hulls_end,
                            float("nan"), ro.states, conflicts, best)
            brake = self._brake(ego, ego_length, lanes_y, self.cfg.brake_max, "emergency",
                                blocked, blocked_true, hulls_now, hulls_end, ro.states)
            return replace(brake, conflicts=conflicts)
        progress = ro.states[safe, -1, 0] - ego[0]
        if self.commit is not None:  # scored by the candidates themselves
            own = rollout(ego, y_ref[safe], v_ref[safe], self.dt, self.env.substeps,
                          length=ego_length, yaw_ref=_rows(yaw_ref, safe))
            progress = own.states[:, -1, 0] - ego[0]
        held = cur if self.target_lane is None or abs(self.target_lane - cur) > 1 \
            else self.target_lane
        score = progress - LANE_CHANGE_COST * (lane_idx[safe] != held) \
            - LANE_PACE_COST * pace[safe] \
            - self.cfg.far_conflict_cost * conflicts[safe, self.n_hard:].sum(axis=1)
        if self.cfg.lane_value_s > 0:
            score = score + self.lane_values(ego[0] + progress, lane_idx[safe], lanes_y,
                                             predictions, ego_length)
        risk = np.full(ro.states.shape[0], np.nan)
        if self.cfg.risk_top_k > 0 and near:
            # The best few safe candidates are also scored by the union bound on their
            # collision probability under the objects' predicted distributions.
            top = np.argsort(-score, kind="stable")[: self.cfg.risk_top_k]
            risk[safe[top]] = self._risks(ro.states[safe[top]], ego_length, ego_width,
                                          [b[near] for b in predictions])
            score = score.copy()
            score[top] -= self.cfg.risk_weight * risk[safe[top]]
            score[np.setdiff1d(np.arange(score.size), top)] = -np.inf
        best = int(safe[np.argmax(score)])
        kind, chosen = "candidate", ro
        pick = best
        leads = None
        if self.cfg.ignore_unavoidable_beside and near:
            # only vehicles whose mean box is in the ego's band are leads for the QP (a
            # neighbour's wide hull is the collision check's to judge, not a gap)
            y = np.stack([b.mean[near, 1] for b in predictions])  # (J + 1, M)
            w = predictions[0].width[near]
            leads = (y, w)
        gaps = self._gaps(ro.states[best], ego_length, ego_width, obstacles, ego[0], leads)
        v_s = self.qp.solve(ego[3], v_ref[best], gaps)
        if v_s is not None:
            ro_s = rollout(ego, y_ref[best:best + 1], self.checked_profiles(v_s[None, :]),
                           self.dt, self.env.substeps, length=ego_length,
                           yaw_ref=_rows(yaw_ref, slice(best, best + 1)))
            polys = self.ego_swept(ro_s, ego_length, ego_width, hull_only)
            c_s = (self.conflicts(polys, obstacles) if mask is None
                   else _without(*self.conflict_hits(polys, obstacles), mask))
            if not c_s[0, :self.n_hard].any() and not self.stalls(ro_s.states[0],
                                                                  ro.states[best]):
                kind, chosen, pick = "smoothed", ro_s, 0
        return Plan(chosen.controls[pick], chosen.states[pick], int(lane_idx[best]), kind,
                    blocked, blocked_true, hulls_now, hulls_end, float(risk[best]), ro.states,
                    conflicts, best)

    def lane_values(self, x_end: np.ndarray, lanes: np.ndarray, lanes_y: np.ndarray,
                    predictions: list[UncertainBoxes], ego_length: float) -> np.ndarray:
        """Distance (C,) each candidate could still cover in ``lane_value_s`` after the
        horizon in its target lane [m].

        The ego would drive at ``max_speed`` but no further than the lane's nearest
        lead ahead of the candidate's end position reaches: its predicted mean box at
        the horizon's end (within half a lane of the lane centre) moving on at its mean
        forecast speed over the horizon. ``x_end``: the candidates' centres at the
        horizon's end (C,) [m]; ``lanes``: their target lanes (C,).
        """
        t2 = self.cfg.lane_value_s
        free = np.full(x_end.shape, self.cfg.max_speed * t2)
        if not len(predictions[-1]):
            return free
        half = 0.5 * float(np.min(np.abs(np.diff(lanes_y)))) if lanes_y.size > 1 else 2.0
        end, start = predictions[-1], predictions[0]
        v = np.maximum((end.mean[:, 0] - start.mean[:, 0]) / self.cfg.horizon_s, 0.0)
        rear = end.mean[:, 0] - 0.5 * end.length  # (N,)
        in_lane = np.abs(end.mean[None, :, 1] - lanes_y[lanes][:, None]) < half  # (C, N)
        gap = rear[None, :] - (x_end[:, None] + 0.5 * ego_length)
        ahead = in_lane & (end.mean[None, :, 0] > x_end[:, None])
        reach = np.where(ahead, np.maximum(gap, 0.0) + v[None, :] * t2, np.inf)
        return np.minimum(free, reach.min(axis=1))

    def _risks(self, states: np.ndarray, length: float, width: float,
               predictions: list[UncertainBoxes]) -> np.ndarray:
        """``uncertain_objects.risk_bounds`` of trajectories (C, K + 1, 4) at the check
        times, in one search (for calibrated hulls, under the calibrator's scaled
        covariances)."""
        s = states[:, :: self.check_every]
        egos = [box_corners(t[:, 0], t[:, 1], t[:, 2], length, width) for t in s]
        if self.cfg.hull == "calibrated" and hasattr(self.calibrator, "at"):
            predictions = [self.calibrator.at(j).apply(b) for j, b in enumerate(predictions)]
        elif self.calibrator is not None and self.cfg.hull == "calibrated":
            predictions = [self.calibrator.apply(b) for b in predictions]
        return risk_bounds(egos, predictions, swept=True)

    def _near(self, corners: np.ndarray, ro: Rollout) -> list[int]:
        """Objects whose footprints (J + 1, N, 4, 2) come within reach of any candidate
        (bounding boxes).

        The region is the bounding box of every candidate's footprints, grown by
        :data:`REACH_MARGIN`; objects outside it cannot meet a candidate or the
        smoothed profile.
        """
        if corners.shape[1] == 0:
            return []
        xy = ro.fine[..., :2].reshape(-1, 2)
        lo = xy.min(axis=0) - REACH_MARGIN
        hi = xy.max(axis=0) + REACH_MARGIN
        cmin, cmax = corners.min(axis=2), corners.max(axis=2)  # (J + 1, N, 2)
        keep = np.all((cmax >= lo) & (cmin <= hi), axis=2).any(axis=0)
        # A follower in the ego's own lane band is the follower's to avoid: checking it
        # would make the ego brake in front of it.
        x0, y0, _, _ = ro.fine[0, 0]
        length, width = self._ego_size
        vmin, vmax = cmin[0], cmax[0]
        behind = (vmax[:, 0] < x0 - length / 2) & (vmax[:, 1] > y0 - width / 2) \
            & (vmin[:, 1] < y0 + width / 2)
        return np.flatnonzero(keep & ~behind).tolist()

    def _gaps(self, states: np.ndarray, length: float, width: float,
              obstacles: list[Hulls], x0: float, leads=None) -> np.ndarray:
        """Furthest admissible travel (K,) behind the hulls in the ego's lateral band [m].

        ``leads``: optional (y (J + 1, M), widths (M,)) of the obstacles' mean boxes;
        then only obstacles whose mean box overlaps the ego's band at either end of
        the interval (0.3 m margin) bound the travel.
        """
        s_max = np.full(self.K, NO_GAP)
        bounds = [o.bounds for o in obstacles]
        # with contingency checks only the committed steps bound the travel: later ones
        # are the fallback's to keep clear
        steps = min(self.K, self.n_hard * self.check_every,
                    self.K if self.commit is None else self.commit)
        for k in range(steps):
            j = min(k // self.check_every, self.J - 1)
            lo, hi = bounds[j]
            if not len(lo):
                continue
            y = states[k + 1, 1]
            # in the ego's lateral band, and ahead of the ego (else not a gap)
            ok = ~((hi[:, 1] < y - width / 2 - 0.3) | (lo[:, 1] > y + width / 2 + 0.3)) \
                & (lo[:, 0] > x0 + length / 2)
            if leads is not None:
                ym, wm = leads
                band = 0.5 * (width + wm) + 0.3
                ok &= (np.abs(ym[j] - y) < band) | (np.abs(ym[j + 1] - y) < band)
            if ok.any():
                s_max[k] = min(s_max[k],
                               float((lo[ok, 0] - x0 - length / 2 - self.cfg.gap_margin).min()))
        return s_max

    def stalls(self, smoothed: np.ndarray, candidate: np.ndarray) -> bool:
        """Whether a smoothed trajectory (K + 1, 4) stands still over the committed steps
        (less than :data:`STALL_M` of travel) where its candidate moves (at least four
        times that; from standstill at 2 m/s^2 it covers 0.64 m in a 0.8 s commit).

        The QP keeps a gap to every car in the ego's band, and a stopped ego cannot
        leave the band of a stopped car just ahead without moving: taking that profile
        every plan would hold it there, though its candidate, which passed the collision
        checks, pulls out."""
        n = self.K if self.commit is None else self.commit
        return bool(smoothed[n, 0] - smoothed[0, 0] < STALL_M
                    and candidate[n, 0] - candidate[0, 0] >= 4.0 * STALL_M)

    def _brake(self, ego, length, lanes_y, decel, kind, blocked, blocked_true, hulls_now,
               hulls_end, candidates) -> Plan:
        lane = int(np.argmin(np.abs(lanes_y - ego[1])))
        v_ref = np.maximum(ego[3] - decel * self.dt * np.arange(1, self.K + 1), 0.0)
        ro = rollout(ego, lanes_y[lane:lane + 1], v_ref[None, :], self.dt, self.env.substeps,
                     length=length)
        return Plan(ro.controls[0], ro.states[0], lane, kind, blocked, blocked_true,
                    hulls_now, hulls_end, float("nan"), candidates)

    def brake(self, ego: np.ndarray, length: float, lanes_y: np.ndarray) -> Plan:
        """The fault fallback: comfortable braking in the nearest lane."""
        empty = np.zeros(0, dtype=bool)
        none = Hulls.empty(self.cfg.p, self.cfg.hull)
        return self._brake(ego, length, lanes_y, self.cfg.brake_comfort, "brake", empty,
                           None, none, none, np.zeros((0, self.K + 1, 4)))


#: Travel [m] over the committed steps under which a smoothed profile counts as standing
#: still (:meth:`Planner.stalls`).
STALL_M = 0.1


def _without(raw: np.ndarray, per: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Conflicts (C, J) of :meth:`Planner.conflict_hits` output without the (J, M)
    conflicts in ``mask`` (``raw`` as it is when there are no obstacles)."""
    return (per & ~mask[None]).any(axis=2) if per.shape[2] else raw


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, row)`` for every row of ``fp`` (R, len(xp)) at once, by numpy's
    own formula (the same numbers): ``xp`` increasing, ends held beyond them."""
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    slope = (fp[:, j + 1] - fp[:, j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[:, j]
    out = np.where(x >= xp[-1], fp[:, -1:], out)
    return np.where(x < xp[0], fp[:, :1], out)


def _rows(a: np.ndarray | None, idx) -> np.ndarray | None:
    """``a[idx]``, or None for None."""
    return None if a is None else a[idx]

"""Per-candidate conflict metrics from recorded arrays: pure numpy, no simulator.

The closed-loop benchmark scores a hull method by the errors of its checks, not only by
collisions: at every planning step each candidate ego trajectory is checked twice, once
against the method's hulls and once against the true recorded future of the other
vehicles (their logged motion in the episode over the planning horizon, see
docs/design.md, "closed-loop benchmark"). The two verdicts form a 2 x 2 table over
(step, candidate) pairs:

- a **missed conflict**: the hulls call the candidate free, the true future collides;
- a **false alarm**: the hulls block the candidate, the true future is free.

Both rates are shares of all checked (step, candidate) pairs; :class:`ConflictTable`
also gives the conditional rates. Every arm of a sweep meets the same recorded traffic
and the same candidate set, so the rates compare methods on fixed exposure.

Comfort follows nuPlan's limits (:data:`NUPLAN_COMFORT`), the time-to-collision share
nuPlan's bound of 0.95 s. Intervals are Wilson or Clopper-Pearson; two arms' event
counts are compared with a one-sided Fisher exact test.

Frames: road frame, x along the road, y to the left [m], yaw counter-clockwise [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from uncertain_objects.box_geometry import box_corners
from uncertain_objects.stats import clopper_pearson, wilson

#: nuPlan's comfort limits: longitudinal acceleration [m/s^2] (min, max), absolute
#: longitudinal jerk [m/s^3], absolute lateral acceleration [m/s^2].
NUPLAN_COMFORT = {"lon_accel": (-4.05, 2.40), "lon_jerk": 4.13, "lat_accel": 4.89}
#: nuPlan's time-to-collision bound [s].
TTC_BOUND_S = 0.95
#: Projection step of the time-to-collision check [s] (nuPlan's 0.1 s).
TTC_STEP_S = 0.1


def _bool(name: str, a) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype != bool:
        raise ValueError(f"{name} must be a boolean array, got dtype {a.dtype}")
    return a


@dataclass(frozen=True)
class ConflictTable:
    """Counts of the 2 x 2 table of hull verdicts against the true future.

    Attributes
    ----------
    missed : hulls free, truth collides. false_alarms : hulls block, truth free.
    hits : both block. free : both free. (All over (step, candidate) pairs.)
    """

    missed: int
    false_alarms: int
    hits: int
    free: int

    @property
    def pairs(self) -> int:
        return self.missed + self.false_alarms + self.hits + self.free

    @property
    def missed_conflict_rate(self) -> float:
        """Share of all pairs that the hulls call free while the truth collides (NaN: none)."""
        return self.missed / self.pairs if self.pairs else float("nan")

    @property
    def false_alarm_rate(self) -> float:
        """Share of all pairs that the hulls block while the truth is free (NaN: none)."""
        return self.false_alarms / self.pairs if self.pairs else float("nan")

    @property
    def miss_given_conflict(self) -> float:
        """Share of truly conflicting pairs that the hulls call free (NaN: none)."""
        n = self.missed + self.hits
        return self.missed / n if n else float("nan")

    @property
    def false_alarm_given_free(self) -> float:
        """Share of truly free pairs that the hulls block (NaN: none)."""
        n = self.false_alarms + self.free
        return self.false_alarms / n if n else float("nan")


def conflict_table(hull_blocked, true_conflict, valid=None) -> ConflictTable:
    """The 2 x 2 table over (step, candidate) pairs.

    Parameters
    ----------
    hull_blocked : (S, C) bool, the hulls block candidate c at step s.
    true_conflict : (S, C) bool, candidate c collides with the true recorded future.
    valid : optional (S, C) bool, pairs to count (ragged candidate sets, unplanned steps).
    """
    hb = _bool("hull_blocked", hull_blocked)
    tc = _bool("true_conflict", true_conflict)
    if hb.shape != tc.shape:
        raise ValueError(f"hull_blocked {hb.shape} and true_conflict {tc.shape} differ in shape")
    m = np.ones(hb.shape, dtype=bool) if valid is None else _bool("valid", valid)
    if m.shape != hb.shape:
        raise ValueError(f"valid {m.shape} must have the shape of hull_blocked {hb.shape}")
    return ConflictTable(missed=int(np.sum(~hb & tc & m)), false_alarms=int(np.sum(hb & ~tc & m)),
                         hits=int(np.sum(hb & tc & m)), free=int(np.sum(~hb & ~tc & m)))


def missed_conflict_rate(hull_blocked, true_conflict, valid=None) -> float:
    """Share of (step, candidate) pairs the hulls call free while the true future collides."""
    return conflict_table(hull_blocked, true_conflict, valid).missed_conflict_rate


def false_alarm_rate(hull_blocked, true_conflict, valid=None) -> float:
    """Share of (step, candidate) pairs the hulls block while the true future is free."""
    return conflict_table(hull_blocked, true_conflict, valid).false_alarm_rate


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether rectangles overlap, separating-axis test; touching counts as overlap.

    Parameters
    ----------
    a, b : (..., 4, 2) corners in order around each rectangle; broadcast together.

    Returns
    -------
    (...) bool. Closed sets: rectangles that share only an edge or a corner overlap,
    so a true future that grazes the ego is a conflict, never a free pair.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[-2:] != (4, 2) or b.shape[-2:] != (4, 2):
        raise ValueError(f"corners must end in (4, 2), got {a.shape} and {b.shape}")
    sep = np.zeros(np.broadcast_shapes(a.shape[:-2], b.shape[:-2]), dtype=bool)
    for poly in (a, b):
        for k in range(2):  # two edge normals per rectangle
            edge = poly[..., k + 1, :] - poly[..., k, :]
            axis = np.stack([-edge[..., 1], edge[..., 0]], axis=-1)[..., None, :]
            pa = np.sum(a * axis, axis=-1)
            pb = np.sum(b * axis, axis=-1)
            # relative tolerance: corners computed with trig carry rounding of ~1e-15 * size
            tol = 1e-9 * (1.0 + np.max(np.abs(pa), -1) + np.max(np.abs(pb), -1))
            sep |= (pa.max(-1) < pb.min(-1) - tol) | (pb.max(-1) < pa.min(-1) - tol)
    return ~sep


def true_conflicts(poses: np.ndarray, ego_length: float, ego_width: float,
                   others_xy: np.ndarray, others_yaw: np.ndarray, others_length: np.ndarray,
                   others_width: np.ndarray, present: np.ndarray | None = None) -> np.ndarray:
    """Which candidates collide with the recorded true future.

    Parameters
    ----------
    poses : (C, T, 3) candidate ego poses [x, y, yaw] at the horizon's check times.
    ego_length, ego_width : ego footprint [m].
    others_xy : (T, N, 2), others_yaw : (T, N): the other vehicles' recorded states
        at the same times. others_length, others_width : (N,) or (T, N) [m].
    present : optional (T, N) bool, vehicle n exists at time t (spawned, not removed).

    Returns
    -------
    (C,) bool: candidate c overlaps some present vehicle at some check time.
    """
    poses = np.asarray(poses, dtype=np.float64)
    xy = np.asarray(others_xy, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise ValueError(f"poses must be (C, T, 3), got {poses.shape}")
    if xy.ndim != 3 or xy.shape[0] != poses.shape[1] or xy.shape[-1] != 2:
        raise ValueError(f"others_xy must be (T={poses.shape[1]}, N, 2), got {xy.shape}")
    if not (ego_length > 0 and ego_width > 0):
        raise ValueError(f"ego size must be positive, got {ego_length!r} x {ego_width!r}")
    n_t, n = xy.shape[:2]
    if n == 0:
        return np.zeros(poses.shape[0], dtype=bool)
    mask = np.ones((n_t, n), dtype=bool) if present is None else _bool("present", present)
    if mask.shape != (n_t, n):
        raise ValueError(f"present must be ({n_t}, {n}), got {mask.shape}")
    mask = mask & np.all(np.isfinite(xy), axis=-1)  # unrecorded states are absent
    length = np.broadcast_to(np.asarray(others_length, dtype=np.float64), (n_t, n))
    width = np.broadcast_to(np.asarray(others_width, dtype=np.float64), (n_t, n))
    # Only pairs whose circumscribed circles meet can overlap: the separating-axis test
    # runs on those alone (with room for its own tolerance), the rest are apart.
    reach = 0.5 * (np.hypot(ego_length, ego_width) + np.hypot(length, width))  # (T, N)
    safe_xy = np.where(mask[..., None], xy, 0.0)
    dist = np.hypot(poses[:, :, None, 0] - safe_xy[None, ..., 0],
                    poses[:, :, None, 1] - safe_xy[None, ..., 1])  # (C, T, N)
    near = mask[None] & (dist <= reach[None] * (1.0 + 1e-6) + 1e-6)
    c, t, k = np.nonzero(near)
    if c.size == 0:
        return np.zeros(poses.shape[0], dtype=bool)
    ego = box_corners(poses[c, t, 0], poses[c, t, 1], poses[c, t, 2], ego_length, ego_width)
    oth = box_corners(xy[t, k, 0], xy[t, k, 1], np.asarray(others_yaw, dtype=np.float64)[t, k],
                      length[t, k], width[t, k])
    out = np.zeros(poses.shape[0], dtype=bool)
    out[c[boxes_overlap(ego, oth)]] = True
    return out


def recorded_future(others_xy, others_yaw, present, step: int, horizon_steps: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The recorded states over the horizon after ``step``, for :func:`true_conflicts`.

    Parameters
    ----------
    others_xy : (S, N, 2), others_yaw : (S, N), present : (S, N) bool, a whole episode.
    step : the planning step. horizon_steps : H, the check times are steps
        ``step + 1 .. step + H``.

    Returns
    -------
    xy (H, N, 2), yaw (H, N), present (H, N) and whether the episode covers the whole
    horizon. Steps past the episode's end are absent: a caller that scores such a step
    would count conflicts after the end as free, so score only complete horizons.
    """
    xy = np.asarray(others_xy, dtype=np.float64)
    yaw = np.asarray(others_yaw, dtype=np.float64)
    pres = _bool("present", present)
    n_s = xy.shape[0]
    if not (0 <= step < n_s) or horizon_steps < 1:
        raise ValueError(f"need 0 <= step < {n_s} and horizon_steps >= 1, got {step!r}, "
                         f"{horizon_steps!r}")
    idx = np.arange(step + 1, step + 1 + horizon_steps)
    inside = idx < n_s
    safe = np.minimum(idx, n_s - 1)
    out_p = pres[safe] & inside[:, None]
    return xy[safe], yaw[safe], out_p, bool(inside.all())


def regret(progress, truth_safe, chosen) -> np.ndarray:
    """Per step, the best truth-safe candidate's progress minus the chosen one's [m].

    Parameters
    ----------
    progress : (S, C) each candidate's progress over the horizon [m] (NaN: no candidate).
    truth_safe : (S, C) bool, the candidate is free against the true future.
    chosen : (S,) int, index of the driven candidate.

    Returns
    -------
    (S,) regret [m]; NaN at steps with no truth-safe candidate. A chosen candidate that
    is not truth-safe may out-progress every safe one and give a negative regret: such
    steps are counted as missed conflicts, not hidden here.
    """
    prog = np.asarray(progress, dtype=np.float64)
    safe = _bool("truth_safe", truth_safe)
    idx = np.asarray(chosen)
    if prog.ndim != 2 or safe.shape != prog.shape:
        raise ValueError(f"progress {prog.shape} and truth_safe {safe.shape} must be one (S, C)")
    if idx.shape != prog.shape[:1] or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"chosen must be ({prog.shape[0]},) integers, got {idx.shape} {idx.dtype}")
    if np.any((idx < 0) | (idx >= prog.shape[1])):
        raise ValueError(f"chosen indices must lie in [0, {prog.shape[1]})")
    usable = safe & np.isfinite(prog)
    best = np.where(usable, prog, -np.inf).max(axis=1)
    out = best - prog[np.arange(prog.shape[0]), idx]
    return np.where(usable.any(axis=1), out, np.nan)


def ttc_below_0_95s_share(ego_pose, ego_velocity, ego_length: float, ego_width: float,
                          others_xy, others_yaw, others_velocity, others_length,
                          others_width, present=None, bound_s: float = TTC_BOUND_S,
                          step_s: float = TTC_STEP_S, min_speed: float = 0.05) -> float:
    """Share of steps whose time to collision is below ``bound_s`` (nuPlan's TTC check).

    At each recorded step the ego and every vehicle ahead of the ego's centre are
    projected at constant velocity to ``0, step_s, ...`` below ``bound_s``; the step
    counts when some projected pair overlaps. Steps with the ego slower than
    ``min_speed`` [m/s] are not counted (nuPlan's stopped-ego exception) and vehicles
    behind the ego are left out (a rear-end collision by a follower is not the ego's).

    Parameters
    ----------
    ego_pose : (S, 3) [x, y, yaw]; ego_velocity : (S, 2) [m/s].
    others_xy : (S, N, 2); others_yaw : (S, N); others_velocity : (S, N, 2);
    others_length, others_width : (N,) or (S, N); present : optional (S, N) bool.

    Returns
    -------
    float in [0, 1] over the counted steps; NaN when none is counted.
    """
    pose = np.asarray(ego_pose, dtype=np.float64)
    vel = np.asarray(ego_velocity, dtype=np.float64)
    xy = np.asarray(others_xy, dtype=np.float64)
    ov = np.asarray(others_velocity, dtype=np.float64)
    n_s = pose.shape[0]
    if pose.shape != (n_s, 3) or vel.shape != (n_s, 2):
        raise ValueError(f"ego_pose (S, 3) and ego_velocity (S, 2) expected, got "
                         f"{pose.shape}, {vel.shape}")
    if xy.ndim != 3 or xy.shape[0] != n_s or ov.shape != xy.shape:
        raise ValueError(f"others_xy and others_velocity must be ({n_s}, N, 2), got "
                         f"{xy.shape}, {ov.shape}")
    if not (bound_s > 0 and step_s > 0):
        raise ValueError(f"bound_s and step_s must be positive, got {bound_s!r}, {step_s!r}")
    n = xy.shape[1]
    mask = np.ones((n_s, n), dtype=bool) if present is None else _bool("present", present)
    mask = mask & np.all(np.isfinite(xy), axis=-1) & np.all(np.isfinite(ov), axis=-1)
    counted = np.hypot(vel[:, 0], vel[:, 1]) >= min_speed
    if not counted.any():
        return float("nan")
    if n == 0:
        return 0.0
    rel = xy - pose[:, None, :2]
    ahead = (rel[..., 0] * np.cos(pose[:, 2:3]) + rel[..., 1] * np.sin(pose[:, 2:3])) > 0
    mask = mask & ahead
    lengths = np.broadcast_to(others_length, (n_s, n))
    widths = np.broadcast_to(others_width, (n_s, n))
    below = np.zeros(n_s, dtype=bool)
    for t in np.arange(0.0, bound_s - 1e-12, step_s):
        e = box_corners(pose[:, 0] + t * vel[:, 0], pose[:, 1] + t * vel[:, 1], pose[:, 2],
                        ego_length, ego_width)
        o = box_corners(xy[..., 0] + t * ov[..., 0], xy[..., 1] + t * ov[..., 1],
                        np.asarray(others_yaw, dtype=np.float64), lengths, widths)
        below |= (boxes_overlap(e[:, None], o) & mask).any(axis=1)
    return float(np.mean(below[counted]))


def jerk(accel, dt: float) -> np.ndarray:
    """Finite-difference jerk (S-1,) [m/s^3] of an acceleration series (S,) [m/s^2]."""
    a = np.asarray(accel, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"accel must be one series (S,), got {a.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    return np.diff(a) / dt


def max_abs_jerk(accel, dt: float) -> float:
    """Largest absolute longitudinal jerk [m/s^3] of the series (0 for fewer than 2 steps)."""
    j = jerk(accel, dt)
    return float(np.max(np.abs(j))) if j.size else 0.0


def comfort_violation_share(lon_accel, lat_accel, dt: float,
                            limits: dict | None = None) -> float:
    """Share of steps breaking a comfort limit (nuPlan's by default).

    A step violates when its longitudinal acceleration leaves ``lon_accel`` limits, its
    absolute lateral acceleration exceeds ``lat_accel``, or the absolute jerk into it
    from the step before exceeds ``lon_jerk`` (the first step has no jerk). Limits are
    met with equality allowed.

    Parameters
    ----------
    lon_accel, lat_accel : (S,) [m/s^2]. dt : step [s].
    """
    lim = NUPLAN_COMFORT if limits is None else limits
    lon = np.asarray(lon_accel, dtype=np.float64)
    lat = np.asarray(lat_accel, dtype=np.float64)
    if lon.shape != lat.shape or lon.ndim != 1:
        raise ValueError(f"lon_accel {lon.shape} and lat_accel {lat.shape} must be one (S,)")
    if lon.size == 0:
        return float("nan")
    lo, hi = lim["lon_accel"]
    bad = (lon < lo) | (lon > hi) | (np.abs(lat) > lim["lat_accel"])
    bad[1:] |= np.abs(jerk(lon, dt)) > lim["lon_jerk"]
    return float(np.mean(bad))


def collisions_per_km(collisions: int, distance_m: float) -> float:
    """Collisions per kilometre driven (NaN for no distance)."""
    if collisions < 0 or distance_m < 0:
        raise ValueError(f"counts must be >= 0, got {collisions!r}, {distance_m!r}")
    return 1000.0 * collisions / distance_m if distance_m > 0 else float("nan")


def _check_counts(k: int, n: int, confidence: float) -> None:
    if not (0 <= k <= n) or int(k) != k or int(n) != n:
        raise ValueError(f"need integers 0 <= k <= n, got k={k!r}, n={n!r}")
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion k / n ((0, 1) for n = 0):
    :func:`uncertain_objects.stats.wilson`."""
    _check_counts(k, n, confidence)
    return wilson(k, n, confidence)


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval for a binomial proportion ((0, 1) for n = 0):
    :func:`uncertain_objects.stats.clopper_pearson`."""
    _check_counts(k, n, confidence)
    return clopper_pearson(k, n, confidence)


def fisher_greater(k1: int, n1: int, k2: int, n2: int) -> float:
    """One-sided Fisher exact p-value that arm 1's event rate exceeds arm 2's.

    Parameters
    ----------
    k1, n1 : events and trials of arm 1 (e.g. collisions of median boxes over events).
    k2, n2 : the same for arm 2.
    """
    _check_counts(k1, n1, 0.5)
    _check_counts(k2, n2, 0.5)
    table = [[k1, n1 - k1], [k2, n2 - k2]]
    return float(stats.fisher_exact(table, alternative="greater").pvalue)

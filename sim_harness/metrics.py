"""Per-episode metrics, accumulated step by step and closed into one row.

Columns (all floats unless noted): ``collided`` (0/1, highway-env's crash flag),
``distance_m`` (ego progress along the road [m]), ``mean_speed`` [m/s], ``min_gap_m``
(bumper gap to the vehicle ahead in the ego's lateral band [m]), ``min_ttc_s``
(time to collision with it, inf when never closing), ``hard_brake_s`` (time with
acceleration below ``-hard_brake`` [s]), ``coverage`` (fraction of (object,
planning step) pairs, over the confirmed tracks whose last detection came from a true
object, whose true footprint lies inside the track's current hull),
``coverage_horizon`` (the same for the hull predicted a horizon earlier, against the
footprint at the horizon's end), ``hull_area_ratio`` (mean hull area over true area),
``blocked_share`` (planning steps where the hulls blocked a candidate that the true
boxes, extrapolated at their true velocities over the horizon, allowed),
``emergency_share`` (planning steps without a safe candidate), ``mean_risk_bound``
(the driven plans' ``risk_bound`` when computed), ``steps`` (int). Undefined means
(no pairs) are NaN.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from sim_harness.env_adapter import Scene
from uncertain_objects import Hulls
from uncertain_objects.boxes import box_corners

HARD_BRAKE = 4.0  # [m/s^2]


def lead_gap(scene: Scene) -> tuple[float, float]:
    """Bumper gap [m] and time to collision [s] to the nearest vehicle ahead in the lane band.

    A vehicle is in the band when its centre is laterally within the two half-widths
    of the ego's; the TTC is inf when the gap is not closing.
    """
    ex, ey, _, ev = scene.ego
    if len(scene) == 0:
        return np.inf, np.inf
    dx = scene.xy[:, 0] - ex
    band = np.abs(scene.xy[:, 1] - ey) < 0.5 * (scene.ego_width + scene.width)
    ahead = band & (dx > 0)
    if not ahead.any():
        return np.inf, np.inf
    gaps = dx[ahead] - 0.5 * (scene.ego_length + scene.length[ahead])
    i = int(np.argmin(gaps))
    gap = float(gaps[i])
    closing = ev * np.cos(scene.ego[2]) - scene.velocity[ahead][i, 0]
    ttc = max(gap, 0.0) / closing if closing > 1e-9 else np.inf
    return gap, float(ttc)


def true_corners(scene: Scene) -> dict[int, np.ndarray]:
    """Each vehicle's footprint (4, 2) by id."""
    c = box_corners(scene.xy[:, 0], scene.xy[:, 1], scene.yaw, scene.length, scene.width)
    return {int(i): c[k] for k, i in enumerate(scene.ids)}


class EpisodeMetrics:
    """Accumulates one episode.

    Parameters
    ----------
    dt : policy step [s]. horizon_steps : policy steps from a plan to its horizon end.
    """

    def __init__(self, dt: float, horizon_steps: int) -> None:
        self.dt, self.horizon_steps = dt, horizon_steps
        self.step = 0
        self.x0: float | None = None
        self.x_last = 0.0
        self.speeds: list[float] = []
        self.min_gap = np.inf
        self.min_ttc = np.inf
        self.hard_brake_steps = 0
        self.collided = False
        self.cover = [0, 0]
        self.cover_h = [0, 0]
        self.area_ratios: list[float] = []
        self.plans = 0
        self.blocked_only = 0
        self.emergencies = 0
        self.risks: list[float] = []
        self._pending: dict[int, list[tuple[int, Hulls]]] = defaultdict(list)

    def observe(self, scene: Scene, accel: float) -> None:
        """Record the ego's state, gaps and the action applied at this step."""
        if self.x0 is None:
            self.x0 = float(scene.ego[0])
        self.x_last = float(scene.ego[0])
        self.speeds.append(float(scene.ego[3]))
        gap, ttc = lead_gap(scene)
        self.min_gap = min(self.min_gap, gap)
        self.min_ttc = min(self.min_ttc, ttc)
        self.hard_brake_steps += int(accel < -HARD_BRAKE)
        self.collided |= scene.crashed
        pending = self._pending.pop(self.step, [])
        if pending:
            truth = true_corners(scene)
            for tid, hull in pending:
                if tid in truth:
                    self.cover_h[0] += int(hull.contains(truth[tid][None])[0])
                    self.cover_h[1] += 1

    def observe_hulls(self, scene: Scene, truth_ids: np.ndarray, hulls_now: Hulls,
                      hulls_end: Hulls) -> None:
        """Score the current hulls against the truth; queue the horizon-end hulls.

        Parameters
        ----------
        truth_ids : (T,) the true object behind each track (-1: none).
        hulls_now, hulls_end : (T) hulls, now and at the horizon's end.
        """
        truth = true_corners(scene)
        sizes = {int(i): float(l * w) for i, l, w in zip(scene.ids, scene.length, scene.width)}
        tids = np.asarray(truth_ids).tolist()
        rows = [k for k, tid in enumerate(tids) if tid >= 0 and tid in truth]
        if not rows:
            return
        inside = hulls_now[rows].contains(np.stack([truth[tids[k]] for k in rows]))
        areas = hulls_now[rows].area
        for r, k in enumerate(rows):
            tid = tids[k]
            self.cover[0] += int(inside[r])
            self.cover[1] += 1
            self.area_ratios.append(float(areas[r]) / sizes[tid])
            if k < len(hulls_end):
                self._pending[self.step + self.horizon_steps].append((tid, hulls_end[[k]]))

    def observe_plan(self, hull_blocked_only: bool, emergency: bool, risk: float) -> None:
        self.plans += 1
        self.blocked_only += int(hull_blocked_only)
        self.emergencies += int(emergency)
        if np.isfinite(risk):
            self.risks.append(risk)

    def advance(self) -> None:
        self.step += 1

    def row(self) -> dict[str, float]:
        """The episode's metrics (see the module docstring)."""
        def ratio(a: float, b: float) -> float:
            return float(a) / b if b else float("nan")

        distance = self.x_last - (self.x0 if self.x0 is not None else self.x_last)
        duration = self.dt * max(len(self.speeds) - 1, 1)
        return {
            "collided": int(self.collided),
            "distance_m": float(distance),
            "mean_speed": float(distance / duration),
            "min_gap_m": float(self.min_gap),
            "min_ttc_s": float(self.min_ttc),
            "hard_brake_s": float(self.hard_brake_steps * self.dt),
            "coverage": ratio(*self.cover),
            "coverage_horizon": ratio(*self.cover_h),
            "hull_area_ratio": float(np.mean(self.area_ratios)) if self.area_ratios
            else float("nan"),
            "blocked_share": ratio(self.blocked_only, self.plans),
            "emergency_share": ratio(self.emergencies, self.plans),
            "mean_risk_bound": float(np.mean(self.risks)) if self.risks else float("nan"),
            "steps": int(len(self.speeds)),
        }

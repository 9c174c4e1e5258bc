"""An episode's record of truth and checks, scored after the episode into conflict columns.

During an episode :class:`ConflictLog` keeps, per policy step, the true scene (every
other vehicle's pose, size and velocity, the ego's state) and, per planning step, the
candidate trajectories the planner rolled out, which of them the hulls blocked in each
check interval and which one was driven. After the episode :meth:`ConflictLog.row`
checks every (planning step, candidate) pair against the other vehicles' **recorded
motion** over the horizon (:func:`sim_harness.conflict_metrics.true_conflicts`) and
fills the columns of docs/design.md, "closed-loop benchmark":

- ``missed_conflict_rate``: share of scored pairs the hulls called free while the
  recorded future collides; ``false_alarm_rate``: share the hulls blocked while the
  recorded future is free (with the counts ``conflict_pairs``, ``missed_conflicts``,
  ``false_alarms`` so that a report pools them over episodes);
- ``regret``: mean over planning steps of the best truth-safe candidate's progress
  minus the driven candidate's [m];
- ``ttc_below_0_95s_share``, ``max_abs_jerk``, ``comfort_violation_share``: nuPlan's
  checks on the ego's recorded motion.

Which vehicles count: all the other vehicles except those that, at the planning step,
are behind the ego within its lateral band (a follower is the follower's to avoid; the
planner leaves them out of its checks too, :meth:`sim_harness.planner.Planner._near`).
A pair is scored over the check intervals the episode recorded: a horizon cut short by
the episode's end (a crash, or the time limit) is scored over its recorded intervals
only, the hull verdict over the same intervals, so the steps before a crash count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_harness.conflict_metrics import (
    ConflictTable,
    comfort_violation_share,
    conflict_table,
    max_abs_jerk,
    regret,
    true_conflicts,
    ttc_below_0_95s_share,
)
from sim_harness.env_adapter import Scene

#: The columns :meth:`ConflictLog.row` adds to an episode row.
CONFLICT_COLUMNS = ("conflict_pairs", "missed_conflicts", "false_alarms",
                    "missed_conflict_rate", "false_alarm_rate", "regret",
                    "ttc_below_0_95s_share", "max_abs_jerk", "comfort_violation_share")


@dataclass(frozen=True)
class PlanRecord:
    """One planning step: ``states`` (C, K + 1, 4) candidate rollouts [x, y, yaw, speed],
    ``conflicts`` (C, J) hull-blocked per check interval, ``chosen`` the driven candidate
    (-1: an emergency brake that is no candidate)."""

    step: int
    states: np.ndarray
    conflicts: np.ndarray
    chosen: int


@dataclass(frozen=True)
class RecordedTraffic:
    """The scenes of an episode as arrays over (S steps, N vehicles), road frame.

    xy (S, N, 2), yaw (S, N), velocity (S, N, 2), length and width (S, N) [m] (1 where
    absent), present (S, N) bool, ego (S, 4) [x, y, yaw, speed].
    """

    xy: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    width: np.ndarray
    present: np.ndarray
    ego: np.ndarray

    @classmethod
    def from_scenes(cls, scenes: list[Scene]) -> RecordedTraffic:
        if not scenes:
            raise ValueError("no scenes recorded")
        ids = sorted({int(i) for s in scenes for i in s.ids})
        col = {i: k for k, i in enumerate(ids)}
        s_n, n = len(scenes), len(ids)
        xy = np.full((s_n, n, 2), np.nan)
        vel = np.full((s_n, n, 2), np.nan)
        yaw = np.full((s_n, n), np.nan)
        length = np.ones((s_n, n))
        width = np.ones((s_n, n))
        present = np.zeros((s_n, n), dtype=bool)
        for t, sc in enumerate(scenes):
            cols = np.array([col[int(i)] for i in sc.ids], dtype=np.int64)
            xy[t, cols], vel[t, cols], yaw[t, cols] = sc.xy, sc.velocity, sc.yaw
            length[t, cols], width[t, cols] = sc.length, sc.width
            present[t, cols] = True
        ego = np.stack([sc.ego for sc in scenes])
        return cls(xy, yaw, vel, length, width, present, ego)


def follower_mask(traffic: RecordedTraffic, step: int, ego_length: float,
                  ego_width: float) -> np.ndarray:
    """(N,) vehicles behind the ego within its lateral band at ``step`` (not the ego's to
    avoid); footprints judged by their axis-aligned extent, as the planner does."""
    x0, y0 = traffic.ego[step, :2]
    xy, yaw = traffic.xy[step], traffic.yaw[step]
    half_x = 0.5 * (np.abs(np.cos(yaw)) * traffic.length[step]
                    + np.abs(np.sin(yaw)) * traffic.width[step])
    half_y = 0.5 * (np.abs(np.sin(yaw)) * traffic.length[step]
                    + np.abs(np.cos(yaw)) * traffic.width[step])
    with np.errstate(invalid="ignore"):
        behind = (xy[:, 0] + half_x < x0 - ego_length / 2) \
            & (xy[:, 1] + half_y > y0 - ego_width / 2) & (xy[:, 1] - half_y < y0 + ego_width / 2)
    return behind & traffic.present[step]


class ConflictLog:
    """Records an episode for the conflict columns.

    Parameters
    ----------
    dt : policy step [s]. check_every : policy steps per check interval of the planner.
    """

    def __init__(self, dt: float, check_every: int) -> None:
        if not dt > 0 or check_every < 1:
            raise ValueError(f"need dt > 0 and check_every >= 1, got {dt!r}, {check_every!r}")
        self.dt, self.check_every = dt, check_every
        self.scenes: list[Scene] = []
        self.plans: list[PlanRecord] = []

    def observe(self, scene: Scene) -> None:
        """The true scene of the next policy step (call once per step, in order)."""
        self.scenes.append(scene)

    def observe_plan(self, states: np.ndarray, conflicts: np.ndarray | None,
                     chosen: int) -> None:
        """A plan made at the step last observed (candidates and their hull verdicts)."""
        if conflicts is None or states.shape[0] == 0:
            return  # a fault fallback: no candidates were checked
        self.plans.append(PlanRecord(len(self.scenes) - 1, np.asarray(states),
                                     np.asarray(conflicts, dtype=bool), int(chosen)))

    # -- scoring ------------------------------------------------------------------------
    def verdicts(self, ego_length: float, ego_width: float
                 ) -> list[tuple[PlanRecord, np.ndarray, np.ndarray]]:
        """Per scored plan: (record, hull-blocked (C,), true conflict (C,)) over the check
        intervals the episode recorded (plans with none recorded are left out)."""
        traffic = RecordedTraffic.from_scenes(self.scenes)
        s_n = len(self.scenes)
        out = []
        for rec in self.plans:
            k = rec.states.shape[1] - 1
            avail = min(k, s_n - 1 - rec.step)  # recorded policy steps after the plan
            j = min(avail // self.check_every, rec.conflicts.shape[1])
            if j == 0:
                continue
            steps = np.arange(rec.step + 1, rec.step + 1 + j * self.check_every)
            keep = traffic.present[steps] & ~follower_mask(traffic, rec.step, ego_length,
                                                           ego_width)[None]
            truth = true_conflicts(rec.states[:, 1:1 + steps.size, :3], ego_length, ego_width,
                                   traffic.xy[steps], traffic.yaw[steps],
                                   traffic.length[steps], traffic.width[steps], keep)
            out.append((rec, rec.conflicts[:, :j].any(axis=1), truth))
        return out

    def table(self, ego_length: float, ego_width: float) -> ConflictTable:
        """The 2 x 2 table over all scored (planning step, candidate) pairs."""
        return _pooled(self.verdicts(ego_length, ego_width))

    def row(self, ego_length: float, ego_width: float) -> dict:
        """The conflict and comfort columns (:data:`CONFLICT_COLUMNS`); NaN where undefined."""
        nan = float("nan")
        out = dict.fromkeys(CONFLICT_COLUMNS, nan)
        if not self.scenes:
            return out
        verdicts = self.verdicts(ego_length, ego_width) if self.plans else []
        table = _pooled(verdicts)
        out.update(conflict_pairs=table.pairs, missed_conflicts=table.missed,
                   false_alarms=table.false_alarms,
                   missed_conflict_rate=table.missed_conflict_rate,
                   false_alarm_rate=table.false_alarm_rate)
        driven = [(r, truth) for r, _, truth in verdicts if r.chosen >= 0]
        if driven:
            c_max = max(r.states.shape[0] for r, _ in driven)
            prog = np.full((len(driven), c_max), np.nan)
            safe = np.zeros((len(driven), c_max), dtype=bool)
            for i, (r, truth) in enumerate(driven):
                c = r.states.shape[0]
                prog[i, :c] = r.states[:, -1, 0] - r.states[:, 0, 0]
                safe[i, :c] = ~truth
            per_step = regret(prog, safe, np.array([r.chosen for r, _ in driven]))
            if np.isfinite(per_step).any():
                out["regret"] = float(np.nanmean(per_step))
        out.update(ego_motion_columns(RecordedTraffic.from_scenes(self.scenes), self.dt,
                                      ego_length, ego_width))
        return out


def _pooled(verdicts) -> ConflictTable:
    counts = np.zeros(4, dtype=np.int64)
    for _, hull, truth in verdicts:
        t = conflict_table(hull[None], truth[None])
        counts += (t.missed, t.false_alarms, t.hits, t.free)
    return ConflictTable(*(int(c) for c in counts))


def ego_accelerations(ego: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal and lateral acceleration (S - 1,) [m/s^2] of recorded ego states (S, 4):
    the finite difference of the speed, and the speed times the heading rate."""
    speed, yaw = ego[:, 3], np.unwrap(ego[:, 2])
    lon = np.diff(speed) / dt
    lat = 0.5 * (speed[1:] + speed[:-1]) * np.diff(yaw) / dt
    return lon, lat


def ego_motion_columns(traffic: RecordedTraffic, dt: float, ego_length: float,
                       ego_width: float) -> dict:
    """``ttc_below_0_95s_share``, ``max_abs_jerk`` [m/s^3] and ``comfort_violation_share``
    of the ego's recorded motion (nuPlan's bound and limits)."""
    ego = traffic.ego
    vel = ego[:, 3:4] * np.column_stack([np.cos(ego[:, 2]), np.sin(ego[:, 2])])
    ttc = ttc_below_0_95s_share(ego[:, :3], vel, ego_length, ego_width, traffic.xy,
                                traffic.yaw, traffic.velocity, traffic.length, traffic.width,
                                traffic.present)
    nan = float("nan")
    if ego.shape[0] < 2:
        return {"ttc_below_0_95s_share": ttc, "max_abs_jerk": nan,
                "comfort_violation_share": nan}
    lon, lat = ego_accelerations(ego, dt)
    return {"ttc_below_0_95s_share": ttc, "max_abs_jerk": max_abs_jerk(lon, dt),
            "comfort_violation_share": comfort_violation_share(lon, lat, dt)}

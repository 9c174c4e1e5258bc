"""Candidate ego trajectories: a lattice of target speeds and lane manoeuvres.

Each candidate is a target speed (every ``speed_step`` m/s between the reachable
bounds) combined with a lateral manoeuvre: keep the current lane, or change to a
neighbouring lane over one of several durations. An IDM-like candidate follows the
lead vehicle in the current lane. The longitudinal profile reaches the target speed
at bounded acceleration; the lateral profile is a quintic with zero lateral speed and
acceleration at both ends (the minimum-jerk lane change). See docs/design.md,
"Planner lattice".

Road frame: x along the road, y to the left [m], yaw counter-clockwise [rad]. Poses
are returned at the check times ``dt, 2 dt, ..., T dt`` after now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Least share of a lane change's duration a path is given, however little offset is
#: left (a re-planned change close to its lane centre still eases in).
MIN_PACE_FRACTION = 0.25


@dataclass(frozen=True)
class LatticeConfig:
    """Parameters of the candidate lattice.

    Parameters
    ----------
    horizon_s : horizon [s]. dt : time between returned poses [s].
    speed_step : spacing of target speeds [m/s].
    max_speed : speed limit [m/s]. accel_max : acceleration used to reach a higher
        target [m/s^2]. brake : deceleration used to reach a lower target [m/s^2].
    lane_change_durations : durations of a lane change [s].
    idm_time_gap : IDM's desired time gap [s]. idm_min_gap : IDM's jam distance
        (bumper to bumper) [m]. idm_comfort_brake : IDM's comfortable deceleration
        [m/s^2]. idm_delta : IDM's speed exponent.
    """

    horizon_s: float = 3.2
    dt: float = 0.2
    speed_step: float = 1.0
    max_speed: float = 30.0
    accel_max: float = 2.0
    brake: float = 4.0
    lane_change_durations: tuple[float, ...] = (3.0, 4.0, 5.0)
    idm_time_gap: float = 1.5
    idm_min_gap: float = 2.0
    idm_comfort_brake: float = 3.0
    idm_delta: float = 4.0

    def __post_init__(self) -> None:
        for name in ("horizon_s", "dt", "speed_step", "max_speed", "accel_max", "brake",
                     "idm_time_gap", "idm_comfort_brake", "idm_delta"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        if self.idm_min_gap < 0:
            raise ValueError(f"idm_min_gap must be >= 0, got {self.idm_min_gap!r}")
        if self.dt > self.horizon_s:
            raise ValueError(f"dt ({self.dt}) must not exceed horizon_s ({self.horizon_s})")
        if not all(d > 0 for d in self.lane_change_durations):
            raise ValueError(f"lane_change_durations must be positive, got "
                             f"{self.lane_change_durations!r}")

    @property
    def times(self) -> np.ndarray:
        """Check times (T,) [s] after now."""
        n = int(round(self.horizon_s / self.dt))
        return self.dt * np.arange(1, n + 1)


def default_config() -> LatticeConfig:
    """The lattice of docs/design.md: 1 m/s speeds, lane changes over 3, 4 and 5 s."""
    return LatticeConfig()


@dataclass(frozen=True)
class Candidates:
    """A set of C candidate trajectories over T check times.

    Attributes
    ----------
    poses : (C, T, 3) [x, y, yaw] in the road frame.
    speed : (C, T) speed along the road [m/s].
    lon_accel : (C, T) longitudinal acceleration [m/s^2].
    lat_accel : (C, T) lateral acceleration [m/s^2].
    target_speed : (C,) [m/s] (NaN for the IDM candidate).
    target_lane : (C,) lane index (0 the leftmost).
    duration : (C,) lane-change duration [s] (0 for lane keeping).
    kind : (C,) ``keep``, ``change`` or ``idm``.
    times : (T,) [s].
    x0 : the ego's x now [m].
    """

    poses: np.ndarray
    speed: np.ndarray
    lon_accel: np.ndarray
    lat_accel: np.ndarray
    target_speed: np.ndarray
    target_lane: np.ndarray
    duration: np.ndarray
    kind: np.ndarray
    times: np.ndarray
    x0: float

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def progress(self) -> np.ndarray:
        """(C,) distance along the road at the horizon's end from now [m]."""
        return self.poses[:, -1, 0] - self.x0


def target_speeds(speed: float, cfg: LatticeConfig) -> np.ndarray:
    """Target speeds every ``speed_step`` m/s reachable within the horizon [m/s].

    The grid is anchored at 0 (0, 1, 2, ... m/s), limited to what the acceleration
    limits reach over the horizon and to ``[0, max_speed]``; the current speed is
    always included (holding speed).
    """
    if not (np.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed must be finite and >= 0, got {speed!r}")
    lo = max(0.0, speed - cfg.brake * cfg.horizon_s)
    hi = min(cfg.max_speed, speed + cfg.accel_max * cfg.horizon_s)
    grid = cfg.speed_step * np.arange(np.ceil(lo / cfg.speed_step - 1e-9),
                                      np.floor(hi / cfg.speed_step + 1e-9) + 1)
    grid = grid[(grid >= lo - 1e-9) & (grid <= hi + 1e-9)]
    return np.unique(np.concatenate([grid, [min(speed, cfg.max_speed)]]))


def speed_profile(v0: float, v_target: np.ndarray, times: np.ndarray, accel_max: float,
                  brake: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance, speed and acceleration (K, T) reaching each target at bounded acceleration.

    The acceleration is ``accel_max`` (or ``-brake``) until the target is reached, then 0;
    distance is integrated exactly.
    """
    vt = np.asarray(v_target, dtype=np.float64)[:, None]
    t = np.asarray(times, dtype=np.float64)[None]
    a = np.where(vt >= v0, accel_max, -brake)
    t_reach = np.abs(vt - v0) / np.where(vt >= v0, accel_max, brake)
    tr = np.minimum(t, t_reach)
    dist = v0 * tr + 0.5 * a * tr ** 2 + vt * np.maximum(t - t_reach, 0.0)
    speed = np.where(t < t_reach, v0 + a * t, vt)
    accel = np.where(t <= t_reach, a, 0.0) * (t_reach > 0)
    return dist, np.broadcast_to(speed, dist.shape).copy(), np.broadcast_to(accel,
                                                                            dist.shape).copy()


def lateral_profile(dy: float, duration: float, times: np.ndarray, vy0: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic lane-change offset, lateral speed and acceleration (T,).

    The offset goes from 0, at lateral speed ``vy0`` [m/s] and zero lateral
    acceleration, to ``dy`` [m] at zero lateral speed and acceleration over
    ``duration`` [s], and is held after it (with ``vy0 = 0`` the minimum-jerk lane
    change ``dy (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / duration``).
    """
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration!r}")
    d = float(duration)
    # y = vy0 t + c3 t^3 + c4 t^4 + c5 t^5 with y(d) = dy, y'(d) = 0, y''(d) = 0
    a = np.array([[d ** 3, d ** 4, d ** 5],
                  [3 * d ** 2, 4 * d ** 3, 5 * d ** 4],
                  [6 * d, 12 * d ** 2, 20 * d ** 3]])
    c3, c4, c5 = np.linalg.solve(a, [dy - vy0 * d, -vy0, 0.0])
    t = np.minimum(np.asarray(times, dtype=np.float64), d)
    inside = (np.asarray(times) < d).astype(np.float64)
    y = vy0 * t + c3 * t ** 3 + c4 * t ** 4 + c5 * t ** 5
    vy = (vy0 + 3 * c3 * t ** 2 + 4 * c4 * t ** 3 + 5 * c5 * t ** 4) * inside
    ay = (6 * c3 * t + 12 * c4 * t ** 2 + 20 * c5 * t ** 3) * inside
    return y, vy, ay


def idm_profile(v0: float, lead_gap: float, lead_speed: float, times: np.ndarray,
                cfg: LatticeConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance, speed, acceleration (T,) of an IDM follower behind a constant-speed lead.

    Parameters
    ----------
    v0 : ego speed [m/s]. lead_gap : bumper gap to the lead now [m] (inf: no lead).
    lead_speed : lead's speed along the road [m/s].

    The IDM acceleration is clipped to ``[-brake, accel_max]`` and the speed to
    ``[0, max_speed]``; it is integrated with 10 substeps per ``dt``.
    """
    times = np.asarray(times, dtype=np.float64)
    n_sub = 10
    h = cfg.dt / n_sub
    x, v, gap = 0.0, float(v0), float(lead_gap)
    b = cfg.idm_comfort_brake
    # plain floats and math in the inner loop (the same arithmetic as numpy's scalars,
    # a fraction of their call overhead)
    a_max, brake, v_max, delta = cfg.accel_max, cfg.brake, cfg.max_speed, cfg.idm_delta
    s0, tg, root = cfg.idm_min_gap, cfg.idm_time_gap, 2 * math.sqrt(cfg.accel_max * b)
    lead = math.isfinite(gap)
    out = np.empty((3, times.size))
    for k in range(times.size):
        for _ in range(n_sub):
            free = 1.0 - (v / v_max) ** delta
            inter = 0.0
            if lead:
                s_star = s0 + max(0.0, v * tg + v * (v - lead_speed) / root)
                inter = (s_star / max(gap, 0.1)) ** 2
            a = min(max(a_max * (free - inter), -brake), a_max)
            if v + a * h < 0:  # stop, never reverse
                a = -v / h
            x += v * h + 0.5 * a * h * h
            v += a * h
            if lead:
                gap += (lead_speed - v) * h
        out[:, k] = x, v, a
    return out[0], out[1], out[2]


def generate(ego: np.ndarray, lanes_y: np.ndarray, cfg: LatticeConfig | None = None,
             lead_gap: float = np.inf, lead_speed: float = 0.0) -> Candidates:
    """All candidates from the ego state.

    Parameters
    ----------
    ego : (4,) [x, y, yaw, speed] in the road frame [m, m, rad, m/s].
    lanes_y : (L,) lane centre lines [m], lane 0 the leftmost.
    cfg : the lattice (default :func:`default_config`).
    lead_gap, lead_speed : the lead in the current lane for the IDM candidate [m, m/s].

    Returns
    -------
    :class:`Candidates`: every target speed with lane keeping, every target speed with
    every lane change to a neighbouring lane over every duration, and the IDM candidate.
    A lane change starts from the ego's lateral position and lateral speed (speed times
    the sine of its heading: a plan made during a lane change continues it smoothly)
    and takes its duration per lane width of offset left (at least
    :data:`MIN_PACE_FRACTION` of it), so a change re-planned on the way keeps its pace;
    lane keeping returns to the current lane's centre at the shortest duration's pace.
    ``duration`` records the pace (the duration of a whole lane width).
    Headings follow the path (``atan2`` of lateral over longitudinal speed).

    Examples
    --------
    >>> c = generate(np.array([0.0, 0.0, 0.0, 20.0]), np.array([4.0, 0.0, -4.0]))
    >>> c.poses.shape[1:], set(c.kind.tolist()) == {"keep", "change", "idm"}
    ((16, 3), True)
    """
    cfg = default_config() if cfg is None else cfg
    ego = np.asarray(ego, dtype=np.float64)
    lanes_y = np.asarray(lanes_y, dtype=np.float64)
    if ego.shape != (4,) or not np.all(np.isfinite(ego)):
        raise ValueError(f"ego must be 4 finite numbers [x, y, yaw, speed], got {ego!r}")
    if lanes_y.ndim != 1 or lanes_y.size == 0:
        raise ValueError(f"lanes_y must be a non-empty (L,) array, got {lanes_y!r}")
    if ego[3] < 0:
        raise ValueError(f"ego speed must be >= 0, got {ego[3]!r}")
    times = cfg.times
    lane = int(np.argmin(np.abs(lanes_y - ego[1])))
    speeds = target_speeds(float(ego[3]), cfg)
    dist, spd, acc = speed_profile(float(ego[3]), speeds, times, cfg.accel_max, cfg.brake)
    vy0 = float(ego[3] * np.sin(ego[2]))
    width = float(np.median(np.abs(np.diff(lanes_y)))) if lanes_y.size > 1 else 4.0
    manoeuvres = [(lane, min(cfg.lane_change_durations), "keep")]
    for target in (lane - 1, lane + 1):
        if 0 <= target < lanes_y.size:
            manoeuvres += [(target, d, "change") for d in cfg.lane_change_durations]
    rows = []
    for target, duration, kind in manoeuvres:
        dy = lanes_y[target] - ego[1]
        # A duration is a pace, per lane width: a change re-planned halfway keeps its
        # pace over the half left (a fixed duration from every replan would never end).
        frac = max(abs(dy) / width, MIN_PACE_FRACTION) if width > 0 else 1.0
        lateral = lateral_profile(dy, duration * frac, times, vy0)
        if kind == "keep":
            keep = lateral
        for k, vt in enumerate(speeds):
            rows.append((dist[k], spd[k], acc[k], *lateral, vt, target,
                         0.0 if kind == "keep" else duration, kind))
    d_idm, v_idm, a_idm = idm_profile(float(ego[3]), lead_gap, lead_speed, times, cfg)
    rows.append((d_idm, v_idm, a_idm, *keep, np.nan, lane, 0.0, "idm"))  # keeps its lane
    d, v, a, y, vy, ay = (np.stack([r[i] for r in rows]) for i in range(6))
    yaw = np.arctan2(vy, np.maximum(v, 1e-6))
    poses = np.stack([ego[0] + d, ego[1] + y, yaw], axis=-1)
    return Candidates(
        poses=poses, speed=v, lon_accel=a, lat_accel=ay,
        target_speed=np.array([r[6] for r in rows], dtype=np.float64),
        target_lane=np.array([r[7] for r in rows], dtype=np.int64),
        duration=np.array([r[8] for r in rows], dtype=np.float64),
        kind=np.array([r[9] for r in rows]), times=times, x0=float(ego[0]))

"""Constant-velocity Kalman tracker: pure predict/update/associate plus a thin wrapper.

State per track: ``[x, y, vx, vy]`` in the road frame (``docs/design.md``, frames) in
[m, m, m/s, m/s], covariance (4, 4), under the constant-velocity model of
:func:`uncertain_objects.prediction.transition`. Detections measure the position with their own
reported (x, y) covariance as measurement noise; extents and heading are carried from
the last associated detection with its covariance. The pure functions take batches
(struct of arrays) and return new arrays; :class:`Tracker` keeps the arrays between
frames and handles birth and death.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from sim_harness.config import TrackerConfig
from uncertain_objects import UncertainBoxes
from uncertain_objects.prediction import transition

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


def kf_predict(x: np.ndarray, P: np.ndarray, dt: float,
               process_noise) -> tuple[np.ndarray, np.ndarray]:
    """Predict states (N, 4) and covariances (N, 4, 4) ``dt`` seconds ahead
    (``process_noise``: one spectral density, or (along, across) the road)."""
    F, Q = transition(dt, process_noise)
    return x @ F.T, F @ P @ F.T + Q


def kf_update(x: np.ndarray, P: np.ndarray, z: np.ndarray,
              R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Update states (N, 4), covariances (N, 4, 4) with positions z (N, 2), noise R (N, 2, 2).

    Joseph form, so the covariance stays symmetric positive semi-definite.
    """
    S = P[:, :2, :2] + R
    K = np.linalg.solve(S, P[:, :2, :]).transpose(0, 2, 1)  # P H' S^-1, S symmetric
    innov = z - x[:, :2]
    x_new = x + np.einsum("nij,nj->ni", K, innov)
    IKH = np.eye(4)[None] - K @ H[None]
    P_new = IKH @ P @ IKH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
    return x_new, 0.5 * (P_new + P_new.transpose(0, 2, 1))


def _positive_part(S: np.ndarray) -> np.ndarray:
    """Symmetric matrices (N, k, k) with their negative eigenvalues set to zero."""
    w, V = np.linalg.eigh(S)
    return np.einsum("nij,nj,nkj->nik", V, np.maximum(w, 0.0), V)


def measurement_floor(R: np.ndarray, min_std: float) -> np.ndarray:
    """Position noises R (N, 2, 2) raised to at least ``min_std**2`` times the identity.

    Adds the positive part of ``min_std**2 I - R``, so an R already above the floor is
    returned unchanged (bit for bit) and a zero R (oracle perception) becomes
    ``min_std**2 I``.
    """
    if min_std <= 0 or R.shape[0] == 0:
        return R
    gap = min_std ** 2 * np.eye(2)[None] - R
    if not np.any(np.linalg.eigvalsh(gap) > 0):
        return R
    return R + _positive_part(gap)


def position_floor(P: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Raise the position block of covariances P (N, 4, 4) to at least R (N, 2, 2).

    Adds the positive part of ``R - P[:2, :2]`` (its eigen-decomposition with negative
    eigenvalues set to 0), so the result is positive semi-definite and dominates both
    the filter's position covariance and R in the Loewner order. For detectors whose
    errors repeat from frame to frame, where averaging detections does not shrink the
    error the way the filter assumes.
    """
    out = P.copy()
    out[:, :2, :2] += _positive_part(R - P[:, :2, :2])
    return out


def mahalanobis2(x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances (T, D) of detections z (D, 2) to tracks x (T, 4).

    The innovation covariance of pair (t, d) is ``P_t[:2, :2] + R_d``.
    """
    S = P[:, None, :2, :2] + R[None, :, :, :]
    d = z[None, :, :] - x[:, None, :2]
    return np.einsum("tdi,tdi->td", d, np.linalg.solve(S, d[..., None])[..., 0])


def associate(cost: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """Hungarian assignment of tracks (rows) to detections (columns) under a gate.

    Returns the matched (track, detection) index arrays; pairs with ``cost > gate``
    are never matched.
    """
    if cost.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    big = gate * 1e3 + 1.0
    rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, big))
    keep = cost[rows, cols] <= gate
    return rows[keep].astype(np.int64), cols[keep].astype(np.int64)


def birth(z: np.ndarray, R: np.ndarray, velocity_prior: np.ndarray,
          speed_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Initial states and covariances of tracks born from detections z (N, 2), R (N, 2, 2)."""
    n = z.shape[0]
    x = np.concatenate([z, np.broadcast_to(velocity_prior, (n, 2))], axis=1)
    P = np.zeros((n, 4, 4))
    P[:, :2, :2] = R
    P[:, 2, 2] = speed_std ** 2
    P[:, 3, 3] = min(speed_std, 1.0) ** 2  # highway traffic moves along the road
    return x, P


#: Frames over which the acceleration is the velocity's change (1 s at 5 Hz).
ACCEL_WINDOW = 5


@dataclass
class Tracks:
    """Struct-of-arrays track table.

    Attributes
    ----------
    ids : (T,) track ids. x : (T, 4) states. P : (T, 4, 4) covariances.
    shape_mean : (T, 4) [log l, log w, sin 2phi, cos 2phi] of the last detection.
    shape_cov : (T, 4, 4) its covariance. misses : (T,) frames since the last hit.
    hits : (T,) number of hits. truth : (T,) id of the true object of the last
    detection (-1: a false positive), used by metrics only. accel : (T,) the
    along-road acceleration estimate [m/s^2] and vx_hist : (T, ACCEL_WINDOW) the
    filter's along-road velocity over the last frames (:func:`update_accel`).
    """

    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    x: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    P: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    shape_mean: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    shape_cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    misses: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    hits: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    truth: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    accel: np.ndarray = field(default_factory=lambda: np.zeros(0))
    vx_hist: np.ndarray = field(default_factory=lambda: np.zeros((0, ACCEL_WINDOW)))

    def __len__(self) -> int:
        return int(self.ids.size)

    def select(self, idx) -> Tracks:
        return Tracks(*(getattr(self, f)[idx] for f in _FIELDS))

    @staticmethod
    def concat(a: Tracks, b: Tracks) -> Tracks:
        return Tracks(*(np.concatenate([getattr(a, f), getattr(b, f)]) for f in _FIELDS))

    def boxes(self, frame: str = "road", origin=(0.0, 0.0)) -> UncertainBoxes:
        """Each track's box now as UncertainBoxes: the filter's (x, y) block and
        velocity (with its covariance), the last detection's shape block; ``ids`` are
        the track ids."""
        n = len(self)
        mean = np.concatenate([self.x[:, :2], self.shape_mean], axis=1)
        cov = np.zeros((n, 6, 6))
        cov[:, :2, :2] = self.P[:, :2, :2]
        cov[:, 2:, 2:] = self.shape_cov
        return UncertainBoxes(mean, cov=cov, velocity=self.x[:, 2:],
                              velocity_cov=self.P[:, 2:, 2:], ids=self.ids, frame=frame,
                              origin=origin)


_FIELDS = ("ids", "x", "P", "shape_mean", "shape_cov", "misses", "hits", "truth", "accel",
           "vx_hist")

def update_accel(vx_hist: np.ndarray, vx: np.ndarray, dt: float,
                 hits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The along-road velocity history (T, ACCEL_WINDOW) shifted by one frame with the
    filter's velocities vx (T,) now, and the acceleration estimate (T,) [m/s^2].

    The estimate is the change of the filter's along-road velocity over the last
    ``ACCEL_WINDOW - 1`` frames of ``dt`` [s] (the tracker's frames are regular): a
    constant-velocity filter has no acceleration state, and single-frame differences
    jump where a maneuver-pass update moves the velocity by a step. 0 until a track
    has :data:`ACCEL_WINDOW` hits (the first updates pull the velocity from the birth
    prior to the vehicle's, which is no acceleration) and when ``dt`` is 0.
    """
    hist = np.concatenate([vx_hist[:, 1:], vx[:, None]], axis=1)
    span = (ACCEL_WINDOW - 1) * dt
    if span <= 0:
        return hist, np.zeros(vx.shape[0])
    a = (hist[:, -1] - hist[:, 0]) / span
    return hist, np.where(hits >= ACCEL_WINDOW, a, 0.0)


def tracker_step(tracks: Tracks, dets: UncertainBoxes, dt: float, cfg: TrackerConfig,
                 velocity_prior: np.ndarray, next_id: int) -> tuple[Tracks, int]:
    """One frame: predict, gate and associate, update, birth, death (pure).

    Parameters
    ----------
    tracks : the table after the previous frame.
    dets : the frame's detections (their ``ids``, the true objects behind them, are
        carried into ``Tracks.truth`` for the metrics; -1 when absent).
    dt : time since the previous frame [s].
    velocity_prior : (2,) initial velocity of new tracks [m/s].
    next_id : the id the next new track gets.

    Returns
    -------
    tracks, next_id
    """
    det_mean, det_cov = dets.mean, dets.cov
    det_truth = (dets.ids if dets.ids is not None
                 else np.full(len(dets), -1, dtype=np.int64))
    x, P = kf_predict(tracks.x, tracks.P, dt, cfg.noise)
    tr = Tracks(tracks.ids.copy(), x, P, tracks.shape_mean.copy(), tracks.shape_cov.copy(),
                tracks.misses + 1, tracks.hits.copy(), tracks.truth.copy(),
                tracks.accel.copy(), tracks.vx_hist.copy())
    z, R = det_mean[:, :2], measurement_floor(det_cov[:, :2, :2], cfg.min_measurement_std)
    rows, cols = associate(mahalanobis2(tr.x, tr.P, z, R), cfg.gate_chi2)
    if cfg.maneuver_noise is not None and len(tr) and z.shape[0]:
        # The maneuver pass: tracks left without a detection are predicted again with
        # the maneuver density (a lead braking at 6-8 m/s^2 leaves the constant-velocity
        # gate within a second) and offered the detections left over.
        free_t = np.setdiff1d(np.arange(len(tr)), rows)
        free_d = np.setdiff1d(np.arange(z.shape[0]), cols)
        if free_t.size and free_d.size:
            xm, Pm = kf_predict(tracks.x[free_t], tracks.P[free_t], dt, cfg.maneuver)
            r2, c2 = associate(mahalanobis2(xm, Pm, z[free_d], R[free_d]), cfg.gate_chi2)
            if r2.size:
                tr.x[free_t[r2]], tr.P[free_t[r2]] = xm[r2], Pm[r2]
                rows = np.concatenate([rows, free_t[r2]])
                cols = np.concatenate([cols, free_d[c2]])
    if cfg.initiation_speed_std is not None and len(tr) and z.shape[0]:
        rows, cols = _initiation_pass(tracks, tr, rows, cols, z, R, dt, cfg)
    if rows.size:
        xu, Pu = kf_update(tr.x[rows], tr.P[rows], z[cols], R[cols])
        if cfg.position_floor:
            Pu = position_floor(Pu, R[cols])
        tr.x[rows], tr.P[rows] = xu, Pu
        tr.shape_mean[rows] = det_mean[cols, 2:]
        tr.shape_cov[rows] = det_cov[cols, 2:, 2:]
        tr.misses[rows] = 0
        tr.hits[rows] += 1
        tr.truth[rows] = det_truth[cols]
    tr.vx_hist, tr.accel = update_accel(tr.vx_hist, tr.x[:, 2], dt, tr.hits)
    alive = tr.select(tr.misses <= cfg.max_misses)
    new = np.setdiff1d(np.arange(det_mean.shape[0]), cols)
    if new.size:
        bx, bP = birth(z[new], R[new], velocity_prior, cfg.birth_speed_std)
        born = Tracks(np.arange(next_id, next_id + new.size, dtype=np.int64), bx, bP,
                      det_mean[new, 2:].copy(), det_cov[new, 2:, 2:].copy(),
                      np.zeros(new.size, dtype=np.int64), np.ones(new.size, dtype=np.int64),
                      det_truth[new].astype(np.int64), np.zeros(new.size),
                      np.repeat(bx[:, 2:3], ACCEL_WINDOW, axis=1))
        alive = Tracks.concat(alive, born)
        next_id += int(new.size)
    return alive, next_id


def _initiation_pass(tracks: Tracks, tr: Tracks, rows: np.ndarray, cols: np.ndarray,
                     z: np.ndarray, R: np.ndarray, dt: float, cfg: TrackerConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Two-point initiation: tracks born last frame (one hit, velocity still the birth
    prior) that no detection fits are predicted again with an along-road speed std of
    ``cfg.initiation_speed_std`` and offered the detections left over; a match is
    updated from that prediction, so its velocity becomes the two positions'
    difference. Without it a vehicle far slower than the ego (a stopped car, seen
    at 25 m/s) is born again every frame at the ego's speed and never confirmed.
    Returns the extended (rows, cols); ``tr`` is updated in place for new matches."""
    free_t = np.setdiff1d(np.flatnonzero(tracks.hits == 1), rows)
    free_d = np.setdiff1d(np.arange(z.shape[0]), cols)
    if not (free_t.size and free_d.size):
        return rows, cols
    P0 = tracks.P[free_t].copy()
    P0[:, 2, 2] = np.maximum(P0[:, 2, 2], cfg.initiation_speed_std ** 2)
    xi, Pi = kf_predict(tracks.x[free_t], P0, dt, cfg.noise)
    r3, c3 = associate(mahalanobis2(xi, Pi, z[free_d], R[free_d]), cfg.gate_chi2)
    if not r3.size:
        return rows, cols
    tr.x[free_t[r3]], tr.P[free_t[r3]] = xi[r3], Pi[r3]
    return np.concatenate([rows, free_t[r3]]), np.concatenate([cols, free_d[c3]])


class Tracker:
    """Stateful wrapper around :func:`tracker_step`.

    Examples
    --------
    >>> tracker = Tracker(TrackerConfig())
    >>> tracks = tracker.step(UncertainBoxes(np.zeros((0, 6))), 0.2)
    >>> len(tracks)
    0
    """

    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.tracks = Tracks()
        self.next_id = 0
        self.velocity_prior = np.zeros(2)

    def step(self, dets: UncertainBoxes, dt: float) -> Tracks:
        """Advance by ``dt`` [s] and take one frame of detections; returns the tracks."""
        if not isinstance(dets, UncertainBoxes):
            raise ValueError(f"dets must be UncertainBoxes, got {type(dets).__name__}")
        self.tracks, self.next_id = tracker_step(self.tracks, dets, dt, self.cfg,
                                                 self.velocity_prior, self.next_id)
        return self.tracks

    def confirmed(self) -> Tracks:
        """The tracks with at least ``cfg.confirm_hits`` detections."""
        return self.tracks.select(self.tracks.hits >= self.cfg.confirm_hits)

    def checked(self) -> Tracks:
        """The tracks the planner checks against: the confirmed ones and, with
        ``cfg.tentative_checks``, the tentative ones seen in this frame with two hits
        or more (their velocity is two positions' difference, not the birth prior)."""
        t = self.tracks
        keep = t.hits >= self.cfg.confirm_hits
        if self.cfg.tentative_checks:
            keep |= (t.hits >= 2) & (t.misses == 0)
        return t.select(keep)

    def reset(self) -> None:
        """Drop every track (ids keep counting up)."""
        self.tracks = Tracks()

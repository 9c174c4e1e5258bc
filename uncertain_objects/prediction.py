"""Constant-velocity prediction of uncertain objects from a tracker's state covariance.

A tracker holds each object's state ``[x, y, vx, vy]`` (sensor frame, [m], [m/s]) with a
full 4x4 covariance P, cross terms included. Over a time ``dt`` the constant-velocity
model gives ``z' = F z + w`` with

    F = [[I, dt I], [0, I]],    Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]],

Q the covariance of a continuous white-noise acceleration of spectral density ``q``
[m^2/s^3] per axis (filterpy's ``Q_continuous_white_noise``), so ``P' = F P F^T + Q``.

The predicted object is the box moved to ``(x + vx dt, y + vy dt)`` whose x-y covariance
is the top-left 2x2 block of P'. Extents and heading keep their mean and covariance
(a constant-velocity model does not turn or resize). Cross covariances between position
and the other parameters s = [log l, log w, sin 2phi, cos 2phi] follow from a linear
Gaussian model with these assumptions:

1. The tracker's position covariance ``Pxx`` supersedes the box's own ``P0``; the box's
   position-to-s cross covariance C is carried over with its whitened correlation kept,
   ``C0 = Pxx^(1/2) P0^(-1/2) C`` (so ``C0 = C`` when the two agree, the usual case of a
   box built from the tracker's estimate);
2. s depends on the state only through the position: ``s = s_mean + B (x - x_mean) + e``
   with ``B = C0^T Pxx^-1`` and e independent of position, velocity and process noise
   (velocity and shape are correlated only through position).

Then ``Cov(x', s) = (Pxx + dt Pvx) Pxx^-1 C0`` and the predicted 6x6 covariance is
positive semi-definite for any valid inputs (it is the covariance of a linear map of a
Gaussian). Pseudo-inverses and symmetric square roots serve singular blocks.
"""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, as_batch

# Relative eigenvalue floor for pseudo-inverse square roots.
_EIG_RTOL = 1e-12
# Relative tolerance for symmetry and semi-definiteness of state_cov.
_PSD_RTOL = 1e-9


def _check_scalar(name: str, value: object) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return v


def _check_noise(process_noise: object) -> np.ndarray:
    """q per axis (2,): one number for both axes, or a pair (q_x, q_y)."""
    if np.ndim(process_noise) == 0:
        q = _check_scalar("process_noise", process_noise)
        return np.array([q, q])
    try:
        arr = np.asarray(process_noise, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"process_noise must be a number or a pair (q_x, q_y), got "
                         f"{process_noise!r}") from None
    if arr.shape != (2,):
        raise ValueError(f"process_noise must be a number or a pair (q_x, q_y), got shape "
                         f"{arr.shape}")
    return np.array([_check_scalar("process_noise[0]", arr[0]),
                     _check_scalar("process_noise[1]", arr[1])])


def transition(dt: float, process_noise) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity transition F and process noise Q for ``[x, y, vx, vy]``.

    Parameters
    ----------
    dt : float
        Prediction time [s], >= 0.
    process_noise : float or (2,)
        Spectral density q of the white-noise acceleration [m^2/s^3], >= 0: one for
        both axes, or ``(q_x, q_y)`` per axis of the frame (on a road frame: along and
        across the road, whose traffic accelerates far more along than across).

    Returns
    -------
    F, Q : numpy.ndarray, shape (4, 4)

    Examples
    --------
    >>> F, Q = transition(2.0, 3.0)
    >>> [float(F[0, 2]), float(Q[0, 0]), float(Q[0, 2]), float(Q[2, 2])]
    [2.0, 8.0, 6.0, 6.0]
    >>> _, Q = transition(2.0, (3.0, 0.75))
    >>> [float(Q[0, 0]), float(Q[1, 1]), float(Q[1, 3]), float(Q[0, 1])]
    [8.0, 2.0, 1.5, 0.0]
    """
    dt = _check_scalar("dt", dt)
    q = np.diag(_check_noise(process_noise))
    eye = np.eye(2)
    F = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    Q = np.block([[dt**3 / 3 * q, dt**2 / 2 * q], [dt**2 / 2 * q, dt * q]])
    return F, Q


def _check_state_cov(state_cov: object, n: int) -> np.ndarray:
    try:
        P = np.asarray(state_cov, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"state_cov must be numeric, got {state_cov!r}") from None
    if P.shape == (4, 4):
        P = np.broadcast_to(P, (n, 4, 4))
    if P.shape != (n, 4, 4):
        raise ValueError(f"state_cov must have shape (4, 4) or ({n}, 4, 4), got shape {P.shape}")
    P = check_finite("state_cov", P)
    scale = np.maximum(np.abs(P).max(axis=(1, 2), initial=0.0), 1e-300)
    asym = np.abs(P - np.swapaxes(P, 1, 2)).max(axis=(1, 2), initial=0.0)
    if (asym > _PSD_RTOL * scale).any():
        i = int(np.argmax(asym > _PSD_RTOL * scale))
        raise ValueError(f"state_cov must be symmetric, got asymmetry {asym[i]!r} in object {i}")
    P = 0.5 * (P + np.swapaxes(P, 1, 2))
    if n:
        low = np.linalg.eigvalsh(P)[:, 0]
        if (low < -_PSD_RTOL * scale).any():
            i = int(np.argmax(low < -_PSD_RTOL * scale))
            raise ValueError(
                f"state_cov must be positive semi-definite, got eigenvalue {low[i]!r} "
                f"in object {i}"
            )
    return P


def _sqrt_and_pinv_sqrt(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric square root and pseudo-inverse square root of PSD matrices (..., d, d)."""
    w, V = np.linalg.eigh(A)
    floor = _EIG_RTOL * np.maximum(np.abs(w).max(axis=-1, keepdims=True), 1e-300)
    pos = w > floor
    sq = np.where(pos, np.sqrt(np.clip(w, 0.0, None)), 0.0)
    inv = np.where(pos, 1.0 / np.where(pos, sq, 1.0), 0.0)
    Vt = np.swapaxes(V, -1, -2)
    return (V * sq[..., None, :]) @ Vt, (V * inv[..., None, :]) @ Vt


def time_invariant_parts(cov: np.ndarray, state_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The parts of :func:`predict_arrays` that do not depend on the time: the boxes'
    position-to-shape cross-covariance carried over to the tracker's position
    covariance, ``C0`` (N, 2, 4), and that covariance's pseudo-inverse (N, 2, 2)."""
    Pxx = state_cov[:, :2, :2]
    sq_x, isq_x = _sqrt_and_pinv_sqrt(Pxx)
    _, isq_0 = _sqrt_and_pinv_sqrt(cov[:, :2, :2])
    return sq_x @ isq_0 @ cov[:, :2, 2:], isq_x @ isq_x


def predict_arrays(mean: np.ndarray, cov: np.ndarray, state_cov: np.ndarray,
                   velocity: np.ndarray, dt: float, process_noise: float,
                   fixed: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Array form of :func:`predict` for N objects.

    Parameters
    ----------
    mean : (N, 6), cov : (N, 6, 6)
        The boxes' parameter means and covariances.
    state_cov : (N, 4, 4)
        Tracker covariances of ``[x, y, vx, vy]`` (validated PSD).
    velocity : (N, 2)
        Mean velocities [m/s], sensor frame.
    dt : float, process_noise : float or (2,)
        See :func:`transition`.
    fixed : the time-independent parts of the same ``cov`` and ``state_cov``
        (:func:`time_invariant_parts`), when several times are predicted from one state; None:
        computed here.

    Returns
    -------
    mean (N, 6), cov (N, 6, 6), state_cov (N, 4, 4) after dt.
    """
    F, Q = transition(dt, process_noise)
    P = state_cov
    P_new = F @ P @ F.T + Q
    m = np.array(mean, dtype=np.float64, copy=True)
    m[:, :2] += dt * velocity
    C0, Pxx_pinv = time_invariant_parts(cov, P) if fixed is None else fixed
    cross = (P[:, :2, :2] + dt * P[:, 2:, :2]) @ Pxx_pinv @ C0
    c = np.array(cov, dtype=np.float64, copy=True)
    c[:, :2, :2] = P_new[:, :2, :2]
    c[:, :2, 2:] = cross
    c[:, 2:, :2] = np.swapaxes(cross, 1, 2)
    return m, c, P_new


def _check_inputs(boxes: UncertainBoxes, state_cov: object, velocity: object
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`predict`'s tracker covariances (N, 4, 4) and velocities (N, 2), checked."""
    n = len(boxes)
    P = _check_state_cov(state_cov, n)
    if velocity is None:
        if boxes.velocity is None:
            raise ValueError("velocity is needed: the boxes carry none")
        velocity = boxes.velocity
    try:
        vel = np.asarray(velocity, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"velocity must be numeric, got {velocity!r}") from None
    if vel.shape == (2,):
        vel = np.broadcast_to(vel, (n, 2))
    if vel.shape != (n, 2):
        raise ValueError(f"velocity must have shape (2,) or ({n}, 2), got shape {vel.shape}")
    return P, check_finite("velocity", vel)


def predict(box: UncertainBox | UncertainBoxes, state_cov: np.ndarray, dt: float,
            process_noise=0.0, *, velocity: np.ndarray | None = None
            ) -> UncertainBox | UncertainBoxes:
    """Predict an uncertain object forward under constant velocity.

    Parameters
    ----------
    box : UncertainBox or UncertainBoxes
        The object(s) now, sensor frame.
    state_cov : array_like, shape (4, 4), or (N, 4, 4) for a batch
        The tracker's covariance of ``[x, y, vx, vy]`` [m, m, m/s, m/s], cross terms
        included; a single (4, 4) matrix is shared by all boxes of a batch.
    dt : float
        Prediction time [s], >= 0.
    process_noise : float or (2,)
        Spectral density of the white-noise acceleration [m^2/s^3], >= 0, for both
        axes or per axis (:func:`transition`).
    velocity : array_like, shape (2,), or (N, 2) for a batch, optional
        The tracker's mean velocity ``[vx, vy]`` [m/s] (keyword only); None: the
        boxes' own ``velocity``.

    Returns
    -------
    UncertainBox or UncertainBoxes
        The predicted object(s) (see the module docstring for the model), carrying the
        velocity and, as ``velocity_cov``, the velocity block of ``F P F^T + Q``. Label,
        score, class probabilities, heading, ids and frame are kept; the
        epistemic/aleatoric split is not carried over (the position part now comes from
        the tracker).

    Examples
    --------
    >>> b = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[0.1, 0.1, 0, 0, 0, 0])
    >>> P = np.diag([0.1, 0.1, 1.0, 1.0])
    >>> b2 = predict(b, P, 2.0, 0.0, velocity=[10.0, 0.0])
    >>> b2.x, round(float(b2.cov[0, 0]), 6)
    (20.0, 4.1)
    """
    boxes, single = as_batch(box, "box")
    P, vel = _check_inputs(boxes, state_cov, velocity)
    mean, cov, P_new = predict_arrays(boxes.mean, boxes.cov, P, vel, dt, process_noise)
    out = boxes.replace_arrays(mean=mean, cov=cov, var_epistemic=None, var_aleatoric=None,
                               velocity=vel, velocity_cov=P_new[:, 2:, 2:])
    return out[0] if single else out


def predict_over(boxes: UncertainBoxes, state_cov: np.ndarray, times, process_noise=0.0,
                 *, velocity: np.ndarray | None = None) -> list[UncertainBoxes]:
    """:func:`predict` of a batch to several times at once: ``[predict(boxes, state_cov,
    t, process_noise, velocity=velocity) for t in times]``, the same numbers, with the
    inputs checked and the time-independent parts computed once.

    >>> b = UncertainBoxes.from_poses([0.0], [0.0], [0.0], 4.0, 2.0, std_x=0.3,
    ...                               std_y=0.3)
    >>> out = predict_over(b, np.diag([0.1, 0.1, 1.0, 1.0]), [0.0, 2.0],
    ...                    velocity=[[10.0, 0.0]])
    >>> [round(float(o.mean[0, 0]), 1) for o in out]
    [0.0, 20.0]
    """
    boxes, _ = as_batch(boxes, "boxes")
    P, vel = _check_inputs(boxes, state_cov, velocity)
    fixed = time_invariant_parts(boxes.cov, P)
    out = []
    for dt in times:
        mean, cov, P_new = predict_arrays(boxes.mean, boxes.cov, P, vel, dt, process_noise,
                                          fixed)
        out.append(boxes.replace_arrays(mean=mean, cov=cov, var_epistemic=None,
                                        var_aleatoric=None, velocity=vel,
                                        velocity_cov=P_new[:, 2:, 2:]))
    return out


def predict_state_cov(state_cov: np.ndarray, dt: float, process_noise: float = 0.0) -> np.ndarray:
    """The tracker's covariance after dt: ``F P F^T + Q``, (4, 4) or (N, 4, 4)."""
    P = np.asarray(state_cov, dtype=np.float64)
    single = P.shape == (4, 4)
    P = _check_state_cov(P[None] if single else P, 1 if single or P.ndim != 3 else len(P))
    F, Q = transition(dt, process_noise)
    out = F @ P @ F.T + Q
    return out[0] if single else out

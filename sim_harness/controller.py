"""Tracking controller and the exact ego model, so a checked trajectory is the driven one.

The ego is a highway-env ``Vehicle`` driven by ContinuousAction: a kinematic bicycle
integrated with explicit Euler at the simulation frequency, the action held over a
policy step. :func:`bicycle_step` repeats that integration (road frame of docs/design.md; the
equations are unchanged by the reflection), and :func:`rollout` runs the feedback law
:func:`track_control` through it for a batch of references. Since the ego's dynamics
are deterministic, the controls of a rollout, sent to highway-env, reproduce the rolled
out states (to rounding) until the ego is hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_harness.env_adapter import ACCEL_RANGE, SPEED_RANGE, STEERING_RANGE


@dataclass(frozen=True)
class ControllerGains:
    """Gains of :func:`track_control`.

    Parameters
    ----------
    k_lateral : lateral error to heading command [1/s].
    tau_heading : heading time constant [s].
    max_heading : largest heading relative to the road during a lane change [rad].
    """

    k_lateral: float = 0.7
    tau_heading: float = 0.5
    max_heading: float = 0.2


def bicycle_step(state: np.ndarray, accel: np.ndarray, steer: np.ndarray, dt: float,
                 length: float = 5.0) -> np.ndarray:
    """One Euler step of highway-env's kinematic bicycle.

    Parameters
    ----------
    state : (..., 4) [x, y, yaw, speed] in [m, m, rad, m/s].
    accel : (...) acceleration [m/s^2]; steer : (...) front-wheel angle [rad].
    dt : step [s]. length : vehicle length [m] (wheelbase of the model).
    """
    return np.stack(_step(*np.moveaxis(state, -1, 0), accel, steer, dt, length), axis=-1)


def _step(x, y, yaw, v, accel, steer, dt: float, length: float) -> tuple:
    """:func:`bicycle_step` on the state's components (x, y, yaw, v)."""
    lo, hi = SPEED_RANGE
    a = np.where(v > hi, np.minimum(accel, hi - v), accel)
    a = np.where(v < lo, np.maximum(a, lo - v), a)
    beta = np.arctan(0.5 * np.tan(steer))
    return (x + v * np.cos(yaw + beta) * dt, y + v * np.sin(yaw + beta) * dt,
            yaw + v * np.sin(beta) / (length / 2) * dt, v + a * dt)


def track_control(state: np.ndarray, y_ref: np.ndarray, v_next: np.ndarray, dt: float,
                  gains: ControllerGains = ControllerGains(),
                  length: float = 5.0, yaw_ref: np.ndarray | float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Controls that steer to the lane line ``y_ref`` and reach speed ``v_next`` in ``dt``.

    Parameters
    ----------
    state : (..., 4) [x, y, yaw, speed]. y_ref : (...) lane centre, or the reference
        path's offset at the end of the step [m].
    v_next : (...) speed wanted at the end of the step [m/s]. dt : policy step [s].
    yaw_ref : (...) the reference path's heading [rad], fed forward (0: a lane line).

    Returns
    -------
    accel [m/s^2], steer [rad], both clipped to highway-env's action ranges.
    """
    _, y, yaw, v = np.moveaxis(state, -1, 0)
    return _control(y, yaw, v, y_ref, v_next, dt, gains, length, yaw_ref)


def _control(y, yaw, v, y_ref, v_next, dt: float, gains: ControllerGains, length: float,
             yaw_ref) -> tuple[np.ndarray, np.ndarray]:
    """:func:`track_control` on the state's components y, yaw, v."""
    accel = np.clip((v_next - v) / dt, *ACCEL_RANGE)
    vs = np.maximum(v, 1.0)
    heading_cmd = np.clip(yaw_ref - np.arctan(gains.k_lateral * (y - y_ref) / vs),
                          -gains.max_heading, gains.max_heading)
    rate = (heading_cmd - yaw) / max(gains.tau_heading, dt)
    sin_beta = np.clip(rate * (length / 2) / vs, -0.7, 0.7)
    steer = np.arctan(2.0 * np.tan(np.arcsin(sin_beta)))
    return accel, np.clip(steer, *STEERING_RANGE)


@dataclass(frozen=True)
class Rollout:
    """A batch of driven trajectories.

    Attributes
    ----------
    states : (C, K + 1, 4) states at policy steps. fine : (C, K * substeps + 1, 4)
    states at every integration step. controls : (C, K, 2) [accel, steer] per policy step.
    """

    states: np.ndarray
    fine: np.ndarray
    controls: np.ndarray


def rollout(state0: np.ndarray, y_ref: np.ndarray, v_ref: np.ndarray, dt: float,
            substeps: int, gains: ControllerGains = ControllerGains(),
            length: float = 5.0, yaw_ref: np.ndarray | None = None) -> Rollout:
    """Drive :func:`track_control` through the exact model for K policy steps.

    Parameters
    ----------
    state0 : (4,) or (C, 4) start state. y_ref : (C,) lane centre per trajectory, or
        (C, K) a reference path's offset at the end of each policy step [m].
    v_ref : (C, K) speed wanted at the end of each policy step [m/s].
    dt : policy step [s]. substeps : integration steps per policy step.
    yaw_ref : optional (C, K) the reference path's heading per policy step [rad], fed
        forward to the steering (with a (C, K) ``y_ref``: a lattice lane change).
    """
    v_ref = np.atleast_2d(np.asarray(v_ref, dtype=np.float64))
    c, k = v_ref.shape
    state = np.broadcast_to(np.asarray(state0, dtype=np.float64), (c, 4)).copy()
    y_ref = np.asarray(y_ref, dtype=np.float64)
    if y_ref.ndim <= 1:  # a lane centre per trajectory, held over the steps
        y_ref = np.broadcast_to(y_ref, (c,))[:, None]
    y_ref = np.broadcast_to(y_ref, (c, k))
    yaw_ref = np.zeros((c, k)) if yaw_ref is None else np.broadcast_to(
        np.asarray(yaw_ref, dtype=np.float64), (c, k))
    states = np.empty((c, k + 1, 4))
    fine = np.empty((c, k * substeps + 1, 4))
    controls = np.empty((c, k, 2))
    states[:, 0] = fine[:, 0] = state
    h = dt / substeps
    comp = tuple(state.T.copy())  # x, y, yaw, v: the steps work on the components
    for i in range(k):
        a, s = _control(*comp[1:], y_ref[:, i], v_ref[:, i], dt, gains, length, yaw_ref[:, i])
        controls[:, i, 0], controls[:, i, 1] = a, s
        for j in range(substeps):
            comp = _step(*comp, a, s, h, length)
            for d in range(4):
                fine[:, i * substeps + j + 1, d] = comp[d]
        states[:, i + 1] = fine[:, (i + 1) * substeps]
    return Rollout(states, fine, controls)


def speed_profile(v0: float, v_target: np.ndarray, n: int, dt: float, accel_max: float,
                  brake: float) -> np.ndarray:
    """Speeds (C, n) approaching each target with bounded acceleration and braking.

    Parameters
    ----------
    v0 : current speed [m/s]. v_target : (C,) target speeds [m/s].
    n : policy steps. dt : policy step [s]. accel_max, brake : limits [m/s^2] (> 0).
    """
    v_target = np.asarray(v_target, dtype=np.float64)
    t = dt * np.arange(1, n + 1)
    up = np.minimum(v0 + accel_max * t[None, :], v_target[:, None])
    down = np.maximum(v0 - brake * t[None, :], v_target[:, None])
    return np.where(v_target[:, None] >= v0, up, down)


def fallback_profile(v_ref: np.ndarray, commit: int, dt: float, decel: float) -> np.ndarray:
    """Speeds (C, n) that follow ``v_ref`` (C, n) for ``commit`` policy steps, then brake
    at ``decel`` [m/s^2] to a stop; never faster than ``v_ref`` itself.

    The contingency a plan keeps (docs/design.md, "contingency checks"): driving a
    candidate's first ``commit`` steps is safe when braking from there is.

    >>> fallback_profile(np.full((1, 5), 10.0), 2, 0.5, 4.0).tolist()
    [[10.0, 10.0, 8.0, 6.0, 4.0]]
    """
    v_ref = np.asarray(v_ref, dtype=np.float64)
    n = v_ref.shape[-1]
    if not 1 <= commit <= n:
        raise ValueError(f"commit must lie in [1, {n}] policy steps, got {commit!r}")
    if not decel > 0:
        raise ValueError(f"decel must be positive, got {decel!r}")
    k = np.arange(1, n - commit + 1)
    brake = np.maximum(v_ref[..., commit - 1:commit] - decel * dt * k, 0.0)
    out = v_ref.copy()
    out[..., commit:] = np.minimum(v_ref[..., commit:], brake)
    return out

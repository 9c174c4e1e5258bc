"""Rectangle corners, wrapped-normal heading moments and frame-change Jacobians for the
parameter vector ``[x, y, log l, log w, sin 2phi, cos 2phi]`` (sensor frame, metres,
radians)."""

from __future__ import annotations

import numpy as np


def box_corners(x, y, yaw, length, width) -> np.ndarray:
    """Corners of rectangles, counter-clockwise from the front-right corner.

    Parameters
    ----------
    x, y : array_like, centre [m], sensor frame; all inputs broadcast together.
    yaw : array_like, heading [rad], counter-clockwise from +x.
    length, width : array_like, extents along and across the heading [m].

    Returns
    -------
    ndarray, shape (..., 4, 2): front-right, front-left, rear-left, rear-right.

    Examples
    --------
    >>> box_corners(0.0, 0.0, 0.0, 4.0, 2.0)[0].tolist()
    [2.0, -1.0]
    """
    x, y, yaw, length, width = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                                     for a in (x, y, yaw, length, width)))
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    u = 0.5 * length[..., None] * np.array([1.0, 1.0, -1.0, -1.0])
    v = 0.5 * width[..., None] * np.array([-1.0, 1.0, 1.0, -1.0])
    return np.stack([x[..., None] + c * u - s * v, y[..., None] + s * u + c * v], axis=-1)


def wrapped_heading_moments(yaw, std_yaw):
    """Mean and covariance of ``(sin 2phi, cos 2phi)`` for ``phi ~ N(yaw, std_yaw^2)``.

    With ``theta = 2 phi ~ N(mu, s^2)``, ``mu = 2 yaw``, ``s = 2 std_yaw`` and
    ``a = 1 - exp(-s^2)``: ``E[sin] = e^{-s^2/2} sin mu``, ``E[cos] = e^{-s^2/2} cos mu``,
    and from ``E[cos^2 theta] = (1 + e^{-2 s^2} cos 2mu) / 2`` etc. (written with
    ``expm1`` so small ``s`` does not cancel):
    ``Var[sin] = a (cos^2 mu - a cos 2mu / 2)``, ``Var[cos] = a (sin^2 mu + a cos 2mu / 2)``,
    ``Cov[sin, cos] = -a (1 - a) sin 2mu / 2``. Unlike the linearised covariance
    (rank one, along the tangent) this has full rank for ``s > 0``.

    Returns
    -------
    mean : ndarray (..., 2), cov : ndarray (..., 2, 2).
    """
    mu = 2.0 * np.asarray(yaw, dtype=np.float64)
    s2 = (2.0 * np.asarray(std_yaw, dtype=np.float64)) ** 2
    a = -np.expm1(-s2)
    shrink = np.exp(-0.5 * s2)
    mean = np.stack([shrink * np.sin(mu), shrink * np.cos(mu)], axis=-1)
    c2 = np.cos(2 * mu)
    vss = a * (np.cos(mu) ** 2 - 0.5 * a * c2)
    vcc = a * (np.sin(mu) ** 2 + 0.5 * a * c2)
    vsc = -0.5 * a * (1.0 - a) * np.sin(2 * mu)
    cov = np.stack([np.stack([vss, vsc], -1), np.stack([vsc, vcc], -1)], -2)
    return mean, cov


def transform_matrix(theta: float) -> np.ndarray:
    """J for the frame change of y: rotation by theta, heading (2 phi) turned by 2 theta."""
    c, s = np.cos(theta), np.sin(theta)
    c2, s2 = np.cos(2 * theta), np.sin(2 * theta)
    J = np.eye(6)
    J[:2, :2] = [[c, -s], [s, c]]
    # sin(2phi + 2theta) = s2p c2 + c2p s2;  cos(2phi + 2theta) = c2p c2 - s2p s2
    J[4:, 4:] = [[c2, s2], [-s2, c2]]
    return J

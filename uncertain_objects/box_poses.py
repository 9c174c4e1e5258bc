"""Poses to the parameter vector: the vectorised conversion behind ``from_pose(s)``."""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import check_finite, check_nonnegative
from uncertain_objects.box_geometry import wrapped_heading_moments


def _checked(x, y, yaw, length, width, std_x, std_y, std_yaw, std_length, std_width,
             std_log_length, std_log_width):
    """:func:`pose_parameters` with every input checked, naming the first bad one."""
    vals = {}
    for k, v in dict(x=x, y=y, yaw=yaw, length=length, width=width).items():
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{k} must be numeric, got {v!r}") from None
        vals[k] = check_finite(k, np.atleast_1d(a))
    try:
        shape = np.broadcast_shapes(*(a.shape for a in vals.values()))
    except ValueError:
        raise ValueError("x, y, yaw, length, width must have one shape (N,), got shapes "
                         f"{[a.shape for a in vals.values()]}") from None
    if len(shape) != 1:
        raise ValueError(f"x, y, yaw, length, width must be scalars or (N,), got shape {shape}")
    n = shape[0]
    vals = {k: np.broadcast_to(a, (n,)) for k, a in vals.items()}
    for k in ("length", "width"):
        if (vals[k] <= 0).any():
            i = int(np.argmax(vals[k] <= 0))
            raise ValueError(f"{k} must be positive, got {float(vals[k][i])!r} at index {i}")
    for a, b in (("std_length", "std_log_length"), ("std_width", "std_log_width")):
        if locals()[a] is not None and locals()[b] is not None:
            raise ValueError(f"give {a} or {b}, not both")
    stds = {}
    for k, v in dict(std_x=std_x, std_y=std_y, std_yaw=std_yaw, std_length=std_length,
                     std_width=std_width, std_log_length=std_log_length,
                     std_log_width=std_log_width).items():
        if v is None:
            continue
        try:
            a = np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
        except ValueError:
            raise ValueError(f"{k} must be a scalar or shape ({n},), got shape "
                             f"{np.shape(v)}") from None
        a = check_finite(k, a)
        check_nonnegative(k, a)
        stds[k] = a
    zero = np.zeros(n)
    pose = np.stack([vals[k] for k in ("x", "y", "yaw", "length", "width")])
    std = np.stack([stds.get(k, zero) for k in ("std_x", "std_y", "std_yaw", "std_length",
                                                "std_width", "std_log_length",
                                                "std_log_width")])
    return _parameters(pose, std, "std_log_length" in stds, "std_log_width" in stds)

def pose_parameters(x, y, yaw, length, width, std_x, std_y, std_yaw, std_length, std_width,
                    std_log_length, std_log_width):
    """Means (N, 6), covariances (N, 6, 6) and yaws (N,) of boxes given by poses.

    See :meth:`uncertain_objects.UncertainBoxes.from_poses` for the parameters: position,
    extent and heading uncorrelated, log-normal extents (``std_length`` [m] through
    ``sigma_log^2 = log(1 + (std_length / length)^2)``, or ``std_log_length``
    directly), wrapped-normal heading moments; ``docs/design.md`` (parameter vector).
    """
    if (std_length is None or std_log_length is None) and (
            std_width is None or std_log_width is None):
        try:  # the fast path: stack everything, check it all at once
            pose = np.array(np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=np.float64))
                                                  for v in (x, y, yaw, length, width))))
            n = pose.shape[-1]
            std = np.array([np.broadcast_to(np.asarray(0.0 if v is None else v,
                                                       dtype=np.float64), (n,))
                            for v in (std_x, std_y, std_yaw, std_length, std_width,
                                      std_log_length, std_log_width)])
        except (TypeError, ValueError):
            pose = std = None
        if pose is not None and pose.ndim == 2 and np.isfinite(pose).all() \
                and (pose[3:] > 0).all() and np.isfinite(std).all() and (std >= 0).all():
            return _parameters(pose, std, std_log_length is not None,
                               std_log_width is not None)
    return _checked(x, y, yaw, length, width, std_x, std_y, std_yaw, std_length, std_width,
                    std_log_length, std_log_width)


def _parameters(pose: np.ndarray, std: np.ndarray, log_l: bool, log_w: bool):
    """Means, covariances and yaws from checked poses (5, N) and stds (7, N)."""
    x, y, yaw, length, width = pose
    n = pose.shape[1]
    hm, hc = wrapped_heading_moments(yaw, std[2])
    mean = np.empty((n, 6))
    mean[:, 0], mean[:, 1] = x, y
    mean[:, 2], mean[:, 3] = np.log(length), np.log(width)
    mean[:, 4:] = hm
    cov = np.zeros((n, 6, 6))
    cov[:, 0, 0] = std[0] ** 2
    cov[:, 1, 1] = std[1] ** 2
    cov[:, 2, 2] = std[5] ** 2 if log_l else np.log1p((std[3] / length) ** 2)
    cov[:, 3, 3] = std[6] ** 2 if log_w else np.log1p((std[4] / width) ** 2)
    cov[:, 4:, 4:] = hc
    return mean, cov, yaw

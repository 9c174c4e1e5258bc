"""One call for planners: an ego trajectory against uncertain objects over time.

:func:`check_trajectory` predicts the objects (constant velocity,
:func:`~uncertain_objects.predict`) to each time of the plan, builds their confidence
hulls (:func:`~uncertain_objects.confidence_hulls`), checks the ego footprints against
the hulls of their time step (:class:`~uncertain_objects.CollisionChecker`) and bounds
the plan's collision probability (:func:`~uncertain_objects.risk_bound`). All in the
boxes' frame [m, s]; see ``docs/design.md`` (planner API).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import UncertainBoxes, box_corners
from uncertain_objects.collision import CollisionChecker
from uncertain_objects.hull import Hulls, confidence_hulls
from uncertain_objects.prediction import predict
from uncertain_objects.probability import risk_bound


class TrajectoryCheck(NamedTuple):
    """Result of :func:`check_trajectory`.

    Attributes
    ----------
    collides : (T,) bool, whether the ego footprint at each time meets a hull.
    first_collision : int, the first colliding step, -1 when none does.
    risk : float, ``risk_bound`` of the plan under the predicted objects (an upper
        bound on P(the ego meets some object at some step)); NaN when not asked for.
    hulls : list over T of Hulls, the hulls checked at each time.
    predictions : list over T of UncertainBoxes, the predicted objects.
    """

    collides: np.ndarray
    first_collision: int
    risk: float
    hulls: list
    predictions: list


def ego_footprints(ego, poses=None) -> np.ndarray:
    """Ego footprints (T, M, 2) [m]: ``ego`` as given (T, M, 2), or one footprint (M, 2)
    in the ego's body frame (x forward, y left, origin at its reference point) moved
    along poses (T, 3) ``[x, y, yaw]``."""
    e = check_finite("ego", np.asarray(ego, dtype=np.float64))
    if poses is None:
        if e.ndim != 3 or e.shape[2] != 2 or e.shape[1] < 3:
            raise ValueError(f"ego must have shape (T, M, 2) (or (M, 2) with poses), got "
                             f"{e.shape}")
        return e
    if e.ndim != 2 or e.shape[1] != 2 or e.shape[0] < 3:
        raise ValueError(f"ego must be one footprint (M, 2) when poses are given, got {e.shape}")
    q = check_finite("poses", np.asarray(poses, dtype=np.float64))
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"poses must have shape (T, 3), got {q.shape}")
    c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
    x = q[:, :1] + c * e[None, :, 0] - s * e[None, :, 1]
    y = q[:, 1:2] + s * e[None, :, 0] + c * e[None, :, 1]
    return np.stack([x, y], axis=-1)


def rectangle_footprint(length: float, width: float) -> np.ndarray:
    """A rectangular ego footprint (4, 2) [m] centred on its reference point, body frame,
    counter-clockwise from the front-right corner (:func:`box_corners`)."""
    return box_corners(0.0, 0.0, 0.0, float(length), float(width))


def check_trajectory(ego, boxes: UncertainBoxes, times, p: float = 0.95,
                     method: str = "joint", *, poses=None, process_noise: float = 0.0,
                     swept: bool = False, risk: bool = True, **options) -> TrajectoryCheck:
    """Check an ego trajectory against uncertain objects moving at constant velocity.

    Parameters
    ----------
    ego : (T, M, 2) ego footprints at ``times`` [m], or one footprint (M, 2) in the
        ego's body frame moved along ``poses``.
    boxes : UncertainBoxes at time 0 with ``velocity`` (N, 2) [m/s]; their position
        covariance and ``velocity_cov`` (zero when absent, uncorrelated with the
        position) make the tracker state covariance that :func:`predict` propagates.
    times : (T,) times from now [s], >= 0.
    p : hull level; method : a hull method (``joint``, ``paper``, ``sampled``,
        ``median``, ``calibrated``); options : the method's options (e.g.
        ``calibrator=`` for ``calibrated``).
    poses : (T, 3) ego poses ``[x, y, yaw]`` [m, m, rad] when ``ego`` is one footprint.
    process_noise : white-noise acceleration density [m^2/s^3] of the prediction.
    swept : check the hull of the footprints at t and t + 1 at step t
        (:meth:`CollisionChecker.query_trajectories`), so a fast ego cannot pass
        through a hull between samples.
    risk : compute the plan's ``risk_bound`` (swept as ``swept``).

    Returns
    -------
    TrajectoryCheck. A step without collision means: each object's footprint lies in
    its hull with probability >= p (for the methods with coverage), so P(collision at
    that step with that object) <= 1 - p; ``risk`` bounds all steps and objects at once.

    Examples
    --------
    >>> cars = UncertainBoxes.from_poses([30.0], [0.0], [0.0], 4.5, 1.9, std_x=0.5,
    ...                                  std_y=0.2, velocity=[[10.0, 0.0]])
    >>> t = np.arange(6) * 0.5
    >>> poses = np.column_stack([20.0 * t, np.zeros(6), np.zeros(6)])
    >>> r = check_trajectory(rectangle_footprint(4.5, 1.9), cars, t, poses=poses)
    >>> r.collides.tolist(), r.first_collision  # bumpers 0.5 m apart at t = 2.5 s
    ([False, False, False, False, False, True], 5)
    """
    if not isinstance(boxes, UncertainBoxes):
        raise ValueError(f"boxes must be UncertainBoxes, got {type(boxes).__name__}")
    t = check_finite("times", np.asarray(times, dtype=np.float64))
    if t.ndim != 1 or t.size == 0 or (t < 0).any():
        raise ValueError(f"times must be a non-empty (T,) array of times >= 0, got {times!r}")
    fps = ego_footprints(ego, poses)
    if len(fps) != t.size:
        raise ValueError(f"ego has {len(fps)} footprints, times {t.size}")
    n = len(boxes)
    if n and boxes.velocity is None:
        raise ValueError("boxes must carry velocity (N, 2) to be predicted; give "
                         "velocity=np.zeros((N, 2)) for static objects")
    if n:
        state_cov = np.zeros((n, 4, 4))
        state_cov[:, :2, :2] = boxes.cov[:, :2, :2]
        if boxes.velocity_cov is not None:
            state_cov[:, 2:, 2:] = boxes.velocity_cov
        preds = [predict(boxes, state_cov, float(dt), process_noise, velocity=boxes.velocity)
                 for dt in t]
    else:
        preds = [boxes for _ in t]
    hulls: list[Hulls] = [confidence_hulls(b, p, method, **options) for b in preds]
    if n:
        res = CollisionChecker(hulls).query_trajectories(fps[None], swept=swept)
        by_step = res.by_step[0]
    else:
        by_step = np.zeros(t.size, dtype=bool)
    first = int(np.argmax(by_step)) if by_step.any() else -1
    bound = float("nan")
    if risk:
        bound = float(risk_bound(fps, hulls, swept=swept)) if n else 0.0
    return TrajectoryCheck(by_step, first, bound, hulls, preds)

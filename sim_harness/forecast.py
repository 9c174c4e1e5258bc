"""Tracks predicted over the planning horizon as uncertain boxes.

Each track's box now (filter position and velocity, last detection's shape) is
propagated with :func:`uncertain_objects.predict` from the track's full
[x, y, vx, vy] covariance to every collision-check time of the planner, in one of two
ways (docs/design.md, "forecast fit"):

- the tracker's own model: white-noise acceleration of spectral density
  ``process_noise`` on both axes (:func:`uncertain_objects.prediction.transition`);
- a forecast fitted to the traffic (:class:`sim_harness.forecast_fit.ForecastFit`):
  the track's estimation uncertainty propagated at constant velocity (no process noise),
  plus the fit's forecast-error covariance at each time, longitudinal and lateral
  apart, the lateral one with the lane-change mode (:func:`~sim_harness.forecast_fit.
  predicted_covariance`). The two parts are independent: one is the filter's error
  about the vehicle's state now, the other how the vehicle's motion departs from
  constant velocity afterwards.
"""

from __future__ import annotations

import numpy as np

from sim_harness.forecast_model import ForecastFit, predicted_covariance
from sim_harness.tracker import Tracks
from uncertain_objects import UncertainBoxes
from uncertain_objects.prediction import predict_arrays, predict_over, time_invariant_parts

#: Deceleration beyond which a braking-aware forecast extrapolates it [m/s^2]: well
#: above the acceleration estimate's noise on steady traffic, well below hard braking.
BRAKING_THRESHOLD = 2.0


def braking_displacement(v: np.ndarray, a: np.ndarray, t: float) -> np.ndarray:
    """Along-road travel [m] in ``t`` [s] of vehicles at speed v [m/s]: at constant
    deceleration a [m/s^2] down to standstill where ``a < -BRAKING_THRESHOLD`` and the
    vehicle moves forward, at constant velocity elsewhere.

    >>> braking_displacement(np.array([20.0, 20.0, 20.0]), np.array([-8.0, -1.0, -8.0]), 1.0)
    array([16., 20., 16.])
    >>> float(braking_displacement(np.array([10.0]), np.array([-5.0]), 4.0)[0])  # stops at 2 s
    10.0
    """
    v = np.asarray(v, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    brake = (a < -BRAKING_THRESHOLD) & (v > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(brake, stopping_travel(v, np.where(brake, -a, 1.0), t), v * t)


def stopping_travel(v: np.ndarray, decel, t: float) -> np.ndarray:
    """Distance [m] covered in ``t`` [s] from speeds v [m/s] braking at ``decel``
    [m/s^2] (> 0; one or per speed) down to standstill.

    >>> stopping_travel(np.array([20.0, 4.0]), 8.0, 1.0).tolist()
    [16.0, 1.0]
    """
    te = np.minimum(t, v / decel)
    return v * te - 0.5 * decel * te * te


def predict_tracks(tracks: Tracks, times: np.ndarray, process_noise,
                   origin=(0.0, 0.0), forecast: ForecastFit | None = None,
                   braking: bool = False, model: str = "mixture",
                   lanes_y: np.ndarray | None = None) -> list[UncertainBoxes]:
    """Each track's box at ``times`` [s] from now: a list over the times of
    UncertainBoxes (road frame, ``ids`` the track ids, ``origin`` the sensor's position).

    Parameters
    ----------
    tracks : the tracker's table. times : (J,) prediction times [s] (>= 0).
    process_noise : spectral density of the white-noise acceleration [m^2/s^3], one
        or (along, across) the road (not used with ``forecast``).
    forecast : a fitted forecast (None: the tracker's white-noise model).
    braking : extrapolate the tracks' braking (``Tracks.accel``) in the mean along the
        road (:func:`braking_displacement`); the covariance is unchanged.
    model : the fitted forecast's error model (:data:`sim_harness.forecast_model.
        MODELS`, :func:`~sim_harness.forecast_model.predicted_covariance`).
    lanes_y : lane centres (L,) [m]: the lateral mean stops at the lane centre a track
        moves towards (:func:`lane_bound`; the covariance is unchanged); None: constant
        lateral velocity.
    """
    boxes = tracks.boxes(origin=origin)
    times = np.asarray(times, dtype=np.float64)
    if len(boxes) == 0:
        return [boxes for _ in times]
    if forecast is None:
        out = predict_over(boxes, tracks.P, [float(t) for t in times], process_noise)
        if braking:
            out = [_braking(b, tracks, float(t)) for b, t in zip(out, times)]
        return out if lanes_y is None else _in_lanes(out, tracks, lanes_y)
    extra = predicted_covariance(forecast, times, model)  # (T, 2, 2), road frame
    vel = np.asarray(tracks.x[:, 2:4], dtype=np.float64)
    P = np.asarray(tracks.P, dtype=np.float64)
    out = []
    fixed = time_invariant_parts(boxes.cov, P)
    for t, add in zip(times, extra):
        # predict's arrays, the fit's covariance added, then one validated box batch
        mean, cov, P_t = predict_arrays(boxes.mean, boxes.cov, P, vel, float(t), 0.0, fixed)
        cov[:, :2, :2] += add
        if braking:
            mean[:, 0] += braking_displacement(vel[:, 0], tracks.accel, float(t)) \
                - vel[:, 0] * float(t)
        out.append(boxes.replace_arrays(mean=mean, cov=cov, var_epistemic=None,
                                        var_aleatoric=None, velocity=vel,
                                        velocity_cov=P_t[:, 2:, 2:]))
    return out if lanes_y is None else _in_lanes(out, tracks, lanes_y)


#: Lateral offset from a lane centre [m] within which a track counts as on it: it then
#: moves towards the next centre in the direction of its lateral velocity.
ON_CENTRE = 0.2


def lane_bound(y: np.ndarray, vy: np.ndarray, lanes_y: np.ndarray) -> np.ndarray:
    """The lateral position [m] each track's forecast stops at: the first lane centre
    beyond its position ``y`` (more than :data:`ON_CENTRE` away) in the direction of its
    lateral velocity ``vy``, or the outermost centre when there is none (nobody leaves
    the road); its own position when ``vy`` is 0.

    >>> lane_bound(np.array([-6.1, -6.1, -7.9, 0.1]), np.array([-1.0, 1.0, -0.3, 0.0]),
    ...            np.array([0.0, -4.0, -8.0])).tolist()
    [-8.0, -4.0, -8.0, 0.1]
    """
    c = np.sort(np.asarray(lanes_y, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64)[:, None]
    up = np.where(c[None, :] > y + ON_CENTRE, c[None, :], np.inf).min(axis=1)
    down = np.where(c[None, :] < y - ON_CENTRE, c[None, :], -np.inf).max(axis=1)
    up = np.where(np.isfinite(up), up, c[-1])
    down = np.where(np.isfinite(down), down, c[0])
    return np.where(vy > 0, up, np.where(vy < 0, down, y[:, 0]))


def _in_lanes(out: list[UncertainBoxes], tracks: Tracks, lanes_y) -> list[UncertainBoxes]:
    """Predicted boxes whose lateral mean goes no further than :func:`lane_bound`."""
    y0, vy = tracks.x[:, 1], tracks.x[:, 3]
    room = lane_bound(y0, vy, lanes_y) - y0  # how far across it may still move
    res = []
    for box in out:
        mean = box.mean.copy()
        d = mean[:, 1] - y0
        d = np.where(vy > 0, np.minimum(d, np.maximum(room, 0.0)),
                     np.where(vy < 0, np.maximum(d, np.minimum(room, 0.0)), d))
        mean[:, 1] = y0 + d
        res.append(box.replace_arrays(mean=mean))
    return res


def _braking(b: UncertainBoxes, tracks: Tracks, t: float) -> UncertainBoxes:
    """The box b predicted t [s] at constant velocity, its along-road mean moved to the
    braking extrapolation."""
    v = tracks.x[:, 2]
    mean = b.mean.copy()
    mean[:, 0] += braking_displacement(v, tracks.accel, t) - v * t
    return b.replace_arrays(mean=mean)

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
from uncertain_objects import UncertainBoxes, predict


def predict_tracks(tracks: Tracks, times: np.ndarray, process_noise,
                   origin=(0.0, 0.0), forecast: ForecastFit | None = None
                   ) -> list[UncertainBoxes]:
    """Each track's box at ``times`` [s] from now: a list over the times of
    UncertainBoxes (road frame, ``ids`` the track ids, ``origin`` the sensor's position).

    Parameters
    ----------
    tracks : the tracker's table. times : (J,) prediction times [s] (>= 0).
    process_noise : spectral density of the white-noise acceleration [m^2/s^3], one
        or (along, across) the road (not used with ``forecast``).
    forecast : a fitted forecast (None: the tracker's white-noise model).
    """
    boxes = tracks.boxes(origin=origin)
    times = np.asarray(times, dtype=np.float64)
    if len(boxes) == 0:
        return [boxes for _ in times]
    if forecast is None:
        return [predict(boxes, tracks.P, float(t), process_noise) for t in times]
    extra = predicted_covariance(forecast, times)  # (T, 2, 2), road frame
    out = []
    for t, add in zip(times, extra):
        b = predict(boxes, tracks.P, float(t), 0.0)
        cov = b.cov.copy()
        cov[:, :2, :2] += add
        out.append(b.replace_arrays(cov=cov))
    return out

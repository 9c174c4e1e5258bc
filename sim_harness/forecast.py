"""Tracks predicted over the planning horizon as uncertain boxes.

Each track's box now (filter position and velocity, last detection's shape) is
propagated with :func:`uncertain_objects.predict` from the track's full
[x, y, vx, vy] covariance under the tracker's white-noise acceleration, to every
collision-check time of the planner (the tracker's own model,
:func:`uncertain_objects.prediction.transition`).
"""

from __future__ import annotations

import numpy as np

from sim_harness.tracker import Tracks
from uncertain_objects import UncertainBoxes, predict


def predict_tracks(tracks: Tracks, times: np.ndarray, process_noise: float,
                   origin=(0.0, 0.0)) -> list[UncertainBoxes]:
    """Each track's box at ``times`` [s] from now: a list over the times of
    UncertainBoxes (road frame, ``ids`` the track ids, ``origin`` the sensor's position).

    Parameters
    ----------
    tracks : the tracker's table. times : (J,) prediction times [s] (>= 0).
    process_noise : spectral density of the white-noise acceleration [m^2/s^3].
    """
    boxes = tracks.boxes(origin=origin)
    times = np.asarray(times, dtype=np.float64)
    if len(boxes) == 0:
        return [boxes for _ in times]
    return [predict(boxes, tracks.P, float(t), process_noise) for t in times]

"""Tracks predicted over the planning horizon as uncertain boxes.

Each track's box now (filter position, last detection's shape) is propagated with
:func:`uncertain_objects.predict` from the track's full [x, y, vx, vy] covariance
under the tracker's white-noise acceleration, to every collision-check time of the
planner. :func:`predict_states` is the tracker's own constant-velocity algebra for the
same quantity; a test holds the two to agreement.
"""

from __future__ import annotations

import numpy as np

from sim_harness.tracker import Tracks, cv_matrices


def predict_states(tracks: Tracks, times: np.ndarray, process_noise: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Box means (J, T, 6) and covariances (J, T, 6, 6) at ``times`` [s] from now.

    Position mean and covariance follow the CV model; the shape block is held.
    """
    mean0, cov0 = tracks.box_params()
    n, times = len(tracks), np.asarray(times, dtype=np.float64)
    mean = np.broadcast_to(mean0, (times.size, n, 6)).copy()
    cov = np.broadcast_to(cov0, (times.size, n, 6, 6)).copy()
    for j, t in enumerate(times):
        F, Q = cv_matrices(float(t), process_noise)
        mean[j, :, :2] = (tracks.x @ F.T)[:, :2]
        cov[j, :, :2, :2] = (F @ tracks.P @ F.T + Q)[:, :2, :2]
    return mean, cov


def predict_tracks(tracks: Tracks, times: np.ndarray, process_noise: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Box means (J, T, 6) and covariances (J, T, 6, 6) via :func:`uncertain_objects.predict`.

    Parameters
    ----------
    tracks : the tracker's table. times : (J,) prediction times [s] (>= 0).
    process_noise : spectral density of the white-noise acceleration [m^2/s^3].
    """
    from uncertain_objects import UncertainBoxes, predict

    mean0, cov0 = tracks.box_params()
    times = np.asarray(times, dtype=np.float64)
    n = len(tracks)
    mean = np.empty((times.size, n, 6))
    cov = np.empty((times.size, n, 6, 6))
    if n == 0:
        return mean, cov
    boxes = UncertainBoxes(mean0, cov=cov0)
    for j, t in enumerate(times):
        out = predict(boxes, tracks.P, float(t), process_noise, velocity=tracks.x[:, 2:])
        mean[j], cov[j] = out.mean, out.cov
    return mean, cov

"""Sampling footprints from an uncertain object's distribution.

The parameter vector ``[x, y, log l, log w, sin 2phi, cos 2phi]`` is drawn from its
Gaussian; the footprint is the rectangle with ``l = exp(log l)``, ``w = exp(log w)`` and
``phi = atan2(sin 2phi, cos 2phi) / 2`` (the drawn (sin, cos) pair need not lie on the
unit circle; only its angle matters).
"""

from __future__ import annotations

import numpy as np

from uncertain_objects._validate import as_rng
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, as_batch, box_corners


def psd_factor(cov: np.ndarray) -> np.ndarray:
    """A factor L with ``L L^T = cov`` for PSD covariances (..., d, d), via ``eigh``.

    Negative eigenvalues (round-off, accepted at construction) are clipped to zero, so
    singular and zero covariances are fine (a Cholesky factor would fail there).
    """
    w, v = np.linalg.eigh(cov)
    return v * np.sqrt(np.clip(w, 0.0, None))[..., None, :]


def sample_parameters(mean: np.ndarray, cov: np.ndarray, n: int, rng=None) -> np.ndarray:
    """Draw ``n`` parameter vectors per object: (N, 6) means, (N, 6, 6) covs -> (N, n, 6)."""
    rng = as_rng(rng)
    L = psd_factor(cov)
    z = rng.standard_normal((mean.shape[0], n, mean.shape[1]))
    return mean[:, None, :] + z @ np.swapaxes(L, -1, -2)


def parameters_to_corners(y: np.ndarray) -> np.ndarray:
    """Footprint corners (..., 4, 2) [m] of parameter vectors (..., 6)."""
    return box_corners(y[..., 0], y[..., 1], 0.5 * np.arctan2(y[..., 4], y[..., 5]),
                       np.exp(y[..., 2]), np.exp(y[..., 3]))


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative int, got {n!r}")
    return int(n)


def sample_footprints(box: UncertainBox | UncertainBoxes, n: int, rng=None) -> np.ndarray:
    """Footprints drawn from the object's distribution.

    Parameters
    ----------
    box : UncertainBox, or UncertainBoxes for a batch.
    n : int, samples per object.
    rng : numpy Generator, int seed or None.

    Returns
    -------
    ndarray (n, 4, 2) for one box, (N, n, 4, 2) for a batch: corners [m], sensor frame,
    counter-clockwise.

    Examples
    --------
    >>> b = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[0.1, 0.1, 0, 0, 0, 0])
    >>> sample_footprints(b, 5, rng=0).shape
    (5, 4, 2)
    """
    n = _check_n(n)
    bs, single = as_batch(box, "box")
    corners = parameters_to_corners(sample_parameters(bs.mean, bs.cov, n, rng))
    return corners[0] if single else corners

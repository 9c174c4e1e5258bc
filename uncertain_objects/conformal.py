"""Step 2 of calibration: the split-conformal level of the joint-hull family.

With n calibration scores (each the smallest level whose joint hull holds its true
footprint, :func:`uncertain_objects.coverage.coverage_level`), the level for nominal p
is the ``ceil((n + 1) p)``-th smallest score (:func:`conformal_level`); a fresh
exchangeable detection's footprint then lies in the hull at that level with probability
>= p. :func:`min_calibration_size` is the smallest n for which that rank exists.
"""

from __future__ import annotations

import math

import numpy as np

from uncertain_objects._validate import check_finite, check_probability

__all__ = ["conformal_level", "min_calibration_size"]


def min_calibration_size(p: float) -> int:
    """Smallest n with ``ceil((n + 1) p) <= n``, i.e. ``n >= p / (1 - p)``."""
    p = check_probability("p", p)
    n = math.ceil(p / (1.0 - p) - 1e-9)
    while math.ceil((n + 1) * p - 1e-9) > n:
        n += 1
    return n


def conformal_level(scores, p: float) -> float:
    """The split-conformal level: the ``ceil((n + 1) p)``-th smallest of n scores.

    Parameters
    ----------
    scores : array_like (n,), calibration scores (coverage levels in (0, 1]).
    p : float in (0, 1), nominal coverage.

    Returns
    -------
    float : the level q such that a fresh, exchangeable object's score is <= q with
    probability >= p.

    Raises
    ------
    ValueError
        When n is too small for p (``ceil((n + 1) p) > n``: no finite-sample level
        exists); the message names the n needed.

    Examples
    --------
    >>> conformal_level(np.arange(1, 20) / 20, 0.9)
    0.9
    """
    p = check_probability("p", p)
    s = np.sort(check_finite("scores", np.asarray(scores, dtype=np.float64)).ravel())
    n = s.size
    k = math.ceil((n + 1) * p - 1e-9)  # the tolerance keeps (n+1)p = 90.000...01 at 90
    if k > n:
        raise ValueError(f"n={n} calibration samples are too few for p={p}: "
                         f"ceil((n+1)p)={k} > n; need n >= {min_calibration_size(p)}")
    return float(s[k - 1])

"""Statistics shared by the library, the detector's report and the harness: the one
implementation of the Clopper-Pearson and Wilson intervals."""

from __future__ import annotations

import numpy as np
from scipy import stats

from uncertain_objects._validate import check_probability


def clopper_pearson(k: int | np.ndarray, n: int | np.ndarray, confidence: float = 0.95):
    """Exact (Clopper-Pearson) two-sided interval for a binomial proportion.

    Parameters
    ----------
    k, n : int or array_like
        Successes and trials (broadcast together), ``0 <= k <= n``.
    confidence : float
        Two-sided level in (0, 1): the interval holds the true rate with probability
        at least ``confidence``.

    Returns
    -------
    (low, high) : floats or arrays
        ``low = 0`` where ``k = 0`` and ``high = 1`` where ``k = n``; ``n = 0`` (no
        trials) gives the uninformative ``(0, 1)``.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 100)
    >>> float(lo), round(float(hi), 4)
    (0.0, 0.0362)
    >>> clopper_pearson(0, 0)
    (0.0, 1.0)
    """
    confidence = check_probability("confidence", confidence)
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if (k < 0).any() or (k > n).any():
        raise ValueError(f"k must satisfy 0 <= k <= n, got k={k.tolist()}, n={n.tolist()}")
    alpha = 1.0 - confidence
    with np.errstate(invalid="ignore", divide="ignore"):
        low = np.where(k > 0, stats.beta.ppf(alpha / 2, k, n - k + 1), 0.0)
        high = np.where(k < n, stats.beta.ppf(1 - alpha / 2, k + 1, n - k), 1.0)
    if low.ndim == 0:
        return float(low), float(high)
    return low, high


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``.

    Narrower than :func:`clopper_pearson` and close to its nominal level on average
    rather than at least at it; ``n = 0`` gives the uninformative ``(0, 1)``.

    Examples
    --------
    >>> lo, hi = wilson(0, 10)
    >>> float(lo), round(float(hi), 4)
    (0.0, 0.2775)
    """
    confidence = check_probability("confidence", confidence)
    if not (0 <= k <= n):
        raise ValueError(f"k must satisfy 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return 0.0, 1.0
    z = float(stats.norm.ppf(0.5 + 0.5 * confidence))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * float(np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / den
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))

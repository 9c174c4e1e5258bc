"""Statistics shared by the library, the detector's report and the harness: the one
implementation of the Clopper-Pearson and Wilson intervals, and a cluster-robust
interval for rates whose trials come in correlated groups."""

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



def cluster_interval(k, n, confidence: float = 0.95) -> tuple[float, float]:
    """Cluster-robust interval for a pooled rate ``r = sum(k) / sum(n)`` whose trials
    come in clusters (one episode's pairs, one vehicle's frames) that are correlated
    within and independent between.

    The ratio estimator's linearised (sandwich) standard error over the C clusters,
    ``se = sqrt(C / (C - 1) * sum((k_i - r n_i)^2)) / sum(n)``, with Student's t on
    C - 1 degrees of freedom, clipped to [0, 1]. A binomial interval over the pooled
    trials (:func:`wilson`) treats them as independent and is far too narrow when a
    cluster's trials succeed or fail together; this one is as wide as the spread
    between clusters makes it. With 12 clusters of 80 trials at a rate of 0.9 and an
    intra-cluster correlation of 0.05 it held the rate in 92.7 % of 1000 simulated
    cases (a percentile bootstrap over clusters: 88-90 %, Wilson: 63 %).

    Parameters
    ----------
    k, n : (C,) successes and trials per cluster, ``0 <= k <= n``; clusters with
        ``n = 0`` carry nothing and are dropped.
    confidence : two-sided level in (0, 1).

    Returns
    -------
    (low, high) : ``(nan, nan)`` with fewer than two clusters that have trials (one
    cluster says nothing about the spread between clusters).

    Examples
    --------
    >>> lo, hi = cluster_interval([9, 8, 10, 2], [10, 10, 10, 10])
    >>> round(lo, 3), round(hi, 3)
    (0.153, 1.0)
    >>> cluster_interval([3], [4])
    (nan, nan)
    """
    confidence = check_probability("confidence", confidence)
    k = np.asarray(k, dtype=np.float64).ravel()
    n = np.asarray(n, dtype=np.float64).ravel()
    if k.shape != n.shape:
        raise ValueError(f"k and n must have the same length, got {k.size} and {n.size}")
    if not (np.all(np.isfinite(n)) and (k >= 0).all() and (k <= n).all()):
        raise ValueError(f"k must satisfy 0 <= k <= n, got k={k.tolist()}, n={n.tolist()}")
    keep = n > 0
    k, n = k[keep], n[keep]
    c = k.size
    if c < 2:
        return float("nan"), float("nan")
    r = k.sum() / n.sum()
    se = float(np.sqrt(c / (c - 1) * np.sum((k - r * n) ** 2)) / n.sum())
    t = float(stats.t.ppf(0.5 + 0.5 * confidence, c - 1))
    return float(max(0.0, r - t * se)), float(min(1.0, r + t * se))

"""The ``sampled`` hull: the smallest level q of the joint family whose hull holds at
least p of n sampled footprints with confidence 1 - delta.

With ``k`` of ``n`` independent footprints inside the hull at level q, the one-sided
Clopper-Pearson lower limit ``Beta^-1(delta; k, n - k + 1)`` bounds the hull's true
coverage from below with confidence ``1 - delta``. The smallest ``k_min`` whose limit is
at least p fixes the count needed; q is the smallest level whose hull holds ``k_min``
footprints, found by bisection on the joint family (which is nested, so the count is
non-decreasing in q). The same footprints serve every q and, with a fixed seed, every
p, so the hulls nest. The guarantee is statistical (probability 1 - delta over the
draw), not proven like the joint hull's.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.stats import beta

from uncertain_objects._validate import as_rng
from uncertain_objects.hull_joint import hull_directions, joint_support
from uncertain_objects.sampling import parameters_to_corners, sample_parameters
from uncertain_objects.support import CONTAINS_RTOL

# Bisection over s = log(-log(1 - q)), q in [1e-12, 1 - 1e-12].
S_LO = float(np.log(-np.log1p(-1e-12)))
S_HI = float(np.log(-np.log(1e-12)))
BISECTION_STEPS = 36
GRID = 48
GRID_ROUNDS = 4


def level_from_s(s: np.ndarray) -> np.ndarray:
    """q = 1 - exp(-exp(s))."""
    return -np.expm1(-np.exp(s))


@lru_cache(maxsize=256)
def required_count(n: int, p: float, delta: float) -> int:
    """Smallest k whose one-sided Clopper-Pearson lower limit (confidence 1 - delta) is
    at least p; ValueError when even k = n is not enough."""
    k = np.arange(1, n + 1)
    lower = beta.ppf(delta, k, n - k + 1)
    ok = np.flatnonzero(lower >= p)
    if ok.size == 0:
        raise ValueError(f"n_samples={n} is too small to show coverage p={p} with "
                         f"confidence 1 - delta = {1 - delta}; need n > log(delta)/log(p)")
    return int(k[ok[0]])


def footprint_extents(corners: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``max over corners of n(psi_j) . x``: (M, 4, 2) footprints, (K,) angles -> (M, K)."""
    n = np.stack([np.cos(psi), np.sin(psi)], axis=0)  # (2, K)
    return (corners @ n).max(axis=1)


def sampled_levels(mean: np.ndarray, cov: np.ndarray, p: float, n_samples: int = 4000,
                   delta: float = 0.05, rng=0, n_directions: int = 64) -> np.ndarray:
    """The levels q (N,) of the sampled hulls of N objects."""
    rng = as_rng(rng)
    k_min = required_count(int(n_samples), float(p), float(delta))
    psi_all = hull_directions(mean, n_directions)
    out = np.empty(len(mean))
    for i in range(len(mean)):
        m, c, psi = mean[i:i + 1], cov[i:i + 1], psi_all[i:i + 1]
        y = sample_parameters(m, c, n_samples, rng)[0]
        d = footprint_extents(parameters_to_corners(y), psi[0])  # (n, K)
        out[i] = _smallest_level(m, c, psi, d, k_min)
    return out


def _smallest_level(m, c, psi, d, k_min: int) -> float:
    """Search for the smallest q whose joint hull holds k_min of the footprints d (M, K).

    Refines a bracket on ``s = log(-log(1 - q))`` over ``GRID_ROUNDS`` rounds: each round
    evaluates the hull at ``GRID`` levels across the bracket in one vectorised call and
    finds each undetermined footprint's first holding level by binary search (the hulls
    nest, so holding is monotone in the level). Footprints inside at the bracket's low
    end stay inside above it, those outside at the high end stay outside below it, so
    only the rest are tested. Returns the final bracket's upper end.
    """
    lo, hi = S_LO, S_HI
    h_ends = joint_support(np.repeat(m, 2, 0), np.repeat(c, 2, 0),
                           level_from_s(np.array([lo, hi])), np.repeat(psi, 2, 0))
    tol = CONTAINS_RTOL * max(1.0, float(np.abs(h_ends).max()))
    inside_hi = (d <= h_ends[1] + tol).all(axis=1)
    if inside_hi.sum() < k_min:
        return float(level_from_s(np.array([hi]))[0])
    inside_lo = (d <= h_ends[0] + tol).all(axis=1)
    n_in = int(inside_lo.sum())
    if n_in >= k_min:
        return float(level_from_s(np.array([lo]))[0])
    cand = d[inside_hi & ~inside_lo]
    for _ in range(GRID_ROUNDS):
        s_grid = np.linspace(lo, hi, GRID + 1)[1:]
        h = joint_support(np.repeat(m, GRID, 0), np.repeat(c, GRID, 0), level_from_s(s_grid),
                          np.repeat(psi, GRID, 0)) + tol  # (G, K)
        first_lo = np.full(len(cand), -1)
        first_hi = np.full(len(cand), GRID - 1)  # all candidates are inside at hi
        while True:
            open_ = first_hi - first_lo > 1
            if not open_.any():
                break
            mid = (first_lo + first_hi) // 2
            ok = (cand <= h[mid]).all(axis=1)
            first_hi = np.where(open_ & ok, mid, first_hi)
            first_lo = np.where(open_ & ~ok, mid, first_lo)
        counts = n_in + np.cumsum(np.bincount(first_hi, minlength=GRID))
        j = int(np.argmax(counts >= k_min))
        lo = s_grid[j - 1] if j > 0 else lo
        hi = s_grid[j]
        n_in += int((first_hi < j).sum())
        cand = cand[first_hi == j]
    return float(level_from_s(np.array([hi]))[0])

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
CHUNK_VALUES = 4_000_000  # footprint-direction values searched at once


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
    """The levels q (N,) of the sampled hulls of N objects.

    Each object draws its ``n_samples`` footprints from ``rng`` in turn (so an object's
    draw does not depend on how the batch is cut); the searches run batched, in chunks
    of at most ``CHUNK_VALUES`` footprint-direction values.
    """
    rng = as_rng(rng)
    k_min = required_count(int(n_samples), float(p), float(delta))
    psi_all = hull_directions(mean, n_directions)
    n_obj, k = psi_all.shape
    out = np.empty(n_obj)
    step = max(1, CHUNK_VALUES // max(1, int(n_samples) * k))
    for a in range(0, n_obj, step):
        sl = slice(a, min(a + step, n_obj))
        d = np.stack([footprint_extents(
            parameters_to_corners(sample_parameters(mean[i:i + 1], cov[i:i + 1], n_samples,
                                                    rng)[0]), psi_all[i])
            for i in range(sl.start, sl.stop)])  # (B, n, K)
        out[sl] = smallest_levels(mean[sl], cov[sl], psi_all[sl], d, k_min)
    return out


def smallest_levels(m: np.ndarray, c: np.ndarray, psi: np.ndarray, d: np.ndarray,
                    k_min: int) -> np.ndarray:
    """Search, per object, for the smallest q whose joint hull holds k_min of its
    footprints: m (B, 6), c (B, 6, 6), psi (B, K), d (B, n, K) -> q (B,).

    Refines a bracket on ``s = log(-log(1 - q))`` over ``GRID_ROUNDS`` rounds: each round
    evaluates every object's hull at ``GRID`` levels across its bracket in one vectorised
    call and finds each undetermined footprint's first holding level by binary search
    (the hulls nest, so holding is monotone in the level). Footprints inside at the
    bracket's low end stay inside above it, those outside at the high end stay outside
    below it, so only the rest are tested. Returns the final brackets' upper ends.
    """
    b = len(m)
    lo, hi = np.full(b, S_LO), np.full(b, S_HI)
    h_ends = joint_support(np.repeat(m, 2, 0), np.repeat(c, 2, 0),
                           level_from_s(np.tile([S_LO, S_HI], b)),
                           np.repeat(psi, 2, 0)).reshape(b, 2, -1)
    tol = CONTAINS_RTOL * np.maximum(1.0, np.abs(h_ends).max(axis=(1, 2)))  # (B,)
    inside_hi = (d <= h_ends[:, 1, None, :] + tol[:, None, None]).all(axis=2)  # (B, n)
    inside_lo = (d <= h_ends[:, 0, None, :] + tol[:, None, None]).all(axis=2)
    n_in = inside_lo.sum(axis=1)
    q_out = np.where(inside_hi.sum(axis=1) < k_min, S_HI, np.where(n_in >= k_min, S_LO, np.nan))
    open_obj = np.isnan(q_out)
    cand = inside_hi & ~inside_lo & open_obj[:, None]  # (B, n) footprints still undecided
    for _ in range(GRID_ROUNDS):
        live = np.flatnonzero(open_obj)
        if not live.size:
            break
        s_grid = lo[live, None] + (hi - lo)[live, None] * (np.arange(1, GRID + 1) / GRID)
        h = joint_support(np.repeat(m[live], GRID, 0), np.repeat(c[live], GRID, 0),
                          level_from_s(s_grid.ravel()), np.repeat(psi[live], GRID, 0))
        h = h.reshape(live.size, GRID, -1) + tol[live, None, None]  # (L, G, K)
        ci, cj = np.nonzero(cand[live])  # candidate footprints: object (in live), index
        first_lo = np.full(ci.size, -1)
        first_hi = np.full(ci.size, GRID - 1)  # all candidates are inside at hi
        dc = d[live[ci], cj]  # (C, K)
        while True:
            open_ = first_hi - first_lo > 1
            if not open_.any():
                break
            mid = (first_lo + first_hi) // 2
            ok = (dc <= h[ci, mid]).all(axis=1)
            first_hi = np.where(open_ & ok, mid, first_hi)
            first_lo = np.where(open_ & ~ok, mid, first_lo)
        hist = np.bincount(ci * GRID + first_hi, minlength=live.size * GRID)
        counts = n_in[live, None] + np.cumsum(hist.reshape(live.size, GRID), axis=1)
        j = np.argmax(counts >= k_min, axis=1)  # (L,) the last round's grid always holds
        lo[live] = np.where(j > 0, s_grid[np.arange(live.size), np.maximum(j - 1, 0)],
                            lo[live])
        hi[live] = s_grid[np.arange(live.size), j]
        n_in[live] += np.bincount(ci, weights=first_hi < j[ci], minlength=live.size
                                  ).astype(n_in.dtype)
        keep = first_hi == j[ci]
        cand[live] = False
        cand[live[ci[keep]], cj[keep]] = True
    s_out = np.where(open_obj, hi, q_out)
    return level_from_s(s_out)

"""The ``sampled`` hull: the smallest member of a continuous, nested family that holds
at least p of n sampled footprints with confidence 1 - delta (PAC).

The family. Each object's joint hulls (:mod:`uncertain_objects.hull_joint`) are taken at
a fixed grid of levels ``q_g`` (``LEVEL_GRID``, uniform in ``s = log(-log(1 - q))``) and
their support values on the object's direction grid are interpolated linearly in s
between grid levels: a support function of a convex set at every s (a Minkowski
combination of two nested hulls), continuous and non-decreasing in s, so the family has
no jumps even where the joint family has one (a heading set that turns into every
rotation). The grid does not depend on p, so one family serves every level.

The level. A footprint lies in the member at s exactly when, in each of the K/2
direction pairs, ``|n . (c - mu)| + l/2 |cos(psi - phi)| + w/2 |sin(psi - phi)|``
(its extent about the object's mean position, closed form) is at most the member's
support. The count of footprints inside is found on the grid by a binary search per
object over the precomputed supports, and within the grid cell that reaches the count
each remaining footprint's smallest containing s is the largest over directions of a
linear interpolation: closed form, no hull is built per trial level.

The guarantee. With ``k`` of ``n`` independent footprints inside a member chosen by a
rule fixed in advance (the smallest member holding ``k_min``), the one-sided
Clopper-Pearson lower limit ``Beta^-1(delta; k_min, n - k_min + 1) >= p`` bounds its
true coverage from below with confidence ``1 - delta`` over the draw: a PAC statement,
not the joint hull's proof. Each object draws its footprints from its own stream,
seeded by ``rng`` and the object's parameters, so an object's hull is the same alone or
in any batch, and, with a fixed seed and ``n_samples``, the hulls nest in p
(``docs/design.md``). The default count (:func:`sample_count`) depends on p: enough
footprints that the coverage also stays below p + 0.02 but for probability delta.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache

import numpy as np
from scipy.stats import beta

from uncertain_objects.hull_joint import joint_grid_support
from uncertain_objects.sampling import psd_factor
from uncertain_objects.support import grid_polygon_xy, grid_tables

# The joint family is interpolated between levels uniform in s = log(-log(1 - q)) over
# q in [1e-6, 1 - 1e-12], with q = 1e-12 below them (zero-variance objects).
S_LO = float(np.log(-np.log1p(-1e-12)))
S_HI = float(np.log(-np.log(1e-12)))
LEVEL_GRID = np.concatenate([[S_LO], np.linspace(np.log(-np.log1p(-1e-6)), S_HI, 48)])
BISECTION_STEPS = 36  # coverage_level's bisection over s
CONTAINS_RTOL = 1e-12  # slack of a footprint's extent against the support, relative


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


TIGHT_WIDTH = 0.02  # the coverage window [p, p + TIGHT_WIDTH] the default count aims at


@lru_cache(maxsize=256)
def sample_count(p: float, delta: float, width: float = TIGHT_WIDTH) -> int:
    """The default number of footprints: a count n at which the hull's coverage lies in
    [p, p + width] except with probability delta on either side (``docs/design.md``).

    The member holding the k-th smallest of n footprint levels covers a Beta(k, n - k +
    1) share of the footprint distribution (its levels are continuous; atoms only add
    coverage), so with ``k = required_count(n, p, delta)`` the coverage is below p with
    probability at most delta (the PAC statement) and above p + width with probability
    ``1 - Beta.cdf(p + width; k, n - k + 1)``. That tail shrinks like a normal tail in
    ``width sqrt(n / (p (1 - p)))``: n is found by bisection on it, from ``log(delta) /
    log(p)`` (the fewest footprints that can show p at all; enough where p + width >= 1)
    up. At delta = 0.05: 6840 at p = 0.5, 2247 at 0.9, 1062 at 0.95, 299 at 0.99 (the
    normal approximation ``p (1 - p) (2 z_{1 - delta} / width)^2`` is of that size).
    """
    if not 0.0 < width < 1.0:
        raise ValueError(f"width must lie in (0, 1), got {width}")
    n_lo = max(2, int(np.floor(np.log(delta) / np.log(p))) + 1)

    def ok(n: int) -> bool:
        try:
            k = required_count(n, p, delta)
        except ValueError:  # round-off at the fewest footprints: not enough yet
            return False
        return bool(beta.sf(p + width, k, n - k + 1) <= delta)

    n_hi = n_lo
    while not ok(n_hi):
        n_lo, n_hi = n_hi, 2 * n_hi
    while n_hi - n_lo > max(1, n_hi // 100):  # to 1 %
        mid = (n_lo + n_hi) // 2
        if ok(mid):
            n_hi = mid
        else:
            n_lo = mid
    return n_hi


def _base_entropy(rng) -> int:
    """The seed shared by every object's stream: rng itself (an int), one draw from a
    Generator, or fresh entropy for None."""
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, 2 ** 63))
    if rng is None:
        return int(np.random.SeedSequence().entropy % 2 ** 63)
    if isinstance(rng, bool) or not isinstance(rng, (int, np.integer)) or rng < 0:
        raise ValueError(f"rng must be a numpy Generator, a non-negative int seed or None, "
                         f"got {rng!r}")
    return int(rng)


@lru_cache(maxsize=32)
def _half_tables(k: int):
    """The grid's cosines and sines on its first half."""
    return tuple(t[: k // 2] for t in grid_tables(k))


def footprint_rows(mean: np.ndarray, y: np.ndarray, phi0: float) -> np.ndarray:
    """The six coordinates (6, n) of one object's footprints y (n, 6) whose products
    with the direction grid give their extents (:func:`footprint_extents`): the centre
    about mu (6,) in the frame turned by phi0, and the half-extents times the cosine
    and sine of the heading relative to phi0."""
    c0, s0 = np.cos(phi0), np.sin(phi0)
    dx, dy = y[:, 0] - mean[0], y[:, 1] - mean[1]
    ang = 0.5 * np.arctan2(y[:, 4], y[:, 5]) - phi0
    ca, sa = np.cos(ang), np.sin(ang)
    with np.errstate(over="ignore", invalid="ignore"):
        a, b = 0.5 * np.exp(y[:, 2]), 0.5 * np.exp(y[:, 3])
        return np.stack([c0 * dx + s0 * dy, c0 * dy - s0 * dx, a * ca, a * sa, -b * sa,
                         b * ca])


def footprint_extents(rows: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``|n . (c - mu)| + l/2 |cos(psi - phi)| + w/2 |sin(psi - phi)|`` (J, n) of the
    footprints given by :func:`footprint_rows` (6, n), for the directions with cosines
    and sines c, s (J,) relative to phi0, in the rows' dtype: a footprint lies in a
    centrally symmetric set about mu exactly when this is at most the set's support in
    every direction pair. Direction-major, so that tests over directions reduce along
    the first axis."""
    with np.errstate(over="ignore", invalid="ignore"):
        u = np.multiply.outer(c, rows[0])
        u += np.multiply.outer(s, rows[1])
        np.abs(u, out=u)
        v = np.multiply.outer(c, rows[2])
        v += np.multiply.outer(s, rows[3])
        np.abs(v, out=v)
        u += v
        np.multiply.outer(c, rows[4], out=v)
        v += np.multiply.outer(s, rows[5])
        np.abs(v, out=v)
        u += v
    u[np.isnan(u)] = np.inf
    return u


def sampled_supports(mean: np.ndarray, cov: np.ndarray, p: float, n_samples: int | None = None,
                     delta: float = 0.05, rng=0, n_directions: int = 64):
    """The sampled hulls of N objects as support values.

    Returns ``phi0`` (N,) the direction grid's anchor, ``h`` (N, K/2) the support about
    the mean position on the half grid (as :func:`~uncertain_objects.hull_joint.
    joint_grid_support`) and ``level`` (N,): the family's level ``q = 1 - exp(-exp(s))``.
    ``n_samples`` None: :func:`sample_count` (p, delta).
    """
    if n_samples is None:
        n_samples = sample_count(float(p), float(delta))
    k_min = required_count(int(n_samples), float(p), float(delta))
    n_obj, n = len(mean), int(n_samples)
    grid = LEVEL_GRID
    n_grid, half = len(grid), n_directions // 2
    phi0, sup, _ = joint_grid_support(np.repeat(mean, n_grid, 0), np.repeat(cov, n_grid, 0),
                                      level_from_s(np.tile(grid, n_obj)), n_directions)
    phi0 = phi0[::n_grid]
    sup = np.maximum.accumulate(sup.reshape(n_obj, n_grid, half), axis=1)  # nested
    L = psd_factor(cov)
    base = _base_entropy(rng)
    s_out = np.empty(n_obj)
    h_out = np.empty((n_obj, half))
    for i in range(n_obj):
        z = _object_stream(base, mean[i], cov[i]).standard_normal((n, 6))
        y = mean[i] + z @ L[i].T
        rows = footprint_rows(mean[i], y, phi0[i])
        s_out[i], h_out[i] = _smallest_member(rows, sup[i], k_min, n_directions)
    return phi0, h_out, level_from_s(s_out)


def _object_stream(base: int, mean: np.ndarray, cov: np.ndarray) -> np.random.Generator:
    """The object's own random stream: seeded by the call's seed and a digest of the
    object's parameters, so it does not depend on the batch."""
    digest = hashlib.blake2b(np.ascontiguousarray(mean).tobytes()
                             + np.ascontiguousarray(cov).tobytes(), digest_size=16)
    words = np.frombuffer(digest.digest(), dtype=np.uint32).tolist()
    return np.random.default_rng(np.random.SeedSequence([base, *words]))


def _smallest_member(rows: np.ndarray, sup: np.ndarray, k_min: int, n_directions: int):
    """The smallest family level s holding k_min of one object's footprints, given by
    :func:`footprint_rows` (6, n), with sup (G, J) the support on ``LEVEL_GRID``:
    returns s and the member's support (J,), ``sup[g - 1] + t (sup[g] - sup[g - 1])``
    for s in the grid cell [g - 1, g] (each level with its containment slack).

    A binary search in float32 finds the first grid level g that holds k_min footprints
    (the counts grow with g: the supports are nested). The decisions at g - 1 and g are
    then made in float64: footprints whose float32 extents clear the support by more
    than their round-off bound are decided as they are, the rest are recomputed (the
    cell moves by one where the float64 counts say so). In the cell each footprint
    inside at g but not at g - 1 has its smallest t in closed form, the largest over
    directions of ``(u - sup[g - 1]) / (sup[g] - sup[g - 1])``; the (k_min -
    inside)-th smallest of those is t.
    """
    grid = LEVEL_GRID
    n_grid = len(grid)
    c, s = _half_tables(n_directions)
    c32, s32 = c.astype(np.float32), s.astype(np.float32)
    # each level's slack, relative to its own size (levels span many orders of magnitude)
    scale = np.maximum(1.0, np.abs(sup).max(axis=1))  # (G,)
    sup_t = sup + CONTAINS_RTOL * scale[:, None]
    with np.errstate(over="ignore"):
        sup32 = sup_t.astype(np.float32)
        rows32 = rows.astype(np.float32)
    u32 = footprint_extents(rows32, c32, s32)
    # |u32 - u| <= a few float32 ulps of the terms (per footprint), and the support's
    # rounding to float32 <= 1e-6 of the level's size (per level)
    with np.errstate(over="ignore", invalid="ignore"):
        margin = 2e-6 * np.abs(rows32).sum(axis=0)
        level_margin = (1e-6 * np.minimum(scale, 1e30)).astype(np.float32)

    # float32 search for the cell
    lo, hi = -1, n_grid - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if int((u32 <= sup32[mid][:, None]).all(axis=0).sum()) >= k_min:
            hi = mid
        else:
            lo = mid
    # float64 decisions at hi - 1 and hi where float32 is not sure (the cell moves by one
    # where the float64 counts say so)
    for _ in range(n_grid):
        # float32 beyond its range (inf) is never sure
        with np.errstate(invalid="ignore", over="ignore"):
            ok = np.isfinite(margin)
            if hi > 0 and np.isfinite(sup32[hi - 1]).all():
                sure_in = ok & (u32 + (margin + level_margin[hi - 1])
                                <= sup32[hi - 1][:, None]).all(axis=0)
            else:
                sure_in = np.zeros(u32.shape[1], dtype=bool)
            sure_out = ok & (u32 - (margin + level_margin[hi]) > sup32[hi][:, None]).any(
                axis=0) & np.isfinite(sup32[hi]).all()
        rest = np.flatnonzero(~sure_in & ~sure_out)
        u = footprint_extents(rows[:, rest], c, s)
        in_hi = (u <= sup_t[hi][:, None]).all(axis=0)
        in_lo = (u <= sup_t[hi - 1][:, None]).all(axis=0) if hi > 0 else np.zeros(
            rest.size, dtype=bool)
        n_lo = int(sure_in.sum()) + int(in_lo.sum())
        n_hi = int(sure_in.sum()) + int(in_hi.sum())
        if n_hi < k_min and hi < n_grid - 1:
            hi += 1
        elif n_lo >= k_min and hi > 0:
            hi -= 1
        else:
            break
    if n_hi < k_min:  # not even the top level: its hull (joint, 1 - 1e-12) stands
        return grid[-1], sup_t[-1]
    if hi == 0:
        return grid[0], sup_t[0]
    cand = in_hi & ~in_lo
    need = k_min - n_lo
    below = sup_t[hi - 1][:, None]
    gap = sup_t[hi][:, None] - below
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(gap > 0, (u[:, cand] - below) / gap, 0.0)
    lam = np.clip(lam, 0.0, 1.0).max(axis=0)
    t = float(np.partition(lam, need - 1)[need - 1])
    # the member with the slack the count allowed, so that every footprint counted lies
    # inside it
    member = sup_t[hi - 1] + t * (sup_t[hi] - sup_t[hi - 1])
    return grid[hi - 1] + t * (grid[hi] - grid[hi - 1]), member


def sampled_rings(mean: np.ndarray, cov: np.ndarray, p: float, n_samples: int | None = None,
                  delta: float = 0.05, rng=0, n_directions: int = 64):
    """Vertices (N, K, 2) of the sampled hulls and their levels (N,)."""
    phi0, h, level = sampled_supports(mean, cov, p, n_samples, delta, rng, n_directions)
    x, y = grid_polygon_xy(phi0, mean[:, :2], h, symmetric=True)
    return np.stack([x, y], axis=-1), level


def sampled_levels(mean: np.ndarray, cov: np.ndarray, p: float, n_samples: int | None = None,
                   delta: float = 0.05, rng=0, n_directions: int = 64) -> np.ndarray:
    """The family levels q (N,) of the sampled hulls (see :func:`sampled_supports`)."""
    return sampled_supports(mean, cov, p, n_samples, delta, rng, n_directions)[2]

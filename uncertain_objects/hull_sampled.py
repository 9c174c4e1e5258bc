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
support. The count of footprints inside is found on the grid by a binary search over
the precomputed supports (the objects of a block in step, each on its own footprints),
and within the grid cell that reaches the count each remaining footprint's smallest
containing s is the largest over directions of a linear interpolation: closed form, no
hull is built per trial level. The drawn polygon is that member itself (the half-planes
of its support values, with a relative slack of ``CONTAINS_RTOL``), so it holds exactly
the ``k_min`` footprints counted, and its mean coverage over seeds is the order
statistic's ``k_min / (n + 1)`` (measured in ``docs/design.md``).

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
# q in [1e-6, 1 - 1e-12], with q = 1e-12 below them (zero-variance objects). 17 levels:
# on the 16-object catalogue the hull areas at p = 0.5, 0.95 and 0.99 (10 seeds, the
# same draws) are those of a 49-level grid to within 0.6 % per object (median 0.01 %),
# with a third of the (object, level) pairs to compute (docs/design.md).
S_LO = float(np.log(-np.log1p(-1e-12)))
S_HI = float(np.log(-np.log(1e-12)))
LEVEL_GRID = np.concatenate([[S_LO], np.linspace(np.log(-np.log1p(-1e-6)), S_HI, 16)])
BISECTION_STEPS = 36  # coverage_level's bisection over s
CONTAINS_RTOL = 1e-12  # slack of a footprint's extent against the support, relative
_BLOCK_PAIRS = 1 << 17  # footprint-direction pairs per block of objects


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


def half_angle(c: np.ndarray, s: np.ndarray):
    """Cosine and sine of ``atan2(s, c) / 2`` (in (-pi/2, pi/2], a footprint's heading
    from its ``(cos 2phi, sin 2phi)`` pair), without trigonometric functions: the pair
    scaled to the unit circle, the larger of the two halves from ``sqrt((1 + |cos|) /
    2)`` and the smaller from ``|sin| / (2 larger)`` (no cancellation at any angle), the
    sine's sign that of s. The pair (0, 0) has heading 0, as ``atan2(0, 0)``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.maximum(np.abs(c), np.abs(s))
        cn, sn = c / m, s / m
        r = np.sqrt(cn * cn + sn * sn)
        cn /= r
        sn /= r
        big = np.sqrt(0.5 + 0.5 * np.abs(cn))
        small = 0.5 * np.abs(sn) / big
    east = cn >= 0
    cos_h = np.where(east, big, small)
    sin_h = np.copysign(np.where(east, small, big), sn)
    zero = m == 0
    if zero.any():
        cos_h[zero], sin_h[zero] = 1.0, 0.0
    return cos_h, sin_h


def footprint_rows(mean: np.ndarray, y: np.ndarray, phi0) -> np.ndarray:
    """The six coordinates (6, ..., n) of footprints y (..., n, 6) whose products with
    the direction grid give their extents (:func:`footprint_extents`): the centre about
    the object's mean position (mean (..., 6)) in the frame turned by phi0 (...), and
    the half-extents times the cosine and sine of the heading relative to phi0."""
    phi0 = np.asarray(phi0, dtype=np.float64)[..., None]
    c0, s0 = np.cos(phi0), np.sin(phi0)
    out = np.empty((6,) + y.shape[:-1])
    dx, dy = y[..., 0] - mean[..., 0, None], y[..., 1] - mean[..., 1, None]
    np.add(c0 * dx, s0 * dy, out=out[0])
    np.subtract(c0 * dy, s0 * dx, out=out[1])
    cos_h, sin_h = half_angle(y[..., 5], y[..., 4])
    ca = cos_h * c0 + sin_h * s0  # cos and sin of the heading minus phi0
    sa = sin_h * c0 - cos_h * s0
    with np.errstate(over="ignore", invalid="ignore"):
        a, b = 0.5 * np.exp(y[..., 2]), 0.5 * np.exp(y[..., 3])
        np.multiply(a, ca, out=out[2])
        np.multiply(a, sa, out=out[3])
        np.multiply(b, sa, out=out[4])
        np.negative(out[4], out=out[4])
        np.multiply(b, ca, out=out[5])
    return out


@lru_cache(maxsize=32)
def _quarter_tables(k: int, dtype: str):
    """The grid's cosines and sines (k/4 + 1,) on its first quarter, in dtype."""
    c, s = grid_tables(k)
    return c[: k // 4 + 1].astype(dtype), s[: k // 4 + 1].astype(dtype)


def footprint_extents(rows: np.ndarray, n_directions: int) -> np.ndarray:
    """``|n . (c - mu)| + l/2 |cos(psi - phi)| + w/2 |sin(psi - phi)|`` (K/2, ..., n) of
    the footprints given by :func:`footprint_rows` (6, ..., n), on the first half of the
    direction grid relative to phi0, in the rows' dtype: a footprint lies in a centrally
    symmetric set about mu exactly when this is at most the set's support in every
    direction pair. Direction-major, so that tests over directions reduce along the
    first axis. The half grid's directions pair up as psi and pi - psi (the cosine
    negated, the sine kept), so each term's products are formed on the first quarter
    only (the pairs' own cosines differ from the negated ones by round-off, far inside
    ``CONTAINS_RTOL``)."""
    m, q = n_directions // 2, n_directions // 4
    c, s = _quarter_tables(n_directions, rows.dtype.str)
    out = np.empty((m,) + rows.shape[1:], dtype=rows.dtype)
    tmp = np.empty_like(out)
    with np.errstate(over="ignore", invalid="ignore"):
        for a in (0, 2, 4):
            dst = out if a == 0 else tmp
            cx = np.multiply.outer(c, rows[a])
            sy = np.multiply.outer(s, rows[a + 1])
            np.add(cx, sy, out=dst[: q + 1])
            np.subtract(sy[1:q], cx[1:q], out=dst[m - 1:q:-1])
            np.abs(dst, out=dst)
            if a:
                out += tmp
    out[np.isnan(out)] = np.inf
    return out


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
    L = psd_factor(cov + hidden_spread(cov))
    base = _base_entropy(rng)
    s_out = np.empty(n_obj)
    h_out = np.empty((n_obj, half))
    block = max(1, _BLOCK_PAIRS // (half * n))
    for i in range(0, n_obj, block):
        b = slice(i, min(i + block, n_obj))
        y = np.stack([mean[j] + _object_stream(base, mean[j], cov[j]).standard_normal((n, 6))
                      @ L[j].T for j in range(b.start, b.stop)])
        rows = footprint_rows(mean[b], y, phi0[b])
        s_out[b], h_out[b] = _smallest_members(rows, sup[b], k_min, n_directions)
    return phi0, h_out, level_from_s(s_out)


def hidden_spread(cov: np.ndarray) -> np.ndarray:
    """Diagonal covariances (N, 6, 6) of the spread a covariance's round-off may hide.

    A covariance singular to round-off is known only to about ``4 eps`` times its
    entries: its small eigenvalues may be that much above 0, and two exact factorisations
    (eigh, SVD) draw samples that differ by their square roots. Where the spread sits
    against a degenerate mean (a heading pair of radius 1e-9 spread along one direction)
    the footprints' extents move by that much, and a member tight on one factorisation's
    footprints misses the other's (12.8 % of them at every level, measured). The sampled
    hull therefore draws from ``cov`` plus ``4 eps`` times each row's absolute sum on the
    diagonal: exact rows (zero variance) stay exact, and the spread added is below 2e-8
    of each standard deviation's scale.
    """
    d = 4.0 * np.finfo(float).eps * np.abs(cov).sum(axis=-1)
    out = np.zeros_like(cov)
    idx = np.arange(cov.shape[-1])
    out[..., idx, idx] = d
    return out


def _object_stream(base: int, mean: np.ndarray, cov: np.ndarray) -> np.random.Generator:
    """The object's own random stream: seeded by the call's seed and a digest of the
    object's parameters, so it does not depend on the batch."""
    digest = hashlib.blake2b(np.ascontiguousarray(mean).tobytes()
                             + np.ascontiguousarray(cov).tobytes(), digest_size=16)
    words = np.frombuffer(digest.digest(), dtype=np.uint32).tolist()
    return np.random.default_rng(np.random.SeedSequence([base, *words]))


def _smallest_members(rows: np.ndarray, sup: np.ndarray, k_min: int, n_directions: int):
    """The smallest family level s holding k_min footprints, for each of B objects:
    rows (6, B, n) of :func:`footprint_rows`, sup (B, G, J) the supports on
    ``LEVEL_GRID``. Returns s (B,) and each member's support (B, J), ``sup[g - 1] + t
    (sup[g] - sup[g - 1])`` for s in the grid cell [g - 1, g] (each level with its
    containment slack).

    A binary search in float32, all objects in step, finds each object's first grid
    level g that holds k_min footprints (the counts grow with g: the supports are
    nested). The decisions at g - 1 and g are then made in float64: footprints whose
    float32 extents clear the support by more than their round-off bound are decided as
    they are, the rest are recomputed (an object's cell moves by one where its float64
    counts say so). In the cell each footprint inside at g but not at g - 1 has its
    smallest t in closed form, the largest over directions of ``(u - sup[g - 1]) /
    (sup[g] - sup[g - 1])``; the (k_min - inside)-th smallest of those is t. Every
    decision is a footprint's own, so an object's result does not depend on the others.
    """
    grid = LEVEL_GRID
    n_grid = len(grid)
    n_obj = rows.shape[1]
    half = n_directions // 2
    # each level's slack, relative to its own size (levels span many orders of magnitude)
    scale = np.maximum(1.0, np.abs(sup).max(axis=2))  # (B, G)
    sup_t = sup + CONTAINS_RTOL * scale[:, :, None]
    with np.errstate(over="ignore"):
        sup32 = sup_t.astype(np.float32)
        rows32 = rows.astype(np.float32)
    u32 = footprint_extents(rows32, n_directions)  # (J, B, n)
    # |u32 - u| <= a few float32 ulps of the terms (per footprint), and the support's
    # rounding to float32 <= 1e-6 of the level's size (per level)
    with np.errstate(over="ignore", invalid="ignore"):
        margin = 2e-6 * np.abs(rows32).sum(axis=0)  # (B, n)
        level_margin = (1e-6 * np.minimum(scale, 1e30)).astype(np.float32)
    ok = np.isfinite(margin)
    finite32 = np.isfinite(sup32).all(axis=2)  # (B, G)
    obj = np.arange(n_obj)

    # float32 search for the cell, every object in step
    lo, hi = np.full(n_obj, -1), np.full(n_obj, n_grid - 1)
    while (hi - lo > 1).any():
        mid = (lo + hi) // 2
        count = (u32 <= sup32[obj, mid].T[:, :, None]).all(axis=0).sum(axis=1)
        open_ = hi - lo > 1
        up = count >= k_min
        hi, lo = np.where(open_ & up, mid, hi), np.where(open_ & ~up, mid, lo)
    # float64 decisions at hi - 1 and hi where float32 is not sure; objects whose float64
    # counts move the cell are decided again there
    s_out, h_out = np.empty(n_obj), np.empty((n_obj, half))
    todo = obj
    for attempt in range(n_grid):
        g = hi[todo]
        below = np.maximum(g - 1, 0)
        u32_t, margin_t = (u32, margin) if todo.size == n_obj else (u32[:, todo], margin[todo])
        with np.errstate(invalid="ignore", over="ignore"):
            lo_ok = (g > 0) & finite32[todo, below]
            sure_in = ok[todo] & lo_ok[:, None] & (
                u32_t + (margin_t + level_margin[todo, below][:, None])
                <= sup32[todo, below].T[:, :, None]).all(axis=0)
            sure_out = ok[todo] & finite32[todo, g][:, None] & (
                u32_t - (margin_t + level_margin[todo, g][:, None])
                > sup32[todo, g].T[:, :, None]).any(axis=0)
        ob, col = np.nonzero(~sure_in & ~sure_out)  # (position in todo, footprint)
        u = footprint_extents(rows[:, todo[ob], col], n_directions)  # (J, R)
        at_hi = sup_t[todo[ob], g[ob]].T
        at_lo = sup_t[todo[ob], below[ob]].T
        in_hi = (u <= at_hi).all(axis=0)
        in_lo = (u <= at_lo).all(axis=0) & (g[ob] > 0)
        counted = sure_in.sum(axis=1)
        n_lo = counted + np.bincount(ob, in_lo, minlength=todo.size).astype(int)
        n_hi = counted + np.bincount(ob, in_hi, minlength=todo.size).astype(int)
        movable = attempt < n_grid - 1  # (the counts grow with g: always)
        up = (n_hi < k_min) & (g < n_grid - 1) & movable
        down = (n_lo >= k_min) & (g > 0) & ~up & movable
        stay = ~up & ~down
        # not even the top level: its hull (joint, 1 - 1e-12) stands; the bottom level
        # holding k_min: it stands
        top = stay & (n_hi < k_min)
        bottom = stay & ~top & (g == 0)
        for sel, level in ((top, n_grid - 1), (bottom, 0)):
            s_out[todo[sel]] = grid[level]
            h_out[todo[sel]] = sup_t[todo[sel], level]
        cell = stay & ~top & ~bottom
        if cell.any():
            pick = cell[ob] & in_hi & ~in_lo
            oc = ob[pick]
            base_c, top_c = at_lo[:, pick], at_hi[:, pick]
            gap = top_c - base_c
            with np.errstate(divide="ignore", invalid="ignore"):
                lam = np.where(gap > 0, (u[:, pick] - base_c) / gap, 0.0)
            lam = np.clip(lam, 0.0, 1.0).max(axis=0)
            order = np.lexsort((lam, oc))
            start = np.concatenate([[0], np.cumsum(np.bincount(oc, minlength=todo.size))])
            need = k_min - n_lo
            sel = np.flatnonzero(cell)
            t = lam[order][start[sel] + need[sel] - 1]
            i, gi = todo[sel], g[sel]
            # the member with the slack the count allowed, so that every footprint
            # counted lies inside it
            h_out[i] = sup_t[i, gi - 1] + t[:, None] * (sup_t[i, gi] - sup_t[i, gi - 1])
            s_out[i] = grid[gi - 1] + t * (grid[gi] - grid[gi - 1])
        hi[todo[up]] += 1
        hi[todo[down]] -= 1
        todo = todo[up | down]
        if not todo.size:
            break
    return s_out, h_out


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

"""The degenerate catalogue (``catalogue.DEGENERATE``): joint coverage at every level,
the bound against Monte Carlo for egos touching, overlapping, 5 cm away and far, the
soundness issue's reproducers, refusal beyond float range.

Every Monte Carlo figure here uses its own sampler (numpy's multivariate normal by SVD,
corners by hand) and shapely for containment and intersection, independent of the
library's sampler and separating-axis code. Figures before the fix (same inputs, 20,000-
200,000 samples): yaw-only bound 1e-12 against a true 0.82; extent-only 1e-12 against
0.026; tangential-variance-0 and rank-1-near-radial heading coverage 0.69 at p = 0.9,
0.95, 0.99; heading mean 0 or 1e-200 coverage 0.50 at every p; log-length variance 100
coverage 0.888 at every p.
"""

import zlib

import numpy as np
import pytest
import shapely
from catalogue import BEYOND_FLOAT_RANGE, DEGENERATE, DEGENERATE_NAMES
from scipy import stats

from uncertain_objects import UncertainBox, collides, confidence_hull, risk_bound
from uncertain_objects.boxes import box_corners
from uncertain_objects.probability import collision_probability_bound

LEVELS = [0.5, 0.9, 0.95, 0.99, 0.999]
N_COVERAGE = 4000
N_MC = 10_000
# Catalogue entries whose coordinates are too large for shapely's predicates (products
# of coordinates overflow): coverage is checked on coordinates scaled to unit size,
# bounds only for their range.
HUGE = {"extent_near_float_range", "log_length_var_100"}


def own_corners(box: UncertainBox, n: int, seed: int) -> np.ndarray:
    """Footprint corners (n, 4, 2) from numpy's multivariate normal, by hand."""
    rng = np.random.default_rng(seed)
    y = rng.multivariate_normal(box.mean, box.cov, size=n, method="svd", check_valid="ignore")
    yaw = 0.5 * np.arctan2(y[:, 4], y[:, 5])
    with np.errstate(over="ignore"):
        hl, hw = 0.5 * np.exp(y[:, 2]), 0.5 * np.exp(y[:, 3])
    c, s = np.cos(yaw), np.sin(yaw)
    u = np.array([1.0, 1.0, -1.0, -1.0])
    v = np.array([-1.0, 1.0, 1.0, -1.0])
    with np.errstate(invalid="ignore", over="ignore"):
        x = y[:, 0, None] + c[:, None] * hl[:, None] * u - s[:, None] * hw[:, None] * v
        yy = y[:, 1, None] + s[:, None] * hl[:, None] * u + c[:, None] * hw[:, None] * v
    return np.stack([x, yy], axis=-1)


def shapely_inside(hull_vertices: np.ndarray, corners: np.ndarray, centre) -> np.ndarray:
    """Whether every corner lies in the (convex) hull, by shapely, on coordinates shifted
    to ``centre`` and scaled to unit size (containment is invariant under both), the
    boundary within 1e-9 of that size (the ``Hull.contains`` contract: footprints exactly
    on the boundary, as zero-variance extents give, must not fall out on round-off)."""
    scale = float(np.abs(hull_vertices - centre).max())
    poly = shapely.Polygon((hull_vertices - centre) / scale).buffer(1e-9, join_style="mitre")
    with np.errstate(invalid="ignore", over="ignore"):
        pts = (corners - centre) / scale
    finite = np.isfinite(pts).all(axis=(1, 2))
    pts = np.where(finite[:, None, None], pts, 1e9)
    return shapely.covers(poly, shapely.points(pts)).all(axis=1) & finite


@pytest.mark.parametrize("name", DEGENERATE_NAMES)
def test_joint_coverage_at_every_level(name):
    box = DEGENERATE[name]
    # a seed fixed by the name (str hash() changes from run to run)
    corners = own_corners(box, N_COVERAGE, seed=zlib.crc32(name.encode()))
    for p in LEVELS:
        hull = confidence_hull(box, p)
        assert np.isfinite(hull.vertices).all()
        cov = float(shapely_inside(hull.vertices, corners, box.mean[:2]).mean())
        assert cov >= p - 3.0 * np.sqrt(p * (1 - p) / N_COVERAGE), (name, p, cov)


def _egos(box: UncertainBox) -> dict[str, np.ndarray]:
    """4.5 x 2.0 m egos beside the median box along its width: overlapping by 1 m,
    touching, 5 cm away and 10 m beyond its length."""
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    lateral = np.array([-s, c])
    out = {}
    for kind, gap in (("overlapping", -1.0), ("touching", 0.0), ("5cm", 0.05),
                      ("far", 10.0 + box.length)):
        centre = box.mean[:2] + (0.5 * box.width + 1.0 + gap) * lateral
        out[kind] = box_corners(centre[0], centre[1], box.yaw, 4.5, 2.0)
    return out


BOUND_NAMES = [n for n in DEGENERATE_NAMES if n not in HUGE]


@pytest.fixture(scope="module")
def bound_table():
    """(name, ego kind) -> (bound, Monte Carlo hits, samples)."""
    out = {}
    for name in BOUND_NAMES:
        box = DEGENERATE[name]
        corners = own_corners(box, N_MC, seed=7 + len(out))
        with np.errstate(invalid="ignore", over="ignore"):
            feet = shapely.polygons(np.where(np.isfinite(corners), corners, 0.0))
        for kind, ego in _egos(box).items():
            hits = int(shapely.intersects(shapely.Polygon(ego), feet).sum())
            out[name, kind] = (collision_probability_bound(ego, box), hits, N_MC)
    return out


def test_bound_never_below_the_monte_carlo_lower_limit(bound_table):
    alpha = 1e-3 / len(bound_table)  # one-sided, Bonferroni over the placements
    for (name, kind), (bound, k, n) in bound_table.items():
        lower = stats.beta.ppf(alpha, k, n - k + 1) if k else 0.0
        assert lower <= bound <= 1.0, (name, kind, bound, k / n)
        if kind in ("overlapping", "touching"):
            assert bound == 1.0, (name, kind, bound)


def test_issue_reproducers_bounds():
    """Before: 1e-12 for each (the bound read the round-off edges' normals as axes)."""
    ego = box_corners(10.0, 2.0, 0.0, 4.5, 2.0)  # 5 cm beside the median box
    b = DEGENERATE["yaw_only"]
    bound = collision_probability_bound(ego, b)
    assert bound >= 0.8  # true 0.82 (200,000 samples)
    assert collides(ego, confidence_hull(b, 0.99)) and bound > 0.01
    assert risk_bound(np.stack([ego, ego]), [[b], [b]], swept=False) == 1.0
    e = DEGENERATE["extent_only"]
    assert collision_probability_bound(ego, e) >= 0.024  # true 0.026


def test_issue_reproducers_coverage():
    """Before: 0.69, 0.69, 0.50, 0.50, 0.888 at p = 0.99 (see the module docstring)."""
    for name in ["heading_tangential_var_zero", "heading_rank1_1e-10_off_radial",
                 "heading_mean_0", "heading_mean_1e-200", "log_length_var_100"]:
        box = DEGENERATE[name]
        corners = own_corners(box, 20_000, seed=3)
        hull = confidence_hull(box, 0.99)
        cov = float(shapely_inside(hull.vertices, corners, box.mean[:2]).mean())
        assert cov >= 0.99 - 3.0 * np.sqrt(0.99 * 0.01 / 20_000), (name, cov)


@pytest.mark.parametrize("name", list(BEYOND_FLOAT_RANGE))
def test_beyond_float_range_refused_or_finite(name):
    """A hull beyond float range is refused naming the field; the bound is then 1."""
    box = BEYOND_FLOAT_RANGE[name]
    refused = 0
    for p in LEVELS:
        try:
            hull = confidence_hull(box, p)
        except ValueError as err:
            assert "cov[" in str(err) and "float range" in str(err)
            refused += 1
        else:
            assert np.isfinite(hull.vertices).all()
    assert refused >= 1
    far = box_corners(1e3, 1e3, 0.0, 4.5, 2.0)
    assert collision_probability_bound(far, box) > 1e-12  # never the far-away answer


def test_heading_mean_at_origin_is_rotation_complete():
    """Mean (0, 0), isotropic: theta is uniform, so the heading set is every rotation at
    every level above 1/2 of the heading's share (the wedge of half-width w holds w/pi)."""
    from uncertain_objects.hull_joint import joint_sets

    for name in ["heading_mean_0", "heading_mean_1e-200"]:
        box = DEGENERATE[name]
        s = joint_sets(box.mean[None], box.cov[None], np.array([0.9]))
        # only the heading group is uncertain: half-width of theta = 0.9 pi
        assert 2 * s["delta"][0] == pytest.approx(0.9 * np.pi, abs=1e-8) or (
            s["delta"][0] == 0.5 * np.pi)

"""The sampled hull (PAC): tight coverage on fresh samples, nesting, no jumps, per-object
random streams, the Clopper-Pearson count."""

import numpy as np
import pytest
from catalogue import CATALOGUE, CATALOGUE_NAMES, DEGENERATE, DEGENERATE_NAMES
from scipy.stats import binom

from uncertain_objects.hull import confidence_hull
from uncertain_objects.hull_sampled import required_count, sample_count
from uncertain_objects.sampling import sample_footprints

N_FRESH = 20_000
DELTA = 0.05  # the method's default confidence parameter
# A zero-variance object has one footprint: every level holds all of it, so its
# coverage is 1, not within p + 0.02. Every other catalogue object has a continuous
# footprint distribution, so the level can be tuned to p.
CANNOT_BE_TIGHT = {"zero_variance"}


LEVELS = [0.5, 0.9, 0.95, 0.99]
# A heading mean of 1e-9 against a spread of 1 across it, in a covariance singular to
# round-off: the headings sit in two atoms at +-pi/4 of the spread's direction, so the
# coverage jumps from one atom to both and cannot be tuned to p (the lower side is
# asserted). Its footprints move by the spread the covariance's round-off may hide, which
# two exact samplers (eigh, SVD) draw differently: before the sampled hull drew that
# spread too (hull_sampled.hidden_spread) it held 0.872 of the independent sampler's
# footprints at every level.
TWO_ATOMS = {"heading_mean_1e-9_tangential_rank1"}


@pytest.fixture(scope="module")
def fresh_coverage():
    """Fresh-sample coverage of the sampled hull, per catalogue object and level."""
    out = {}
    for name in CATALOGUE_NAMES:
        box = CATALOGUE[name]
        fresh = sample_footprints(box, N_FRESH, rng=777)
        for p in LEVELS:
            hull = confidence_hull(box, p, method="sampled", rng=11)
            assert hull.level is not None and 0.0 <= hull.level < 1.0
            out[name, p] = float(hull.contains(fresh).mean())
    return out


@pytest.mark.parametrize("p", LEVELS)
def test_fresh_sample_coverage_is_tight(fresh_coverage, p):
    # per object: between p and p + 0.02, widened by 3 standard errors of the selection
    # and fresh samples together (the default count puts the coverage in [p, p + 0.02]
    # except with probability delta on either side)
    se = np.sqrt(p * (1 - p) * (1 / sample_count(p, DELTA) + 1 / N_FRESH))
    excess = []
    for name in CATALOGUE_NAMES:
        cov = fresh_coverage[name, p]
        assert cov >= p - 3 * se, (name, p, cov)
        if name in CANNOT_BE_TIGHT:
            assert cov == 1.0
            continue
        assert cov <= p + 0.02 + 3 * se, (name, p, cov)
        excess.append(cov - p)
    # over the catalogue the noise averages out: the mean excess is within 0.02
    assert np.mean(excess) <= 0.02 + 3 * se / np.sqrt(len(excess))
    assert np.mean(excess) >= 0.0


def test_sampled_nested_in_p_with_same_seed():
    # nested at a fixed sample count (the default count depends on p)
    box = CATALOGUE["from_pose_car"]
    hulls = [confidence_hull(box, p, method="sampled", rng=5, n_samples=4000)
             for p in [0.5, 0.8, 0.9, 0.99]]
    levels = [h.level for h in hulls]
    assert levels == sorted(levels)
    for small, big in zip(hulls, hulls[1:]):
        assert np.all(big.contains(small.vertices[:, None, :]))


def test_sampled_tighter_than_joint():
    box = CATALOGUE["from_pose_car"]
    s = confidence_hull(box, 0.9, method="sampled")
    j = confidence_hull(box, 0.9)
    assert s.area < j.area and np.all(j.contains(s.vertices[:, None, :]))


def test_sample_count_puts_coverage_in_the_window():
    """At the default count, the coverage Beta(k, n - k + 1) of the member holding k of n
    footprints is below p, and above p + 0.02, with probability <= delta each; one
    count 10 % smaller breaks the upper side where p + 0.02 < 1 (the tail is not
    monotone in n to the footprint: the bisection stops within 1 %)."""
    from scipy.stats import beta as beta_dist

    for p in (0.5, 0.9, 0.95, 0.99, 0.999):
        n = sample_count(p, DELTA)
        k = required_count(n, p, DELTA)
        assert beta_dist.cdf(p, k, n - k + 1) <= DELTA + 1e-12
        assert beta_dist.sf(p + 0.02, k, n - k + 1) <= DELTA
        if p + 0.02 < 1:
            m = int(n * 0.9)
            km = required_count(m, p, DELTA)
            assert beta_dist.sf(p + 0.02, km, m - km + 1) > DELTA, (p, n)
    with pytest.raises(ValueError, match="width"):
        sample_count(0.9, DELTA, 0.0)


def test_required_count_against_binomial_tail():
    # CP lower limit >= p  <=>  P(Bin(n, p) >= k) <= delta
    for n, p, delta in [(4000, 0.95, 0.05), (100, 0.9, 0.1), (4000, 0.5, 0.05)]:
        k = required_count(n, p, delta)
        assert binom.sf(k - 1, n, p) <= delta + 1e-12
        assert binom.sf(k - 2, n, p) > delta
    with pytest.raises(ValueError, match="n_samples"):
        required_count(10, 0.99, 0.05)


def test_sampled_bad_options():
    box = CATALOGUE["from_pose_car"]
    with pytest.raises(ValueError, match="delta"):
        confidence_hull(box, 0.9, method="sampled", delta=1.5)
    with pytest.raises(ValueError, match="n_samples"):
        confidence_hull(box, 0.9, method="sampled", n_samples=0)


def test_sampled_family_has_no_jump():
    """The joint family jumps from a +-pi/4 heading set to every rotation on this box
    (20 x 1 m, wrapped heading std 0.6, corr(x, sin 2phi) = 0.5); the sampled family
    interpolates across the jump. Before: 0.974 at p = 0.8 and at p = 0.9."""
    box = DEGENERATE["sampled_jump"]
    fresh = sample_footprints(box, N_FRESH, rng=778)
    covs = []
    for p in np.arange(0.80, 0.955, 0.01):
        cov = float(confidence_hull(box, p, method="sampled", rng=3).contains(fresh).mean())
        se = np.sqrt(p * (1 - p) * (1 / sample_count(p, DELTA) + 1 / N_FRESH))
        assert p - 3 * se <= cov <= p + 0.02 + 3 * se, (p, cov)
        covs.append(cov)
    # continuous and monotone: each step of 0.01 in p moves the coverage by about 0.01
    steps = np.diff(covs)
    assert (steps >= -1e-12).all() and steps.max() <= 0.01 + 0.02, steps


def test_sampled_batch_equals_single():
    """Each object draws from its own stream and its level is decided on its own
    footprints: alone or in a batch (objects whose searches end at very different grid
    levels among them, in blocks of a few objects), bit for bit the same hull."""
    from uncertain_objects.hull import confidence_hulls

    boxes = [CATALOGUE[n] for n in ("from_pose_car", "correlated_xy", "singular_heading",
                                    "zero_variance")]
    boxes += [DEGENERATE[n] for n in ("extent_near_float_range", "sampled_jump",
                                      "heading_mean_1e-9_tangential_rank1")]
    batch = confidence_hulls(boxes, 0.9, method="sampled", rng=4)
    for i, box in enumerate(boxes):
        alone = confidence_hull(box, 0.9, method="sampled", rng=4)
        np.testing.assert_array_equal(batch[i].vertices, alone.vertices)
        assert batch[i].level == alone.level
    swapped = confidence_hulls(boxes[::-1], 0.9, method="sampled", rng=4)
    np.testing.assert_array_equal(swapped[len(boxes) - 1].vertices, batch[0].vertices)
    other = confidence_hull(boxes[0], 0.9, method="sampled", rng=5)
    assert other.level != batch[0].level  # the seed matters


@pytest.mark.parametrize("name", ["from_pose_car", "huge_variance", "heading_holds_origin",
                                  "full_cov_cross_group", "tiny_extent"])
def test_sampled_hull_holds_exactly_k_of_its_own_footprints(name):
    """The drawn polygon is the member the count chose, no larger: of the object's own
    n footprints (its stream rebuilt here, corners by the library's sampler), exactly
    k_min lie inside it by ``Hull.contains``, and shrunk about its centre by 1e-6 it
    holds fewer (the k-th footprint touches it)."""
    from uncertain_objects.hull_sampled import _base_entropy, _object_stream
    from uncertain_objects.sampling import parameters_to_corners, psd_factor
    from uncertain_objects.support import points_in_convex

    box = CATALOGUE[name]
    for p, n, seed in ((0.5, 400, 2), (0.95, 600, 9)):
        hull = confidence_hull(box, p, method="sampled", rng=seed, n_samples=n)
        z = _object_stream(_base_entropy(seed), box.mean, box.cov).standard_normal((n, 6))
        corners = parameters_to_corners(box.mean + z @ psd_factor(box.cov).T)
        k = required_count(n, p, DELTA)
        assert int(hull.contains(corners).sum()) == k, (name, p)
        centre = box.mean[:2]
        shrunk = centre + (1 - 1e-6) * (hull.vertices - centre)
        assert int(points_in_convex(shrunk, corners).all(axis=-1).sum()) < k, (name, p)


def test_half_angle_against_arctan2():
    """The footprint heading's cosine and sine without trigonometric functions agree with
    ``atan2(s, c) / 2`` to a few ulps at every angle and magnitude (zeros, signed zeros,
    subnormals, 1e300)."""
    from uncertain_objects.hull_sampled import half_angle

    rng = np.random.default_rng(12)
    mag = np.exp(rng.uniform(-700, 690, (2, 20_000)))
    c, s = rng.standard_normal((2, 20_000)) * mag
    c = np.concatenate([c, [1.0, -1.0, 0.0, 5e-324, -5e-324, 1.0, -1.0, -1.0, 1e300]])
    s = np.concatenate([s, [0.0, 0.0, 1.0, 0.0, 0.0, -0.0, 1e-300, -1e-300, -1e300]])
    cos_h, sin_h = half_angle(c, s)
    t = 0.5 * np.arctan2(s, c)
    assert np.abs(cos_h - np.cos(t)).max() <= 4e-16
    assert np.abs(sin_h - np.sin(t)).max() <= 4e-16
    assert np.all(np.signbit(sin_h) == np.signbit(t))
    # (0, 0): heading 0, as atan2(0, 0)
    cos0, sin0 = half_angle(np.zeros(1), np.zeros(1))
    assert cos0[0] == 1.0 and sin0[0] == 0.0


@pytest.mark.parametrize("name", DEGENERATE_NAMES)
def test_sampled_tight_on_the_degenerate_catalogue(name):
    """Coverage in [p, p + 0.02] (widened by 3 SE of selection and test samples) at
    p = 0.9 on every degenerate case, extents near float range and levels spanning 40
    orders of magnitude included; an independent sampler and shapely decide."""
    from test_degenerate_catalogue import own_corners, shapely_inside

    p, n_test = 0.9, 8000
    box = DEGENERATE[name]
    hull = confidence_hull(box, p, method="sampled", rng=1)
    corners = own_corners(box, n_test, seed=5)
    cov = float(shapely_inside(hull.vertices, corners, box.mean[:2]).mean())
    se = np.sqrt(p * (1 - p) * (1 / sample_count(p, DELTA) + 1 / n_test))
    assert p - 3 * se <= cov, (name, cov)
    if name not in TWO_ATOMS:  # there, one atom or both: all or nothing, not tight
        assert cov <= p + 0.02 + 3 * se, (name, cov)


@pytest.mark.parametrize("p", [0.9, 0.95, 0.99, 0.999])
def test_sampled_covers_the_spread_round_off_hides(p):
    # the two-atom heading case against numpy's SVD sampler, whose samples carry the
    # spread of the covariance's round-off: 0.872 at every level before the sampled
    # hull drew that spread too
    from test_degenerate_catalogue import own_corners, shapely_inside

    box = DEGENERATE["heading_mean_1e-9_tangential_rank1"]
    corners = own_corners(box, 8000, seed=17)
    hull = confidence_hull(box, p, method="sampled", rng=3)
    cov = float(shapely_inside(hull.vertices, corners, box.mean[:2]).mean())
    assert cov >= p - 3 * np.sqrt(p * (1 - p) * (1 / sample_count(p, DELTA) + 1 / 8000)), cov

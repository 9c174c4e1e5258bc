"""The sampled hull: tight coverage on fresh samples, nesting, the Clopper-Pearson count."""

import numpy as np
import pytest
from catalogue import CATALOGUE, CATALOGUE_NAMES
from scipy.stats import binom

from uncertain_objects.hull import confidence_hull
from uncertain_objects.hull_sampled import required_count
from uncertain_objects.sampling import sample_footprints

N_FRESH = 20_000
N_SELECT = 4000  # the method's default sample count
# A zero-variance object has one footprint: every level holds all of it, so its
# coverage is 1, not within p + 0.02. Every other catalogue object has a continuous
# footprint distribution, so the level can be tuned to p.
CANNOT_BE_TIGHT = {"zero_variance"}


LEVELS = [0.5, 0.9, 0.95, 0.99]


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
    # and fresh samples together (at p = 0.5 and n = 4000 the Clopper-Pearson margin
    # alone is 0.013 and one selection sample's noise 0.008, so p + 0.02 holds on
    # average rather than for every draw)
    se = np.sqrt(p * (1 - p) * (1 / N_SELECT + 1 / N_FRESH))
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
    box = CATALOGUE["from_pose_car"]
    hulls = [confidence_hull(box, p, method="sampled", rng=5) for p in [0.5, 0.8, 0.9, 0.99]]
    levels = [h.level for h in hulls]
    assert levels == sorted(levels)
    for small, big in zip(hulls, hulls[1:]):
        assert np.all(big.contains(small.vertices[:, None, :]))


def test_sampled_tighter_than_joint():
    box = CATALOGUE["from_pose_car"]
    s = confidence_hull(box, 0.9, method="sampled")
    j = confidence_hull(box, 0.9)
    assert s.area < j.area and np.all(j.contains(s.vertices[:, None, :]))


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

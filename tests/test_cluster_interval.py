"""The cluster-robust interval of a pooled rate: its coverage on correlated clusters,
where an interval over pooled trials fails, and its edge cases."""

import numpy as np
import pytest

from uncertain_objects.stats import cluster_interval, wilson


def _clustered(rng, clusters, size, mean, spread):
    """Clusters whose own rate is Beta-distributed around ``mean`` (intra-cluster
    correlation ``spread``), ``size`` Bernoulli trials each."""
    a = mean * (1 / spread - 1)
    b = (1 - mean) * (1 / spread - 1)
    rates = rng.beta(a, b, size=clusters)
    return rng.binomial(size, rates), np.full(clusters, size)


@pytest.mark.parametrize("clusters, size", [(12, 80), (30, 50)])
def test_it_holds_the_pooled_rate_of_correlated_clusters_where_wilson_does_not(clusters, size):
    # episodes of correlated pairs at a mean rate of 0.9 (intra-cluster correlation
    # 0.05), 1000 replicates: a 95 % interval's hits are binomial(1000, 0.95), sd 0.7
    # points, so a method at nominal stays above 0.935 (2 sd); the t quantile on C - 1
    # degrees of freedom keeps it there with few clusters. Wilson over the pooled pairs,
    # as if independent, falls far short.
    rng = np.random.default_rng(5)
    hits = hits_wilson = 0
    reps = 1000
    for _ in range(reps):
        k, n = _clustered(rng, clusters, size, 0.9, 0.05)
        lo, hi = cluster_interval(k, n)
        hits += lo <= 0.9 <= hi
        wl, wh = wilson(int(k.sum()), int(n.sum()))
        hits_wilson += wl <= 0.9 <= wh
    assert 0.915 <= hits / reps <= 0.975
    assert hits_wilson / reps < 0.8


def test_independent_trials_give_about_the_binomial_width():
    # clusters with no correlation between their trials: the binomial width
    rng = np.random.default_rng(1)
    k = rng.binomial(50, 0.8, size=40)
    n = np.full(40, 50)
    lo, hi = cluster_interval(k, n)
    wl, wh = wilson(int(k.sum()), int(n.sum()))
    assert (hi - lo) == pytest.approx(wh - wl, rel=0.2)


def test_by_hand_and_edge_cases():
    # r = 0.6, residuals k - r n = (2, 0, -2, 0) over 400 trials:
    # se = sqrt(4 / 3 * 8) / 400, half-width t(0.975, 3) se
    lo, hi = cluster_interval([62, 60, 58, 60], [100, 100, 100, 100])
    half = 3.182446305284263 * np.sqrt(32.0 / 3.0) / 400
    assert (lo, hi) == pytest.approx((0.6 - half, 0.6 + half))
    assert np.isnan(cluster_interval([3], [4])).all()
    assert np.isnan(cluster_interval([3, 0], [4, 0])).all()  # one cluster with trials
    # every cluster the same rate: no spread between clusters
    assert cluster_interval([9, 9, 9], [10, 10, 10]) == pytest.approx((0.9, 0.9))
    assert cluster_interval([0, 0], [5, 7]) == (0.0, 0.0)
    assert cluster_interval([5, 7], [5, 7]) == (1.0, 1.0)
    assert cluster_interval([10, 0], [10, 10]) == (0.0, 1.0)  # clipped to [0, 1]
    for bad in (([5], [4, 4]), ([-1, 2], [3, 3]), ([4, 2], [3, 3])):
        with pytest.raises(ValueError):
            cluster_interval(*bad)

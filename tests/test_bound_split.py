"""The bound with the split chosen per pair (``uncertain_objects.bound_split``): never
above the equal split's, never below Monte Carlo, on the degenerate catalogue and the
test suite's placements; its parts (layer-cake formula, certified heading intervals)
checked by hand.

Monte Carlo here uses the degenerate catalogue's own sampler (numpy's multivariate
normal by SVD, corners by hand) and shapely, independent of the library's code.
"""

import zlib

import numpy as np
import pytest
import shapely
from catalogue import CATALOGUE, DEGENERATE
from scipy import stats
from test_degenerate_catalogue import BOUND_NAMES, own_corners
from test_probability import _bound_cases

from uncertain_objects import UncertainBox, risk_bound, risk_terms
from uncertain_objects.bound_split import layered_bound
from uncertain_objects.boxes import box_corners
from uncertain_objects.heading_wedge import centred_interval_mass, certified_intervals
from uncertain_objects.probability import (
    collision_probability_bound,
    collision_probability_bounds,
)

N_MC = 20_000
GAPS = (0.05, 0.3, 1.0, 2.0)  # ego beyond the median box's side [m]


def _placements(box: UncertainBox):
    """4.5 x 2.0 m egos beside the median box, along its width and along its length,
    at the gaps of GAPS, the ego turned by 0 and 0.5 rad."""
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    out = []
    for axis, half in ((np.array([-s, c]), 0.5 * box.width),
                       (np.array([c, s]), 0.5 * box.length)):
        for gap in GAPS:
            for turn in (0.0, 0.5):
                centre = box.mean[:2] + (half + 1.2 + gap) * axis
                out.append(box_corners(centre[0], centre[1], box.yaw + turn, 4.5, 2.0))
    return out


@pytest.fixture(scope="module")
def catalogue_pairs():
    """(name, ego, box, Monte Carlo hits) over the degenerate catalogue and the
    16-object catalogue's objects with variance."""
    boxes = {**{n: DEGENERATE[n] for n in BOUND_NAMES},
             **{n: b for n, b in CATALOGUE.items() if np.trace(b.cov) > 0}}
    out = []
    for name, box in boxes.items():
        corners = own_corners(box, N_MC, seed=zlib.crc32(name.encode()))
        with np.errstate(invalid="ignore", over="ignore"):
            feet = shapely.polygons(np.where(np.isfinite(corners), corners, 0.0))
        for ego in _placements(box):
            out.append((name, ego, box, int(shapely.intersects(shapely.Polygon(ego),
                                                               feet).sum())))
    return out


def test_best_split_never_above_equal_nor_below_monte_carlo(catalogue_pairs):
    egos = [c[1] for c in catalogue_pairs]
    boxes = [c[2] for c in catalogue_pairs]
    k = np.array([c[3] for c in catalogue_pairs])
    best = collision_probability_bounds(egos, boxes)
    equal = collision_probability_bounds(egos, boxes, split="equal")
    assert np.all(best <= equal), [catalogue_pairs[i][0] for i in np.flatnonzero(best > equal)]
    alpha = 1e-3 / len(k)  # one-sided, Bonferroni over the placements
    lower = np.where(k > 0, stats.beta.ppf(alpha, np.maximum(k, 1), N_MC - k + 1), 0.0)
    bad = np.flatnonzero(best < lower)
    assert not bad.size, [(catalogue_pairs[i][0], best[i], k[i] / N_MC) for i in bad]
    # the choice matters: on the placements with a probability in [1e-3, 0.5] most
    # bounds are tighter than the equal split's
    mid = (k >= 20) & (k <= N_MC // 2)
    assert mid.sum() >= 50
    assert np.mean(best[mid] < equal[mid]) >= 0.5


@pytest.fixture(scope="module")
def suite_placements():
    return _bound_cases()


def test_best_split_on_the_suite_placements(suite_placements):
    """The 152 placements of test_probability: never above the equal split; the median
    bound over the Monte Carlo estimate is at most 5 (24.5 with the equal split, as
    measured by benchmarks/bound_tightness.py)."""
    egos = [c[0] for c in suite_placements]
    boxes = [c[1] for c in suite_placements]
    est = np.array([c[2] / c[3] for c in suite_placements])
    best = collision_probability_bounds(egos, boxes)
    equal = collision_probability_bounds(egos, boxes, split="equal")
    assert np.all(best <= equal)
    assert np.median(best / est) <= 5.0
    # batch and single agree
    for i in range(0, len(egos), 37):
        assert collision_probability_bound(egos[i], boxes[i]) == best[i]


def test_layered_bound_by_hand():
    # one layer: the product bound 1 - (1 - tau)(1 - lambda)
    tau, lam = np.array([[0.01]]), np.array([[0.02]])
    assert layered_bound(tau, lam)[0] == pytest.approx(1 - 0.99 * 0.98, rel=1e-14)
    # two layers, by the layer cake: P(miss) >= P(Q1) f1 + (P(Q2) - P(Q1)) f2
    tau = np.array([[0.01, 0.05]])
    lam = np.array([[0.3, 0.001]])
    miss = 0.7 * 0.99 + (0.999 - 0.7) * 0.95
    assert layered_bound(tau, lam)[0] == pytest.approx(1 - miss, rel=1e-12)
    # a position tail that falls along the chain is raised to the one before it
    assert layered_bound(np.array([[0.05, 0.01]]), lam)[0] == pytest.approx(
        layered_bound(np.array([[0.05, 0.05]]), lam)[0], rel=1e-14)
    # never above the best single layer's product bound
    rng = np.random.default_rng(5)
    for _ in range(50):
        tau = np.sort(rng.uniform(0, 0.5, (1, 6)), axis=1)
        lam = np.sort(rng.uniform(0, 0.5, (1, 6)), axis=1)[:, ::-1]
        single = 1 - (1 - tau) * (1 - lam)
        assert layered_bound(tau, lam)[0] <= single.min() + 1e-15


@pytest.mark.parametrize("name", ["from_pose_car", "from_pose_pedestrian", "heading_near_0",
                                  "singular_heading"])
def test_certified_intervals_hold_their_tails(name):
    box = CATALOGUE[name]
    m = box.mean[None][:, [5, 4]]
    S = box.cov[None][:, [5, 4]][:, :, [5, 4]]
    q = np.array([[0.3, 0.1, 1e-2, 1e-3, 1e-5, 1e-8]])
    phi_c, delta, tail = certified_intervals(m, S, q)
    assert np.all(np.diff(delta[0]) >= 0)  # nested along the row
    mass = centred_interval_mass(np.repeat(m, 6, 0), np.repeat(S, 6, 0),
                                 np.full(6, 2 * phi_c[0]), 2 * delta[0])
    assert np.all(tail[0] >= 1.0 - mass - 1e-15)
    # close to what was asked (the solver's interval where the approximation is poor)
    assert np.all(tail[0] <= 1.5 * q[0])


def test_risk_bound_with_the_best_split():
    obj = CATALOGUE["from_pose_car"]
    steps = [UncertainBox(obj.mean + [0.8 * t, 0, 0, 0, 0, 0], cov=obj.cov * (1 + 0.3 * t))
             for t in range(4)]
    x = 8.0 + 1.5 * np.arange(4)
    traj = box_corners(x, np.full(4, -3.5 + 3.6), 0.05, 4.5, 1.9)
    preds = [[b] for b in steps]
    terms = risk_terms(traj, preds, swept=False)
    best = risk_bound(traj, preds, swept=False)
    assert best == pytest.approx(min(1.0, sum(float(t.sum()) for t in terms)), rel=1e-12)
    assert 0 < best < risk_bound(traj, preds, swept=False, split="equal")
    with pytest.raises(ValueError, match="split"):
        risk_bound(traj, preds, split="area")
    with pytest.raises(ValueError, match="split"):
        collision_probability_bound(traj[0], obj, split=None)

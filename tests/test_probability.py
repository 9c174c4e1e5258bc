"""Collision probabilities: Monte Carlo against closed forms, bounds against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from catalogue import CATALOGUE
from scipy import stats

from uncertain_objects import (
    UncertainBox,
    UncertainBoxes,
    collision_probability,
    collision_probability_bound,
    confidence_hull,
    risk_bound,
    risk_bounds,
    sample_footprints,
)
from uncertain_objects.boxes import box_corners
from uncertain_objects.geometry import as_polygon, convex_hull_points, intersects_many
from uncertain_objects.probability import (
    P_MAX,
    clopper_pearson,
    collision_probability_bounds,
    risk_terms,
)

CAR = dict(length=4.5, width=1.9)


def test_clopper_pearson_by_hand():
    # k = 0: the upper limit solves (1 - p)^n = alpha / 2.
    lo, hi = clopper_pearson(0, 50)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 50), rel=1e-12)
    lo, hi = clopper_pearson(50, 50)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 50), rel=1e-12)


def test_intersects_many_agrees_with_shapely():
    rng = np.random.default_rng(61)
    box = UncertainBox.from_pose(0.0, 0.0, 0.4, 4.5, 1.9, 1.0, 1.0, 0.5, 0.5, 0.2)
    feet = sample_footprints(box, 1500, rng)
    for k in (3, 4, 12, 40):
        ego = as_polygon(convex_hull_points(rng.normal(size=(k, 2)) * 2 + [2.5, 1.0]))
        got = intersects_many(ego, feet)
        ref = np.array([shapely.Polygon(ego).intersects(shapely.Polygon(f)) for f in feet])
        np.testing.assert_array_equal(got, ref)
        assert 0 < ref.sum() < len(ref)


@pytest.mark.parametrize("ego, var, truth", [
    # l = 4 along x, w = 2; only x uncertain (std 1): the ego [5, 7] x [-1, 1] is met
    # iff 3 <= x <= 9, probability Phi(-3) - Phi(-9).
    ([[5, -1], [7, -1], [7, 1], [5, 1]], [1, 0, 0, 0, 0, 0], stats.norm.cdf(-3)),
    # Only y uncertain (std 0.5): the ego [-1, 1] x [2, 4] is met iff y >= 1: Phi(-2).
    ([[-1, 2], [1, 2], [1, 4], [-1, 4]], [0, 0.25, 0, 0, 0, 0], stats.norm.cdf(-2)),
])
def test_collision_probability_matches_closed_form(ego, var, truth):
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=var)
    n = 200_000
    r = collision_probability(ego, box, n_samples=n, rng=62, confidence=0.999)
    assert r.n == n
    assert abs(r.estimate - truth) <= 4 * np.sqrt(truth * (1 - truth) / n)
    assert r.low <= truth <= r.high


def test_collision_probability_extremes_and_seed():
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[0.1, 0.1, 0.01, 0.01, 0.01, 0])
    far = collision_probability([[50, 50], [52, 50], [52, 52], [50, 52]], box, 5000, rng=1)
    assert far.estimate == 0.0 and far.low == 0.0 and far.high < 1e-3
    around = collision_probability([[-60, -60], [60, -60], [60, 60], [-60, 60]], box, 5000, 1)
    assert around.estimate == 1.0 and around.high == 1.0
    ego = box.corners() + [3.5, 0.0]
    assert collision_probability(ego, box, 3000, rng=5) == collision_probability(ego, box, 3000,
                                                                                 rng=5)


def _ego_at(box: UncertainBox, direction: float, r: float, yaw: float, size: dict) -> np.ndarray:
    c = box.mean[:2] + r * np.array([np.cos(direction), np.sin(direction)])
    return box_corners(c[0], c[1], yaw, size["length"], size["width"])


def _extra_objects() -> list[UncertainBox]:
    rng = np.random.default_rng(63)
    a = rng.standard_normal((6, 6))
    corr = a @ a.T + 2 * np.eye(6)
    d = 1 / np.sqrt(np.diag(corr))
    std = np.array([0.6, 0.4, 0.1, 0.08, 0.2, 0.15])
    cov = corr * d[:, None] * d[None, :] * std[:, None] * std[None, :]
    return [
        UncertainBox.from_pose(0, 0, 0.3, 4.5, 1.9, std_x=0.5, std_y=0.3, std_yaw=0.1,
                               std_length=0.3, std_width=0.1),
        UncertainBox.from_pose(5, 5, -0.4, 12.0, 2.5, std_x=0.8, std_y=0.4, std_yaw=0.05,
                               std_length=1.0, std_width=0.2, label="Truck"),
        UncertainBox.from_pose(-5, 3, 1.2, 1.8, 0.7, std_x=0.3, std_y=0.3, std_yaw=0.3,
                               std_length=0.2, std_width=0.1, label="Cyclist"),
        UncertainBox([3.0, -2.0, np.log(4.2), np.log(1.8), np.sin(2.2), np.cos(2.2)], cov=cov),
    ]


def _bound_cases():
    """Ego boxes placed where the Monte Carlo collision probability is in [1e-3, 0.5].

    For each object, one set of footprints serves all its placements: along 8 directions
    a pilot bisection on the distance (on the first 4000 of 40,000 samples) aims at a probability
    of 0.2, 0.03 or 0.005 in turn, then all samples give the estimate.
    """
    rng = np.random.default_rng(64)
    objects = [b for b in CATALOGUE.values() if np.trace(b.cov) > 0] + _extra_objects()
    n_samples, n_pilot = 40_000, 4000
    cases = []
    for obj in objects:
        feet = sample_footprints(obj, n_samples, rng)
        half_diag = 0.5 * np.hypot(obj.length, obj.width)
        sigma = np.sqrt(np.linalg.eigvalsh(obj.cov[:2, :2]).max())
        reach = half_diag + 3.0 + 6.0 * sigma
        for k, direction in enumerate(rng.uniform(0, 2 * np.pi) + np.arange(8) * np.pi / 4):
            yaw = rng.uniform(-np.pi, np.pi)
            size = CAR if k % 2 == 0 else dict(length=2.0, width=1.0)
            target = (0.2, 0.03, 0.005)[k % 3]
            lo, hi = 0.0, min(reach, 60.0)
            for _ in range(7):
                mid = 0.5 * (lo + hi)
                ego = as_polygon(_ego_at(obj, direction, mid, yaw, size))
                if intersects_many(ego, feet[:n_pilot]).mean() > target:
                    lo = mid
                else:
                    hi = mid
            ego = as_polygon(_ego_at(obj, direction, 0.5 * (lo + hi), yaw, size))
            hits = int(intersects_many(ego, feet).sum())
            if 1e-3 <= hits / n_samples <= 0.5:
                cases.append((ego, obj, hits, n_samples))
    return cases


@pytest.fixture(scope="module")
def bound_cases():
    return _bound_cases()


def test_bound_is_never_below_the_monte_carlo_lower_limit(bound_cases):
    """Must-show 5: over >= 100 placements, bound >= the CP lower limit, Bonferroni."""
    m = len(bound_cases)
    assert m >= 100
    bounds = collision_probability_bounds([c[0] for c in bound_cases],
                                          [c[1] for c in bound_cases])
    k = np.array([c[2] for c in bound_cases])
    n = np.array([c[3] for c in bound_cases])
    alpha = 0.05 / m  # one-sided, Bonferroni over the cases
    lower = stats.beta.ppf(alpha, k, n - k + 1)
    assert np.all(bounds >= lower), np.flatnonzero(bounds < lower)
    assert np.all(bounds <= 1.0)
    # The single call is the batch's N=1 case.
    for ego, obj, _, _ in bound_cases[:: max(1, m // 8)]:
        i = next(i for i, c in enumerate(bound_cases) if c[0] is ego)
        assert collision_probability_bound(ego, obj) == bounds[i]


def test_bound_is_verified_by_the_public_hull(bound_cases):
    """The equal split's bound: the public hull at 1 - bound misses the ego; one a
    little larger (nested) meets it."""
    for ego, obj, _, _ in bound_cases[::10]:
        bound = collision_probability_bound(ego, obj, rtol=0.01, split="equal")
        if bound >= 1.0:
            continue
        ego_poly = shapely.Polygon(ego)
        assert ego_poly.distance(confidence_hull(obj, 1.0 - bound).polygon) > 0
        bigger = confidence_hull(obj, 1.0 - bound / 1.02)
        assert ego_poly.intersects(bigger.polygon)


def test_bound_special_cases():
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[1, 1, 0.01, 0.01, 0.01, 0.01])
    # Overlapping the median box: 1. Just beside it: at most the P_MIN hull misses it
    # (at tiny levels the one-sided extent quantile lies below the median extent).
    assert collision_probability_bound(box.corners() + [1.0, 0.0], box) == 1.0
    beside, above = box.corners() + [4.001, 0.0], box.corners() + [4.001, 3.0]
    assert collision_probability_bound(beside, box, split="equal") >= 1.0 - 1e-6
    assert collision_probability_bound(above, box, split="equal") > 0.5
    # the split chosen for the ego: tighter, and still above the truth (0.492 and 0.084
    # by 400,000 samples)
    assert 0.5 < collision_probability_bound(beside, box) < 0.99
    assert 0.09 < collision_probability_bound(above, box) < 0.5
    assert collision_probability_bound(box.corners() + [500.0, 0.0], box) == pytest.approx(
        1.0 - P_MAX, rel=1e-3)
    zero = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1])
    assert collision_probability_bound(zero.corners() + [4.01, 0.0], zero) < 1e-11


def test_bound_decreases_with_distance():
    box = CATALOGUE["from_pose_car"]
    bounds = [collision_probability_bound(_ego_at(box, 0.3, r, 0.0, CAR), box)
              for r in np.linspace(3.0, 9.0, 7)]
    assert all(b1 >= b2 for b1, b2 in zip(bounds, bounds[1:]))
    assert bounds[0] > 0.5 and bounds[-1] < 1e-6


def test_risk_bound_sums_terms_and_caps():
    boxes = UncertainBoxes.from_list([CATALOGUE["from_pose_car"], CATALOGUE["correlated_xy"]])
    obj = CATALOGUE["from_pose_car"]
    x = np.array([5.0, 8.0, 11.0])
    traj = box_corners(x, np.full(3, -3.5 + 2.6), 0.0, 4.5, 1.9)
    preds = [boxes, [obj], []]
    terms = risk_terms(traj, preds, swept=False)
    assert [len(t) for t in terms] == [2, 1, 0]
    by_hand = [collision_probability_bound(traj[0], boxes[0]),
               collision_probability_bound(traj[0], boxes[1]),
               collision_probability_bound(traj[1], obj)]
    np.testing.assert_allclose(np.concatenate(terms), by_hand, rtol=0, atol=0)
    assert risk_bound(traj, preds, swept=False) == pytest.approx(min(1.0, sum(by_hand)))
    near = box_corners(x, np.full(3, -3.5), 0.0, 4.5, 1.9)  # on top of the object
    assert risk_bound(near, [[obj]] * 3) == 1.0
    # The capped search stops early; its answer is still min(1, sum of all terms).
    beside = box_corners(x, np.full(3, -3.5 + 2.2), 0.0, 4.5, 1.9)
    full = sum(float(t.sum()) for t in risk_terms(beside, [boxes] * 3))
    assert full > 1.0 and risk_bound(beside, [boxes] * 3) == 1.0


def test_risk_bound_sweeps_between_samples():
    """A fast ego jumping past an object between samples: only the swept check sees it."""
    obj = UncertainBox.from_pose(10.0, 0.0, 0.0, 1.0, 1.0, 0.05, 0.05, 0.01, 0.01, 0.01)
    traj = box_corners(np.array([0.0, 20.0]), np.zeros(2), 0.0, 4.5, 1.9)
    assert risk_bound(traj, [[obj], [obj]], swept=False) < 1e-9
    assert risk_bound(traj, [[obj], [obj]], swept=True) == 1.0


def test_risk_bound_covers_monte_carlo_plan_risk():
    """P(any step collides), sampled with independent steps, stays below the bound."""
    rng = np.random.default_rng(65)
    obj0 = CATALOGUE["from_pose_car"]
    steps = [UncertainBox(obj0.mean + [0.8 * t, 0, 0, 0, 0, 0], cov=obj0.cov * (1 + 0.3 * t))
             for t in range(5)]
    x = 8.0 + 1.5 * np.arange(5)
    traj = box_corners(x, np.full(5, -3.5 + 4.4), 0.05, 4.5, 1.9)
    n = 40_000
    any_hit = np.zeros(n, dtype=bool)
    for t in range(5):
        any_hit |= intersects_many(as_polygon(traj[t]), sample_footprints(steps[t], n, rng))
    k = int(any_hit.sum())
    assert 1e-4 < k / n < 0.5
    lower = stats.beta.ppf(0.001, k, n - k + 1)
    bound = risk_bound(traj, [[b] for b in steps], swept=False)
    assert lower <= bound < 1.0


@pytest.mark.parametrize("ego", [
    [[0, 0], [1, 1], [2, 2]],
    [[0, 0], [1, 0]],
    [[0, 0], [1, 0], [np.nan, 1]],
    [[0, 0], [2, 0], [2, 0], [0, 0]],
])
def test_degenerate_ego_is_refused(ego):
    box = CATALOGUE["from_pose_car"]
    with pytest.raises(ValueError, match="ego"):
        collision_probability(ego, box, 100, rng=0)
    with pytest.raises(ValueError, match="ego"):
        collision_probability_bound(ego, box)
    good = box.corners() + [10, 0]
    with pytest.raises(ValueError, match=r"ego_trajectory\[1\]"):
        risk_bound([good, ego], [[box], [box]], swept=False)


def test_bad_arguments():
    box = CATALOGUE["from_pose_car"]
    ego = box.corners() + [10, 0]
    with pytest.raises(ValueError, match="n_samples"):
        collision_probability(ego, box, 0)
    with pytest.raises(ValueError, match="box"):
        collision_probability(ego, "car")
    with pytest.raises(ValueError, match="rtol"):
        collision_probability_bound(ego, box, rtol=0)
    with pytest.raises(ValueError, match="predictions"):
        risk_bound([ego, ego], [[box]])
    with pytest.raises(ValueError, match=r"predictions\[0\]"):
        risk_bound([ego], [[ego]])


def _plans(rng, n, steps):
    """n straight plans of a 4.5 x 1.9 m ego at random lateral offsets and speeds."""
    out = []
    for _ in range(n):
        x = rng.uniform(-5, 15) + rng.uniform(0, 6) * np.arange(steps)
        y = np.full(steps, rng.uniform(-6, 6))
        out.append(box_corners(x, y, rng.uniform(-0.2, 0.2), 4.5, 1.9))
    return out


def test_risk_bounds_equal_one_risk_bound_per_plan():
    """Hard cases among the objects (singular, zero and huge variances, correlated
    groups, one object that the median box already overlaps, an empty step) and plans
    from well clear to touching: every plan's entry is its own ``risk_bound``, for both
    splits and with and without sweeping."""
    rng = np.random.default_rng(71)
    names = ["zero_variance", "singular_heading", "correlated_xy", "full_cov_cross_group",
             "from_pose_car", "from_pose_pedestrian", "huge_variance", "heading_near_0"]
    objs = [CATALOGUE[k] for k in names]
    steps = 4
    preds = [[objs[(t + k) % len(objs)] for k in range(3 + t % 2)] for t in range(steps - 1)]
    preds.append([])
    plans = _plans(rng, 12, steps)
    plans.append(box_corners(np.full(steps, 14.0), np.full(steps, -3.5), 2.5, 4.5, 1.9))
    for split in ("best", "equal"):
        for swept in (True, False):
            many = risk_bounds(plans, preds, swept=swept, split=split)
            one = np.array([risk_bound(p, preds, swept=swept, split=split) for p in plans])
            # the same per-pair searches; only the order of the sums differs
            np.testing.assert_allclose(many, one, rtol=1e-12, atol=0)
    assert many[-1] == 1.0  # the plan standing on the car's median box
    assert 0.0 < many.min() < 1e-3 and np.ptp(many) > 0.5  # the plans differ


def test_risk_bounds_edges():
    box = CATALOGUE["from_pose_car"]
    ego = box.corners() + [30, 0]
    assert risk_bounds([], [[box]]).shape == (0,)
    np.testing.assert_array_equal(risk_bounds([[ego], [ego]], [[]]), [0.0, 0.0])
    with pytest.raises(ValueError, match=r"ego_trajectories\[1\]"):
        risk_bounds([[ego], [ego, ego]], [[box]])
    with pytest.raises(ValueError, match="rtol"):
        risk_bounds([[ego]], [[box]], rtol=-1)


def test_swept_sets_by_batch_are_the_per_pair_hulls_to_the_bit():
    """The batch path of the swept ego sets (one shapely call, each hull started at its
    lexicographically smallest vertex) gives the very vertices of
    ``swept_polygon`` pair by pair: pure translations along the heading (collinear
    edges), standing still (both footprints equal), turns, footprints given clockwise,
    and a footprint with a repeated vertex, which only the per-pair path normalises."""
    from uncertain_objects.geometry import swept_polygon
    from uncertain_objects.probability import _swept_batch, _trajectory_sets

    rng = np.random.default_rng(12)

    def per_pair(tr):
        foot = [as_polygon(e) for e in tr]
        return [swept_polygon(foot[t], foot[t + 1]) for t in range(len(foot) - 1)] + [foot[-1]]

    t = np.arange(6.0)
    cases = [box_corners(5 * t, np.zeros(6), 0.0, 4.5, 1.9),  # straight ahead
             box_corners(np.full(6, 3.0), np.full(6, 1.0), 0.3, 4.5, 1.9),  # standing
             box_corners(5 * t, 0.1 * t ** 2, 0.05 * t, 4.5, 1.9)]  # turning
    cases += [box_corners(np.cumsum(rng.uniform(0, 6, 6)), rng.normal(0, 0.5, 6),
                          rng.normal(0, 0.4, 6), 4.5, 1.9) for _ in range(30)]
    for tr in cases:
        for given in (tr, tr[:, ::-1]):
            fast = _swept_batch(given)
            assert fast is not None
            ref = per_pair(given)
            assert len(fast) == len(ref)
            for a, b in zip(fast, ref):
                np.testing.assert_array_equal(a, b)
    repeated = np.concatenate([cases[0], cases[0][:, :1]], axis=1)  # (T, 5, 2)
    assert _swept_batch(repeated) is None
    for a, b in zip(_trajectory_sets(repeated, True), per_pair(repeated)):
        np.testing.assert_array_equal(a, b)

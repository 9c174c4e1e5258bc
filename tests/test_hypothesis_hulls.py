"""Property tests that draw the inputs where guarantees break first, on purpose:
covariances of every rank 0-6 (``A A'`` with A of rank r) and of wildly different
scales, heading means of every magnitude including 0, heading variance along or across
the mean direction only. The joint hull's coverage and the bound are checked against
Monte Carlo with tolerances from the sample sizes (one-sided, level 1e-6 per example,
so over all examples a false alarm has probability below 1e-3)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats
from test_degenerate_catalogue import own_corners

from uncertain_objects import UncertainBox, confidence_hull
from uncertain_objects.boxes import box_corners
from uncertain_objects.geometry import as_polygon, intersects_many
from uncertain_objects.probability import collision_probability_bound

ALPHA = 1e-6


@st.composite
def degenerate_boxes(draw):
    """An UncertainBox with a covariance of drawn rank and scales and a heading mean of
    drawn magnitude (exactly 0 among them), optionally with heading variance only
    along (radial) or only across (tangential) the mean direction."""
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    rank = draw(st.integers(0, 6))
    log_scale = draw(st.lists(st.floats(-8.0, 0.0), min_size=3, max_size=3))
    scale = 10.0 ** np.repeat(np.array(log_scale), 2) * np.array([1, 1, 0.2, 0.2, 1, 1])
    a = rng.standard_normal((6, rank)) * scale[:, None]
    cov = a @ a.T
    radius = draw(st.one_of(st.just(0.0), st.floats(-300.0, 0.2).map(lambda e: 10.0 ** e)))
    angle = draw(st.floats(-np.pi, np.pi))
    mean = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), np.log(rng.uniform(0.3, 12)),
                     np.log(rng.uniform(0.2, 3)), radius * np.sin(angle), radius * np.cos(angle)])
    form = draw(st.sampled_from(["any", "radial", "tangential"]))
    if form != "any":
        d = angle if form == "radial" else angle + 0.5 * np.pi
        u = np.array([np.sin(d), np.cos(d)])
        cov[4:, :] = cov[:, 4:] = 0.0
        cov[4:, 4:] = draw(st.floats(1e-6, 2.0)) * np.outer(u, u)
    return UncertainBox(mean, cov=cov)


@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(box=degenerate_boxes(), p=st.sampled_from([0.5, 0.9, 0.99]))
def test_joint_coverage_on_degenerate_draws(box, p):
    n = 400
    hull = confidence_hull(box, p)
    assert np.isfinite(hull.vertices).all()
    k = int(hull.contains(own_corners(box, n, seed=1)).sum())
    # a deficit this large has probability below ALPHA if the coverage is p
    assert stats.binom.cdf(k, n, p) >= ALPHA, (k, n, p)


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(box=degenerate_boxes(), gap=st.floats(-0.5, 3.0), side=st.floats(-np.pi, np.pi))
def test_bound_on_degenerate_draws(box, gap, side):
    n = 1000
    direction = box.yaw + side
    reach = 0.5 * np.hypot(box.length, box.width) + 1.0 + gap
    c = box.mean[:2] + reach * np.array([np.cos(direction), np.sin(direction)])
    ego = as_polygon(box_corners(c[0], c[1], direction, 2.0, 2.0))
    bound = collision_probability_bound(ego, box)
    corners = own_corners(box, n, seed=2)
    finite = np.isfinite(corners).all(axis=(1, 2))
    k = int(intersects_many(ego, np.where(finite[:, None, None], corners, 1e9)).sum())
    lower = stats.beta.ppf(ALPHA, k, n - k + 1) if k else 0.0
    assert lower <= bound <= 1.0, (bound, k / n)

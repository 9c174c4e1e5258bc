"""Calibration: variance scales by maximum likelihood, conformal levels, persistence.

Synthetic detections with known miscalibration: each object has a true covariance
(varied, correlated within and across groups); its true parameters are drawn from
N(mean, true_cov) and the detection *reports* ``factor * true_cov``. The fitted scale
must then be ``1 / factor``.
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uncertain_objects.boxes import UncertainBoxes, box_corners
from uncertain_objects.calibration import (
    FORMAT_VERSION,
    Calibrator,
    ClassCalibration,
    conformal_level,
    fit_variance_scales,
    min_calibration_size,
    scale_covariances,
    true_parameters,
)
from uncertain_objects.hull import confidence_hull, confidence_hulls
from uncertain_objects.matching import match_boxes
from uncertain_objects.variance_scales import _heading_terms, _log_g

FACTORS = (0.5, 2.0)


def synthetic(n, rng, factor=1.0, labels=("Car",)):
    """Detections (means, reported covs), true params, true covariance factors."""
    ang = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(0.8, 1.0, n)  # network (sin, cos) means lie inside the circle
    mean = np.column_stack([
        rng.uniform(-40, 40, n), rng.uniform(-20, 20, n),
        np.log(rng.uniform(3.8, 5.0, n)), np.log(rng.uniform(1.6, 2.0, n)),
        r * np.sin(2 * ang), r * np.cos(2 * ang)])
    std = np.column_stack([rng.uniform(0.1, 0.8, (n, 2)), rng.uniform(0.02, 0.08, (n, 2)),
                           rng.uniform(0.03, 0.25, (n, 2))])
    # Mixing matrix near the identity: correlated within and across groups.
    A = std[:, :, None] * (np.eye(6) + 0.3 * rng.standard_normal((n, 6, 6)))
    true_cov = A @ np.swapaxes(A, 1, 2)
    truth = mean + np.einsum("kij,kj->ki", A, rng.standard_normal((n, 6)))
    lab = [labels[i % len(labels)] for i in range(n)]
    return UncertainBoxes(mean, cov=factor * true_cov, labels=lab), truth


# --------------------------------------------------------------------------- truth


def test_true_parameters_from_corners_either_order_and_from_params():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-10, 10, (2, 50))
    yaw = rng.uniform(-np.pi, np.pi, 50)
    l, w = rng.uniform(2, 5, 50), rng.uniform(0.5, 1.9, 50)
    corners = box_corners(x, y, yaw, l, w)
    for c in (corners, corners[:, ::-1], np.roll(corners, 1, axis=1)):
        p, back = true_parameters(c)
        np.testing.assert_allclose(p[:, :2], np.column_stack([x, y]), atol=1e-12)
        np.testing.assert_allclose(np.exp(p[:, 2:4]), np.column_stack([l, w]), rtol=1e-12)
        np.testing.assert_allclose(p[:, 4:], np.column_stack([np.sin(2 * yaw),
                                                              np.cos(2 * yaw)]), atol=1e-12)
        assert back is c
    # Parameter vectors: (sin, cos) off the circle and l < w come back canonical.
    vec = np.column_stack([x, y, np.log(w), np.log(l), 0.5 * np.sin(2 * yaw),
                           0.5 * np.cos(2 * yaw)])
    p, c = true_parameters(vec)
    np.testing.assert_allclose(np.exp(p[:, 2:4]), np.column_stack([l, w]), rtol=1e-12)
    np.testing.assert_allclose(p[:, 4:], -np.column_stack([np.sin(2 * yaw),
                                                           np.cos(2 * yaw)]), atol=1e-12)
    np.testing.assert_allclose(np.hypot(p[:, 4], p[:, 5]), 1.0)
    assert c.shape == (50, 4, 2)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((3, 5)), "shape"),
    (np.array([[[0, 0], [2, 0], [2, 1], [0, 1.5]]], dtype=float), r"true_corners\[0\]"),
    (np.array([[[0, 0], [2, 0], [3, 1], [1, 1]]], dtype=float), r"true_corners\[0\]"),
    (np.array([[[0, 0], [0, 0], [0, 0], [0, 0]]], dtype=float), r"true_corners\[0\]"),
    (np.array([[[0, 0], [2, 0], [2, np.nan], [0, 1]]]), "finite"),
])
def test_true_parameters_rejects_bad_footprints(bad, match):
    with pytest.raises(ValueError, match=match):
        true_parameters(bad)


# --------------------------------------------------------------------------- step 1


@pytest.mark.parametrize("factor", FACTORS)
def test_scale_recovers_inverse_miscalibration(factor):
    n = 3000
    rng = np.random.default_rng(100 + int(10 * factor))
    boxes, truth = synthetic(n, rng, factor)
    fit = fit_variance_scales(boxes.mean, boxes.cov, truth)
    got = np.array(fit.scales) * factor  # 1 when the inverse factor is recovered
    se = np.array(fit.scale_se) * factor
    print(f"factor {factor}: fitted scale * factor = {np.round(got, 4)}, se {np.round(se, 4)}")
    assert fit.n_used == (n, n, n)
    # 10 % is >= 3.8 standard errors at n = 3000 (se(log s) = 1/sqrt(n) for d = 2,
    # about sqrt(2/n) for the heading, whose angle is one observed dimension).
    assert np.all(np.abs(got - 1.0) < 0.10)
    assert np.all(np.abs(got - 1.0) < 4.0 * se)


def test_scale_standard_error_matches_the_spread_over_replications():
    reps, n = 40, 200
    rng = np.random.default_rng(5)
    logs, ses = [], []
    for _ in range(reps):
        boxes, truth = synthetic(n, rng)
        fit = fit_variance_scales(boxes.mean, boxes.cov, truth)
        logs.append(np.log(fit.scales))
        ses.append(np.array(fit.scale_se) / np.array(fit.scales))
    spread = np.std(logs, axis=0, ddof=1)
    claimed = np.mean(ses, axis=0)
    # The sample SD of 40 values has relative SE 1/sqrt(2 * 39) = 11 %: allow 3 of them.
    assert np.all(np.abs(spread / claimed - 1.0) < 0.34), (spread, claimed)
    # And the estimates centre on 1 (mean of 40 within 3 SE of the mean).
    assert np.all(np.abs(np.mean(logs, axis=0)) < 3 * claimed / math.sqrt(reps) + 0.01)


def test_naive_unit_circle_gaussian_would_halve_heading_scale():
    """Why the heading uses the projected normal: with the mean on the circle and small
    variance the true point carries only tangential information."""
    rng = np.random.default_rng(11)
    n = 2000
    ang = rng.uniform(-np.pi, np.pi, n)
    mu = np.column_stack([np.sin(ang), np.cos(ang)])
    sd = 0.05
    draw = mu + sd * rng.standard_normal((n, 2))
    unit = draw / np.linalg.norm(draw, axis=1, keepdims=True)
    naive = np.mean(np.sum((unit - mu) ** 2, axis=1) / sd**2) / 2
    assert abs(naive - 0.5) < 0.05
    mean = np.column_stack([np.zeros((n, 2)), np.full(n, 1.4), np.full(n, 0.6), mu])
    cov = np.tile(np.diag([0.1, 0.1, 0.01, 0.01, sd**2, sd**2]), (n, 1, 1))
    truth = np.column_stack([mean[:, :4], draw])
    s = fit_variance_scales(mean, cov, truth).scales[2]
    assert abs(s - 1.0) < 4 * math.sqrt(2 / n)


def test_singular_group_covariances():
    rng = np.random.default_rng(3)
    n = 3000
    boxes, truth = synthetic(n, rng)
    mean, cov = boxes.mean.copy(), boxes.cov.copy()
    k = n // 3
    # Group a: zero variance in position and heading -> those objects drop out there.
    cov[:k, :2, :] = cov[:k, :, :2] = 0.0
    cov[:k, 4:, :] = cov[:k, :, 4:] = 0.0
    # Group b: rank-one heading (the linearised form: along the tangent of the circle).
    b = slice(k, 2 * k)
    ang = np.arctan2(mean[b, 4], mean[b, 5])
    tangent = np.column_stack([np.cos(ang), -np.sin(ang)])
    sig = rng.uniform(0.05, 0.2, k)
    cov[b, 4:, 4:] = sig[:, None, None] ** 2 * tangent[:, :, None] * tangent[:, None, :]
    cov[b, 4:, :4] = cov[b, :4, 4:] = 0.0
    truth[b, 4:] = mean[b, 4:] + (sig * rng.standard_normal(k))[:, None] * tangent
    fit = fit_variance_scales(mean, cov, truth)
    assert fit.n_used[0] == n - k and fit.n_used[1] == n
    assert n - k - 20 <= fit.n_used[2] <= n - k  # a rank-one truth may miss its segment
    assert np.all(np.isfinite(fit.scales))
    assert np.all(np.abs(np.array(fit.scales) - 1.0) < 4 * np.array(fit.scale_se))
    # All-zero variance: no information anywhere, scale 1 with infinite SE.
    z = fit_variance_scales(mean[:5], np.zeros((5, 6, 6)), truth[:5])
    assert z.scales == (1.0, 1.0, 1.0) and z.n_used == (0, 0, 0)
    assert all(math.isinf(v) for v in z.scale_se)


def test_near_square_truth_uses_the_representation_nearer_the_detection():
    # A near-square object: detected 1.0 x 0.98 at heading 0; the truth, 0.99 x 1.0 at
    # heading 0, is canonical as 1.0 x 0.99 at 90 degrees, which would put the heading
    # residual at the far side of the circle.
    mean = np.array([[0.0, 0.0, np.log(1.0), np.log(0.98), 0.0, 1.0]] * 2)
    cov = np.tile(np.eye(6) * 1e-2, (2, 1, 1))
    truth = box_corners(0.0, 0.0, 0.0, np.array([0.99, 0.99]), 1.0)
    assert true_parameters(truth)[0][0, 5] == pytest.approx(-1.0)
    fit = fit_variance_scales(mean, cov, truth)
    assert fit.scales[2] < 0.01 and fit.scales[1] < 0.05


def test_scale_covariances_blocks_and_psd():
    rng = np.random.default_rng(4)
    boxes, _ = synthetic(20, rng)
    s = np.array([0.5, 2.0, 3.0])
    out = scale_covariances(boxes.cov, s)
    groups = [slice(0, 2), slice(2, 4), slice(4, 6)]
    for i, gi in enumerate(groups):
        for j, gj in enumerate(groups):
            np.testing.assert_allclose(out[:, gi, gj], boxes.cov[:, gi, gj]
                                       * math.sqrt(s[i] * s[j]), rtol=1e-12)
    assert np.linalg.eigvalsh(out).min() > -1e-12
    per_box = scale_covariances(boxes.cov, np.tile(s, (20, 1)))
    np.testing.assert_array_equal(per_box, out)
    with pytest.raises(ValueError, match="scales"):
        scale_covariances(boxes.cov, [1.0, -1.0, 1.0])


# --------------------------------------------------------------------------- step 2


def test_conformal_level_rank_and_small_n():
    scores = np.random.default_rng(0).permutation(np.arange(1, 100) / 100)  # n = 99
    assert conformal_level(scores, 0.9) == 0.9   # ceil(100 * 0.9) = 90th smallest
    assert conformal_level(scores, 0.5) == 0.5
    assert conformal_level(scores, 0.99) == 0.99
    assert [min_calibration_size(p) for p in (0.5, 0.9, 0.95, 0.99)] == [1, 9, 19, 99]
    for p in (0.5, 0.9, 0.95, 0.99):
        n = min_calibration_size(p)
        conformal_level(np.linspace(0.1, 0.9, n), p)
        with pytest.raises(ValueError, match=f"n={n - 1} .*too few.*need n >= {n}"):
            conformal_level(np.linspace(0.1, 0.9, n - 1), p)
    with pytest.raises(ValueError, match="p"):
        conformal_level(scores, 1.0)


def test_fit_refuses_too_few_detections_for_the_level():
    boxes, truth = synthetic(18, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n=18 .*too few for p=0.95.*need n >= 19"):
        Calibrator.fit(boxes, truth, p_levels=(0.9, 0.95))


# --------------------------------------------------------------------------- persistence


def _hand_built():
    pooled = ClassCalibration("*", 30, (2.0, 0.5, 1.25), (0.1, 0.05, math.inf), (30, 30, 0),
                              tuple(np.linspace(0.1, 0.99, 30).tolist()))
    car = ClassCalibration("Car", 25, (2.1, 0.4, 1.0 / 3.0), (0.1, 0.02, 0.3), (25, 25, 25),
                           tuple(np.sort(np.random.default_rng(1).uniform(size=25)).tolist()))
    return Calibrator(pooled, (car,), (("Cyclist", 5, "n=5 < 19"),), (0.5, 0.9), 20)


def test_save_load_round_trip_is_exact(tmp_path):
    cal = _hand_built()
    path = tmp_path / "calib.json"
    cal.save(path)
    back = Calibrator.load(path)
    assert back == cal
    assert back.to_json() == cal.to_json()
    assert json.loads(path.read_text())["version"] == FORMAT_VERSION


def test_load_refuses_unknown_version_and_format(tmp_path):
    d = json.loads(_hand_built().to_json())
    path = tmp_path / "c.json"
    path.write_text(json.dumps({**d, "version": FORMAT_VERSION + 1}))
    with pytest.raises(ValueError, match=f"version {FORMAT_VERSION + 1}.*not supported"):
        Calibrator.load(path)
    path.write_text(json.dumps({**d, "format": "something.else"}))
    with pytest.raises(ValueError, match="format"):
        Calibrator.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="JSON"):
        Calibrator.load(path)
    del d["pooled"]
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="malformed"):
        Calibrator.load(path)


def test_apply_scales_by_class_and_agrees_with_single_boxes():
    cal = _hand_built()
    rng = np.random.default_rng(2)
    boxes, _ = synthetic(6, rng, labels=("Car", "Cyclist", "Truck"))
    boxes = UncertainBoxes(boxes.mean, cov=boxes.cov, labels=boxes.labels,
                           var_epistemic=boxes.var * 0.25, var_aleatoric=boxes.var * 0.75)
    out = cal.apply(boxes)
    for i, b in enumerate(boxes):
        s = cal.scales(b.label)
        assert s == ((2.1, 0.4, 1.0 / 3.0) if b.label == "Car" else (2.0, 0.5, 1.25))
        np.testing.assert_allclose(out.cov[i], scale_covariances(b.cov, s), rtol=1e-12)
        single = cal.apply(b)
        np.testing.assert_allclose(single.cov, out.cov[i], rtol=1e-12)
        np.testing.assert_allclose(single.var_epistemic + single.var_aleatoric, single.var,
                                   rtol=1e-10)
    np.testing.assert_array_equal(out.mean, boxes.mean)
    assert out.labels == boxes.labels
    np.testing.assert_allclose(out.var_epistemic + out.var_aleatoric, out.var, rtol=1e-10)


def test_summary_records_sources_and_levels():
    s = _hand_built().summary()
    assert s["classes"]["Car"]["source"] == "own"
    assert s["classes"]["Cyclist"]["source"] == "pooled"
    assert s["classes"]["Cyclist"]["reason"] == "n=5 < 19"
    assert s["classes"]["Cyclist"]["n"] == 5
    assert s["pooled"]["scales"] == {"position": 2.0, "extent": 0.5, "heading": 1.25}
    car = _hand_built().classes[0]
    assert s["classes"]["Car"]["levels"]["0.9"] == car.scores[23]  # ceil(26 * 0.9) = 24th
    assert s["classes"]["Cyclist"]["levels"] == s["pooled"]["levels"]
    json.dumps(s)


def _projected_normal_density(mu, S, theta):
    """The heading likelihood's density of the angle of N(mu, S) at angles theta."""
    u = np.column_stack([np.sin(theta), np.cos(theta)])  # (sin 2phi, cos 2phi) order
    k = len(theta)
    C, D, _, _ = _heading_terms(np.tile(mu, (k, 1)), np.tile(S, (k, 1, 1)), u)
    A = np.einsum("ki,ij,kj->k", u, np.linalg.inv(S), u)
    return np.exp(-C / 2 + _log_g(D)) / (2 * np.pi * np.sqrt(np.linalg.det(S)) * A)


@pytest.mark.parametrize("mu, S", [
    ([0.9, 0.2], [[0.01, 0.004], [0.004, 0.02]]),   # concentrated
    ([0.6, 0.5], [[0.3, 0.1], [0.1, 0.2]]),         # wide, skewed
    ([0.05, -0.02], [[0.5, -0.2], [-0.2, 0.4]]),    # ellipse holds the origin
])
def test_heading_likelihood_is_the_projected_normal(mu, S):
    mu, S = np.array(mu), np.array(S)
    grid = np.linspace(-np.pi, np.pi, 20001)
    dens = _projected_normal_density(mu, S, grid)
    assert abs(np.trapezoid(dens, grid) - 1.0) < 1e-6
    n, bins = 200_000, 24
    x = np.random.default_rng(8).multivariate_normal(mu, S, n)
    counts, edges = np.histogram(np.arctan2(x[:, 0], x[:, 1]), bins=bins, range=(-np.pi, np.pi))
    prob = np.array([np.trapezoid(dens[(grid >= a) & (grid <= b)], grid[(grid >= a) & (grid <= b)])
                     for a, b in zip(edges[:-1], edges[1:])])
    se = np.sqrt(prob * (1 - prob) / n)
    # Bonferroni over bins: 4 SE each; the bin integrals are exact to ~1e-5.
    assert np.all(np.abs(counts / n - prob) < 4 * se + 2e-5)


def test_log_g_is_continuous_across_its_branches():
    for edge in (-30.0, 5.0):
        lo, hi = _log_g(np.array([edge - 1e-9, edge + 1e-9]))
        assert abs(lo - hi) < 1e-6
    assert np.all(np.isfinite(_log_g(np.array([-1e8, -1e3, 0.0, 50.0, 1e3]))))


def test_conformal_level_holds_marginally_over_calibration_sets():
    """Continuous scores: P(fresh score <= level) = k / (n + 1) exactly, k = ceil((n+1)p)."""
    rng = np.random.default_rng(9)
    reps = 4000
    for n, p in ((19, 0.95), (30, 0.9), (200, 0.9)):
        k = math.ceil((n + 1) * p)
        u = rng.uniform(size=(reps, n))  # uniform scores: the level is its own coverage
        levels = np.array([conformal_level(row, p) for row in u])
        want = k / (n + 1)
        se = math.sqrt(k * (n + 1 - k) / ((n + 1) ** 2 * (n + 2)) / reps)  # Beta(k, n+1-k)
        assert want >= p
        assert abs(levels.mean() - want) < 4 * se
# --------------------------------------------------------------------------- end to end

N_CAL, N_TEST = 1000, 2000


@pytest.fixture(scope="module", params=FACTORS)
def calibrated(request):
    factor = request.param
    rng = np.random.default_rng(int(1000 * factor))
    boxes, truth = synthetic(N_CAL, rng, factor)
    cal = Calibrator.fit(boxes, truth, p_levels=(0.5, 0.9, 0.95))
    test_boxes, test_truth = synthetic(N_TEST, rng, factor)
    return factor, cal, test_boxes, true_parameters(test_truth)[1]


@pytest.mark.parametrize("p", [0.9, 0.95])
def test_calibrated_hulls_cover_fresh_detections_at_nominal(calibrated, p):
    factor, cal, boxes, corners = calibrated
    np.testing.assert_allclose(np.array(cal.scales("Car")) * factor, 1.0, atol=0.1)
    hulls = cal.hulls(boxes, p)
    cover = np.mean([h.contains(c) for h, c in zip(hulls, corners)])
    raw = np.mean([h.contains(c) for h, c in zip(confidence_hulls(boxes, p), corners)])
    scaled = np.mean([h.contains(c) for h, c in
                      zip(confidence_hulls(cal.apply(boxes), p), corners)])
    # Coverage given the calibration set is Beta(k, n + 1 - k), k = ceil((n+1)p), SD about
    # sqrt(p(1-p)/(n+2)); the held-out fraction adds binomial noise p(1-p)/n_test.
    sd = math.sqrt(p * (1 - p) * (1 / (N_CAL + 2) + 1 / N_TEST))
    print(f"factor {factor} p {p}: uncalibrated {raw:.4f}, scaled only {scaled:.4f}, "
          f"calibrated {cover:.4f} at level {cal.level(p):.4f} (sd {sd:.4f})")
    assert all(h.p == p and h.level == cal.level(p) for h in hulls)
    assert cover >= p - 3 * sd
    assert cover <= p + 1 / (N_CAL + 1) + 3 * sd


def test_hull_of_one_box_is_the_batch_row(calibrated):
    _, cal, boxes, _ = calibrated
    batch = cal.hulls(boxes[:8], 0.9)
    for i in (0, 7):
        one = cal.hull(boxes[i], 0.9)
        np.testing.assert_array_equal(one.vertices, batch[i].vertices)
        ref = confidence_hull(cal.apply(boxes[i]), cal.level(0.9, "Car"))
        np.testing.assert_array_equal(one.vertices, ref.vertices)


def test_fit_round_trips_through_json(calibrated, tmp_path):
    _, cal, _, _ = calibrated
    cal.save(tmp_path / "c.json")
    assert Calibrator.load(tmp_path / "c.json") == cal


def test_per_class_fit_and_pooled_fallback():
    rng = np.random.default_rng(21)
    cars, car_truth = synthetic(300, rng, 0.5, labels=("Car",))
    peds, ped_truth = synthetic(300, rng, 2.0, labels=("Pedestrian",))
    cycs, cyc_truth = synthetic(30, rng, 1.0, labels=("Cyclist",))
    boxes = UncertainBoxes(np.concatenate([cars.mean, peds.mean, cycs.mean]),
                           cov=np.concatenate([cars.cov, peds.cov, cycs.cov]),
                           labels=cars.labels + peds.labels + cycs.labels)
    truth = np.concatenate([car_truth, ped_truth, cyc_truth])
    cal = Calibrator.fit(list(boxes), truth, p_levels=(0.9,), min_samples=50)
    s = cal.summary()
    assert s["classes"]["Car"]["source"] == "own" and s["classes"]["Car"]["n"] == 300
    assert s["classes"]["Cyclist"]["source"] == "pooled"
    assert "n=30 < 50" in s["classes"]["Cyclist"]["reason"]
    for label, inv in (("Car", 2.0), ("Pedestrian", 0.5)):
        c = cal.for_label(label)
        assert np.all(np.abs(np.log(np.array(c.scales) / inv)) < 4 * np.array(c.scale_se)
                      / np.array(c.scales))
    assert cal.scales("Cyclist") == cal.pooled.scales == cal.scales("Truck")
    assert all(0.5 < v < 2.0 for v in cal.pooled.scales)
    assert cal.pooled.n == 630
    # Too few for a level asked at run time, and a level that would be 1.
    with pytest.raises(ValueError, match="too few"):
        ClassCalibration("x", 5, (1, 1, 1), (1, 1, 1), (5, 5, 5), (0.1,) * 5).level(0.9)
    stuck = Calibrator(ClassCalibration("*", 9, (1, 1, 1), (1, 1, 1), (9, 9, 9),
                                        (0.1,) * 8 + (1.0,)))
    with pytest.raises(ValueError, match="level for p=0.9"):
        stuck.level(0.9, "Car")


@pytest.mark.parametrize("change, match", [
    (dict(true_corners=np.zeros((5, 6))), "true_corners must have 60 rows"),
    (dict(labels=["Car"] * 59), "labels"),
    (dict(labels="Car"), "labels"),
    (dict(labels=[1] * 60), "labels"),
    (dict(p_levels=(0.9, 1.0)), "p_levels"),
    (dict(p_levels=()), "p_levels"),
    (dict(min_samples=0), "min_samples"),
    (dict(boxes=[1, 2]), r"boxes\[0\]"),
    (dict(boxes="boxes"), "boxes"),
])
def test_fit_bad_input_names_the_field(change, match):
    boxes, truth = synthetic(60, np.random.default_rng(0))
    args = dict(boxes=boxes, true_corners=truth, p_levels=(0.9,))
    args.update(change)
    with pytest.raises(ValueError, match=match):
        Calibrator.fit(**args)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=300), st.floats(0.01, 0.99))
def test_conformal_level_is_an_order_statistic(scores, p):
    n = len(scores)
    k = math.ceil((n + 1) * p - 1e-9)
    if k > n:
        with pytest.raises(ValueError, match="too few"):
            conformal_level(scores, p)
        return
    q = conformal_level(scores, p)
    assert q in scores
    assert sum(s <= q for s in scores) >= k
    assert sum(s < q for s in scores) < k


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.floats(1e-3, 1e3), min_size=3, max_size=3))
def test_scaled_covariance_stays_psd_and_inverts(seed, scales):
    boxes, _ = synthetic(4, np.random.default_rng(seed))
    out = scale_covariances(boxes.cov, scales)
    w = np.linalg.eigvalsh(out)
    assert w.min() >= -1e-9 * max(w.max(), 1e-300)
    back = scale_covariances(out, 1.0 / np.array(scales))
    np.testing.assert_allclose(back, boxes.cov, rtol=1e-9, atol=1e-15)


def test_matched_pipeline_fits_on_matched_pairs_only():
    """Scenes -> match_boxes -> fit: false positives and misses never enter the fit."""
    rng = np.random.default_rng(31)
    means, covs, truths, kept, n_fp, n_miss = [], [], [], [], 0, 0
    for _ in range(40):  # frames of 6 cars spaced 10 m apart
        boxes, truth = synthetic(6, rng, 0.5)
        centre = np.column_stack([np.arange(6) * 10.0, np.zeros(6)])
        mean = boxes.mean.copy()
        truth = truth.copy()
        truth[:, :2] = truth[:, :2] - mean[:, :2] + centre
        mean[:, :2] = centre
        gt = true_parameters(truth)[1]
        keep = rng.uniform(size=6) > 0.1  # misses
        kept.append(np.flatnonzero(keep))
        fp = mean[:1].copy()
        fp[0, :2] = [0.0, 25.0]  # a detection with no object
        det = UncertainBoxes(np.concatenate([mean[keep], fp]),
                             cov=np.concatenate([boxes.cov[keep], boxes.cov[:1]]),
                             scores=rng.uniform(size=int(keep.sum()) + 1))
        m = match_boxes(det, gt, ["Car"] * 6)
        n_fp += len(m.unmatched_det)
        n_miss += len(m.unmatched_gt)
        means.append(det.mean[m.pairs[:, 0]])
        covs.append(det.cov[m.pairs[:, 0]])
        truths.append(gt[m.pairs[:, 1]])
    matched = UncertainBoxes(np.concatenate(means), cov=np.concatenate(covs))
    cal = Calibrator.fit(matched, np.concatenate(truths), p_levels=(0.9,))
    # Every frame's extra detection is a false positive; a true detection whose centre
    # error exceeds 2 m becomes a false positive and a miss (the radius truncates).
    assert n_miss == 240 - len(matched)
    assert n_fp - 40 == len(np.concatenate(kept)) - len(matched)
    assert cal.pooled.n == len(matched) > 180
    print("matched", len(matched), "false positives", n_fp, "misses", n_miss,
          "scales", np.round(cal.pooled.scales, 3), "se", np.round(cal.pooled.scale_se, 3))
    # (The 2 m cut biases the position scale low; at these spreads by less than its SE.)
    se = np.array(cal.pooled.scale_se)
    assert np.all(np.abs(np.array(cal.pooled.scales) - 2.0) < 4 * se)

"""The paper's metrics: total variance, multiplicative std, MC-integrated entropy."""

from __future__ import annotations

import numpy as np
import pytest

from uncertain_objects import (
    UncertainBox,
    UncertainBoxes,
    entropy,
    multiplicative_std,
    total_variance,
)


def test_total_variance_by_hand():
    var = [0.1, 0.2, 0.01, 0.02, 0.03, 0.04]
    assert total_variance(var) == pytest.approx(0.4, abs=1e-15)
    batch = np.array([var, [1, 0, 0, 0, 0, 0]])
    np.testing.assert_allclose(total_variance(batch), [0.4, 1.0], atol=1e-15)


def test_total_variance_of_boxes_uses_the_covariance_diagonal():
    cov = np.diag([0.1, 0.2, 0.01, 0.02, 0.03, 0.04])
    cov[0, 1] = cov[1, 0] = 0.1  # correlation does not enter the trace
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], cov=cov,
                       var_epistemic=[0.05, 0.1, 0.0, 0.0, 0.01, 0.01],
                       var_aleatoric=[0.05, 0.1, 0.01, 0.02, 0.02, 0.03])
    assert total_variance(box) == pytest.approx(0.4, abs=1e-15)
    assert total_variance(box, part="epistemic") == pytest.approx(0.17, abs=1e-15)
    assert total_variance(box, part="aleatoric") == pytest.approx(0.23, abs=1e-15)
    boxes = UncertainBoxes.from_list([box, box])
    np.testing.assert_allclose(total_variance(boxes), [0.4, 0.4], atol=1e-15)


def test_multiplicative_std():
    # sigma_log_l = 0.2, sigma_log_w = 0.1: factors e^0.2 = 1.2214027581601699, e^0.1.
    got = multiplicative_std([0, 0, 0.04, 0.01, 0, 0])
    np.testing.assert_allclose(got, [1.2214027581601699, 1.1051709180756477], rtol=1e-14)
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], var=[0, 0, 0.04, 0.01, 0, 0])
    np.testing.assert_allclose(multiplicative_std(box), got, rtol=1e-14)


def test_multiplicative_std_is_the_log_normal_one_sigma_factor():
    """P(l <= median * factor) = Phi(1) = 0.8413 for a log-normal (sample check)."""
    rng = np.random.default_rng(51)
    sigma = 0.3
    factor = multiplicative_std([0, 0, sigma**2, sigma**2, 0, 0])[0]
    n = 100_000
    frac = np.mean(np.exp(rng.normal(0.0, sigma, n)) <= factor)
    p = 0.8413447460685429
    assert abs(frac - p) <= 5 * np.sqrt(p * (1 - p) / n)


def test_entropy_by_hand():
    assert entropy([0.5, 0.5], base=2) == pytest.approx(1.0, abs=1e-15)
    assert entropy([1.0, 0.0, 0.0]) == 0.0
    assert entropy([0.25] * 4, base=2) == pytest.approx(2.0, abs=1e-15)
    # 0.7, 0.2, 0.1 in nats: -(0.7 ln 0.7 + 0.2 ln 0.2 + 0.1 ln 0.1) = 0.8018185525433373
    assert entropy([[0.7, 0.2, 0.1]])[0] == pytest.approx(0.8018185525433373, abs=1e-14)


def test_entropy_averages_passes_first():
    # Two confident passes that disagree: the mean softmax is (0.5, 0.5) -> 1 bit,
    # while the mean of the per-pass entropies would be 0.
    samples = np.array([[[1.0, 0.0], [0.9, 0.1]], [[0.0, 1.0], [0.9, 0.1]]])
    got = entropy(samples, base=2)
    assert got.shape == (2,)
    assert got[0] == pytest.approx(1.0, abs=1e-15)
    # 0.9/0.1 in bits: 0.4689955935892812
    assert got[1] == pytest.approx(0.4689955935892812, abs=1e-14)


def test_entropy_from_boxes():
    boxes = UncertainBoxes(np.tile([0, 0, np.log(4), np.log(2), 0, 1.0], (2, 1)),
                           class_probs=[[0.5, 0.5], [1.0, 0.0]])
    np.testing.assert_allclose(entropy(boxes, base=2), [1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("fn, arg, field", [
    (total_variance, [0.1, -0.2, 0, 0, 0, 0], "var"),
    (total_variance, [0.1, np.nan, 0, 0, 0, 0], "var"),
    (total_variance, [0.1, 0.2], "var"),
    (multiplicative_std, np.ones((2, 5)), "var"),
    (entropy, [0.5, 0.6], "class_probs"),
    (entropy, [1.5, -0.5], "class_probs"),
    (entropy, [[np.nan, 1.0]], "class_probs"),
    (entropy, np.ones((2, 2, 2, 2)) / 2, "class_probs"),
])
def test_bad_input(fn, arg, field):
    with pytest.raises(ValueError, match=field):
        fn(arg)


def test_missing_parts():
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1])
    with pytest.raises(ValueError, match="var_epistemic"):
        total_variance(box, part="epistemic")
    with pytest.raises(ValueError, match="part"):
        total_variance(box, part="both")
    with pytest.raises(ValueError, match="class_probs"):
        entropy(box)

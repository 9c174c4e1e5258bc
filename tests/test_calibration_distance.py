"""Distance-binned (Mondrian) conformal levels: coverage at every distance, not only overall."""

import json

import numpy as np
import pytest
from test_calibration import synthetic

from uncertain_objects.boxes import UncertainBoxes
from uncertain_objects.calibration import Calibrator, distance_bin, true_parameters
from uncertain_objects.coverage import coverage_level

BINS = (20.0, 40.0)


def _distance_skewed(n, seed):
    """Detections whose real error grows faster with distance than their reported
    covariance: real = reported * (0.5 + d / 25) in std (0.5 near, 2.9 at 60 m)."""
    rng = np.random.default_rng(seed)
    boxes, truth = synthetic(n, rng)
    d = rng.uniform(2.0, 60.0, n)
    ang = rng.uniform(-np.pi, np.pi, n)
    shift = np.column_stack([d * np.cos(ang), d * np.sin(ang)]) - boxes.mean[:, :2]
    mean = boxes.mean.copy()
    mean[:, :2] += shift
    truth = truth.copy()
    truth[:, :2] += shift
    f = 0.5 + d / 25.0
    # the truth keeps its draw from boxes.cov; the report is that divided by f^2
    reported = boxes.cov / (f ** 2)[:, None, None]
    return UncertainBoxes(mean, cov=reported, labels=boxes.labels), truth, d


def _coverage_by_bin(cal, boxes, truth, d, p):
    q = cal.levels(boxes, p)
    inside = np.asarray(coverage_level(cal.apply(boxes), true_parameters(truth)[1])) <= q
    which = np.searchsorted(np.asarray(BINS), d, side="right")
    return [(inside[which == b].mean(), int((which == b).sum())) for b in range(3)]


@pytest.mark.parametrize("p", [0.9, 0.95])
def test_binned_levels_hold_at_every_distance(p):
    fit_boxes, fit_truth, _ = _distance_skewed(4000, 1)
    boxes, truth, d = _distance_skewed(4000, 2)
    binned = Calibrator.fit(fit_boxes, fit_truth, p_levels=(p,), distance_bins=BINS)
    plain = Calibrator.fit(fit_boxes, fit_truth, p_levels=(p,))
    got = _coverage_by_bin(binned, boxes, truth, d, p)
    flat = _coverage_by_bin(plain, boxes, truth, d, p)
    print(f"p={p} binned {[round(c, 3) for c, _ in got]}, "
          f"one level {[round(c, 3) for c, _ in flat]}")
    for c, n in got:
        se = np.sqrt(p * (1 - p) / n)
        # fitted and tested on independent sets of about n/3 per bin: both add noise
        assert abs(c - p) < 3 * np.sqrt(2) * se + 1.0 / n
    # one level over all distances over-covers near and under-covers far
    se_far = np.sqrt(p * (1 - p) / flat[2][1])
    assert flat[2][0] < p - 3 * se_far and flat[0][0] > p + 3 * np.sqrt(p * (1 - p) / flat[0][1])


def test_binned_calibrator_round_trips_and_reads_version_1():
    boxes, truth, _ = _distance_skewed(1200, 3)
    cal = Calibrator.fit(boxes, truth, p_levels=(0.9,), distance_bins=BINS)
    back = Calibrator.from_json(cal.to_json())
    assert back == cal and back.distance_bins == BINS
    assert cal.level(0.9, "Car", 5.0) != cal.level(0.9, "Car", 50.0)
    assert cal.level(0.9, "Car") == cal.for_label("Car").level(0.9)  # no distance: class level
    summary = cal.summary()["classes"]["Car"]["distance_levels"]
    assert list(summary) == ["0-20 m", "20-40 m", "40-inf m"]
    # a version-1 file (no bins) still reads, as a calibrator without bins
    old = json.loads(Calibrator.fit(boxes, truth, p_levels=(0.9,)).to_json())
    old["version"] = 1
    del old["distance_bins"]
    for c in [old["pooled"], *old["classes"]]:
        del c["bin_scores"]
    v1 = Calibrator.from_json(json.dumps(old))
    assert v1.distance_bins == () and v1.level(0.9, "Car", 50.0) == v1.level(0.9, "Car")


def test_small_bins_fall_back_to_the_class_level():
    boxes, truth, d = _distance_skewed(600, 4)
    keep = (d < 20) | (d > 57)  # the far bin keeps only a handful
    sub = UncertainBoxes(boxes.mean[keep], cov=boxes.cov[keep], labels=list(
        np.array(boxes.labels, dtype=object)[keep]))
    cal = Calibrator.fit(sub, truth[keep], p_levels=(0.9,), distance_bins=(20.0, 57.0))
    car = cal.for_label("Car")
    assert car.bin_scores[0] is not None and car.bin_scores[2] is None
    assert cal.level(0.9, "Car", 59.0) == car.level(0.9)


@pytest.mark.parametrize("bins", [(40.0, 20.0), (-5.0,), (float("nan"),), (10.0, 10.0)])
def test_bad_distance_bins_are_refused(bins):
    boxes, truth, _ = _distance_skewed(300, 5)
    with pytest.raises(ValueError, match="distance_bins"):
        Calibrator.fit(boxes, truth, p_levels=(0.9,), distance_bins=bins)


def test_distance_bin_edges():
    mean = np.zeros((4, 6))
    mean[:, 0] = [0.0, 19.999, 20.0, 45.0]
    np.testing.assert_array_equal(distance_bin(mean, BINS), [0, 0, 1, 2])

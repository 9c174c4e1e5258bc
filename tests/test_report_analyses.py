"""Report analyses: binomial intervals, binning, matching rates and uncertainty curves
on synthetic caches whose values are known."""

import numpy as np
import pytest
from scipy.stats import binom
from test_report_support import tiny_kitti  # noqa: F401  (fixture)

from detector.report.analyses import (
    DIST_EDGES,
    IOU_EDGES,
    base_angle_offset,
    binned_mean,
    clopper_pearson,
    heading_std,
    match_cache,
    matching_rates,
    uncertainty_stats,
)
from detector.report.cache import ModelCache
from uncertain_objects import UncertainBoxes


def test_clopper_pearson_known_values_and_edges():
    lo, hi = clopper_pearson(5, 10)
    assert lo == pytest.approx(0.18709, abs=1e-4) and hi == pytest.approx(0.81291, abs=1e-4)
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    assert clopper_pearson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="k must"):
        clopper_pearson(11, 10)


def test_clopper_pearson_covers_at_least_nominal():
    # exact coverage of the interval for n=40, rate 0.9: sum over k of P(k) [p in CI(k)]
    n, p = 40, 0.9
    k = np.arange(n + 1)
    lo, hi = clopper_pearson(k, np.full(n + 1, n))
    covered = binom.pmf(k, n, p)[(lo <= p) & (p <= hi)].sum()
    assert covered >= 0.95


def test_binned_mean_iou_bins_close_the_last_edge_and_drop_outside():
    x = np.array([0.0, 0.05, 0.1, 0.15, 0.95, 1.0, -0.1, 1.2])
    y = np.array([1.0, 3.0, 10.0, 20.0, 5.0, 7.0, 100.0, 100.0])
    r = binned_mean(x, y, IOU_EDGES)
    assert r["n"] == [2, 2, 0, 0, 0, 0, 0, 0, 0, 2]
    assert r["mean"][0] == 2.0 and r["mean"][1] == 15.0 and r["mean"][9] == 6.0
    assert r["mean"][2] is None
    two = binned_mean(x[:2], np.column_stack([y[:2], 2 * y[:2]]), IOU_EDGES)
    assert two["mean"][0] == [2.0, 4.0]
    assert binned_mean([], np.zeros((0, 3)), DIST_EDGES)["n"] == [0] * 12
    with pytest.raises(ValueError, match="edges"):
        binned_mean([1.0], [1.0], [1.0, 0.0])


def test_base_angle_offset_and_heading_std_against_monte_carlo():
    off = base_angle_offset(np.radians([0, 10, 44, 46, 90, -30, 135]))
    np.testing.assert_allclose(off, [0, 10, 44, 44, 0, 30, 45], atol=1e-9)
    rng = np.random.default_rng(0)
    phi, sd = 0.3, 0.02
    s = rng.normal([np.sin(2 * phi), np.cos(2 * phi)], [sd, 2 * sd], size=(200_000, 2))
    mc = np.std(0.5 * np.arctan2(s[:, 0], s[:, 1]))
    mean = np.array([[0, 0, 0, 0, np.sin(2 * phi), np.cos(2 * phi)]])
    est = heading_std(mean, np.array([[0, 0, 0, 0, sd**2, 4 * sd**2]]))[0]
    assert est == pytest.approx(mc, rel=0.02)


def _cache(det_rows, gt_rows, n_frames):
    """det_rows / gt_rows: per frame lists of (x, y, label)."""
    dets, truths = [], []
    for f in range(n_frames):
        d = [r for r in det_rows if r[0] == f]
        g = [r for r in gt_rows if r[0] == f]
        mean = np.array([[x, y, np.log(4.0), np.log(2.0), 0.0, 1.0] for _, x, y, _ in d]
                        ).reshape(-1, 6)
        var = np.array([[0.01 * (1 + x), 0.04, 0.0, 0.0, 0.0, 0.0] for _, x, _, _ in d]
                       ).reshape(-1, 6)
        dets.append(UncertainBoxes(mean, var=var, labels=[lab for *_, lab in d],
                                   class_probs=np.tile([0.5, 0.5, 0, 0], (len(d), 1)),
                                   var_epistemic=var, var_aleatoric=0 * var))
        truths.append((np.array([[x, y, 4.0, 2.0, 0.0] for _, x, y, _ in g]).reshape(-1, 5),
                       [lab for *_, lab in g], None))
    return ModelCache.from_frames({}, dets, truths)


def test_matching_rates_and_distance_binning_on_a_hand_cache():
    gt = [(0, 7.0, 0.0, "Car"), (0, 22.0, 0.0, "Car"), (0, 12.0, 5.0, "Pedestrian"),
          (1, 33.0, 1.0, "Car")]
    det = [(0, 7.5, 0.0, "Car"), (0, 22.0, 2.5, "Car"),  # second one 2.5 m off: no match
           (0, 12.0, 5.5, "Pedestrian"), (1, 33.0, 1.0, "Car"), (1, 50.0, 0.0, "Cyclist")]
    cache = _cache(det, gt, 2)
    m = match_cache(cache)
    assert m.det_gt.tolist() == [0, -1, 2, 3, -1]
    assert m.gt_det.tolist() == [0, -1, 2, 3]
    assert m.iou[0] == pytest.approx(7.0 / 9.0, rel=1e-6)  # 3.5 x 2 of 8 + 8 - 7
    rates = matching_rates(cache, m)
    assert rates["all"]["missed"]["k"] == 1 and rates["all"]["missed"]["n"] == 4
    assert rates["Car"]["false_positive"]["k"] == 1 and rates["Car"]["false_positive"]["n"] == 3
    assert rates["Cyclist"]["false_positive"]["rate"] == 1.0
    st = uncertainty_stats(cache, m)
    d = st["by_distance"]["all"]
    # matched detections at 7.5, 12.01 and 33.02 m -> bins [5, 10), [10, 15), [30, 35)
    assert d["n"][1] == 1 and d["n"][2] == 1 and d["n"][6] == 1 and sum(d["n"]) == 3
    std_x = d["mean"][1][0]
    assert std_x == pytest.approx(np.sqrt(0.01 * 8.5))
    assert d["mean"][1][2] == pytest.approx(1.0)  # zero log-extent variance: factor 1
    assert st["by_distance"]["gt_histogram"]["all"]["n"][4] == 1  # the car at 22 m
    ent = st["by_iou"]["all"]["mean"]
    assert [e for e in ent if e is not None][0][0] == pytest.approx(np.log(2))


def test_match_cache_on_noisy_oracle_detections(tiny_kitti):  # noqa: F811
    from test_report_support import OracleDetector

    from detector.dataset import KittiDataset

    ds = KittiDataset(tiny_kitti, "val")
    det = OracleDetector(ds, fp=2)
    dets, truths = [], []
    from detector.report.cache import frame_truth

    for fr in ds:
        dets.append(det.detect(fr.points))
        truths.append(frame_truth(fr))
    cache = ModelCache.from_frames({}, dets, truths)
    m = match_cache(cache)
    n_gt = len(cache.gt["labels"])
    # noise of 0.25 m std puts nearly every centre within its radius; 2 FPs per frame
    assert (m.gt_det >= 0).mean() > 0.9
    assert (m.det_gt < 0).sum() >= 2 * len(ds)
    assert len(m.pairs[0]) <= n_gt

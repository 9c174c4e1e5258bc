"""Per-class post-processing: one candidate per class per RoI, per-class NMS, passes
matched within a class; and the minimum count of returns off the ground."""

import numpy as np
import pytest
import torch

from detector.inference import (
    InferenceSettings,
    _Passes,
    _postprocess_passes,
    _shared_overlap,
    match_passes,
    run_inference,
)
from detector.model.detector import GridGeometry, TwoStageDetector

GEO = GridGeometry(0.0, -5.12, 0.16)


def _passes(probs, t=3):
    """Candidates of two RoIs at the same place, one per class each (rows 3 r + c)."""
    y = np.array([[5.0, 0.0, np.log(1.7), np.log(0.6), 0.0, 1.0]] * 6)
    cls = np.tile(np.arange(3), 2)
    p = np.repeat(np.asarray(probs, float), 3, 0)
    return _Passes(np.repeat(y[None], t, 0), np.zeros((t, 6, 6, 6)), np.repeat(p[None], t, 0),
                   cls)


def test_a_roi_gives_one_detection_per_likely_class():
    # RoI 0: cyclist 0.5, pedestrian 0.4; RoI 1 (same box): pedestrian 0.45
    p = _passes([[0.0, 0.4, 0.5, 0.1], [0.05, 0.45, 0.3, 0.2]])
    st = InferenceSettings(score_threshold=0.1)
    passes = [p.pass_(t) for t in range(3)]
    for det in (_postprocess_passes(passes, st), _postprocess_passes(passes, st,
                                                                    _shared_overlap(p, st))):
        # per class, NMS keeps the best of the two RoIs; across classes nothing suppresses
        got = sorted(zip(det.labels.tolist(), np.round(det.scores, 6).tolist()))
        assert got == [(1, 0.45), (2, 0.5)]
    legacy = _postprocess_passes([_Passes(q.y, q.ale, q.probs) for q in passes], st)
    assert len(legacy) == 1 and legacy.labels[0] == 2  # class-agnostic: one survives


def test_passes_match_only_within_a_class():
    box = np.array([[0.0, 0.0, 1.7, 0.6, 0.0]])
    clusters = match_passes([box, box], [np.array([0.9]), np.array([0.8])], 0.5,
                            [np.array([2]), np.array([1])])
    assert len(clusters) == 2
    assert len(match_passes([box, box], [np.array([0.9]), np.array([0.8])], 0.5)) == 1


def test_per_class_nms_thresholds_apply_per_class():
    # two pedestrian boxes 0.3 m apart across their 0.6 m width: IoU 0.24 / 0.72 = 1/3
    y = np.array([[5.0, 0.0, np.log(0.8), np.log(0.6), 0.0, 1.0],
                  [5.0, 0.3, np.log(0.8), np.log(0.6), 0.0, 1.0]])
    probs = np.array([[0.0, 0.9, 0.0, 0.1], [0.0, 0.8, 0.0, 0.2]])
    p = _Passes(y[None], np.zeros((1, 2, 6, 6)), probs[None], np.array([1, 1]))
    loose = InferenceSettings(score_threshold=0.1, class_nms_iou=(0.2, 0.5, 0.2))
    tight = InferenceSettings(score_threshold=0.1, class_nms_iou=(0.5, 0.2, 0.5))
    assert len(_postprocess_passes([p], loose)) == 2
    assert len(_postprocess_passes([p], tight)) == 1
    with pytest.raises(ValueError, match="class_nms_iou"):
        InferenceSettings(class_nms_iou=(0.2, 0.2))


@pytest.mark.parametrize("mode", ["deterministic", "batched_head", "anchorwise",
                                  "full_passes"])
def test_every_scheme_runs_with_per_class_regression_and_a_fine_branch(mode):
    torch.manual_seed(0)
    model = TwoStageDetector("l1_dropout", 5, width=16, num_rois=20, fine=12,
                             per_class_reg=True).eval()
    grid = torch.rand(1, 5, 64, 64, generator=torch.Generator().manual_seed(1))
    st = InferenceSettings(score_threshold=0.0, min_pass_fraction=0.0, mc_prune_score=0.0)
    det = run_inference(model, grid, GEO, 4, mode, st)
    assert len(det) > 0 and set(det.labels.tolist()) <= {0, 1, 2}
    np.testing.assert_allclose(det.scores, det.class_probs[np.arange(len(det)), det.labels])
    assert np.isfinite(det.cov).all()


def test_nonground_point_counts_by_hand():
    from detector.evidence import nonground_point_counts
    from detector.gridmap import GridSpec

    spec = GridSpec()  # flat ground at -1.73
    pts = np.array([[5.0, 0.0, -1.70, 0.1],   # ground return: not counted
                    [5.1, 0.1, -1.0, 0.1],    # inside, 0.73 m up
                    [5.39, 0.0, -1.0, 0.1],   # inside (half length 0.4)
                    [5.45, 0.0, -1.0, 0.1],   # outside along the length
                    [5.0, 0.0, 2.0, 0.1]])    # above z_max
    boxes = np.array([[5.0, 0.0, 0.8, 0.6, 0.0], [5.0, 0.0, 0.8, 0.6, np.pi / 2],
                      [20.0, 0.0, 4.0, 2.0, 0.0]])
    # turned by 90 degrees the box spans +-0.3 m along x: only the 5.1 m return is inside
    assert nonground_point_counts(pts, boxes, spec).tolist() == [2, 1, 0]
    assert nonground_point_counts(pts[:0], boxes, spec).tolist() == [0, 0, 0]


def test_class_ratio_drops_the_weaker_classes_of_a_roi():
    p = _passes([[0.0, 0.4, 0.5, 0.1], [0.0, 0.4, 0.5, 0.1]])
    passes = [p.pass_(t) for t in range(3)]
    both = _postprocess_passes(passes, InferenceSettings(score_threshold=0.1, class_ratio=0.7))
    one = _postprocess_passes(passes, InferenceSettings(score_threshold=0.1, class_ratio=0.9))
    assert sorted(both.labels.tolist()) == [1, 2]  # 0.4 >= 0.7 * 0.5
    assert one.labels.tolist() == [2]  # 0.4 < 0.9 * 0.5
    np.testing.assert_allclose(one.scores, [0.5])


def test_cross_class_iou_lets_the_stronger_class_suppress_the_other():
    p = _passes([[0.0, 0.4, 0.5, 0.1], [0.05, 0.45, 0.3, 0.2]])
    passes = [p.pass_(t) for t in range(3)]
    st = InferenceSettings(score_threshold=0.1, cross_class_iou=0.5)
    for det in (_postprocess_passes(passes, st), _postprocess_passes(passes, st,
                                                                    _shared_overlap(p, st))):
        assert det.labels.tolist() == [2]  # the same box: the cyclist (0.5) wins


def _det(boxes, labels, scores):
    from detector.inference import Detections

    b = np.asarray(boxes, float)
    mean = np.c_[b[:, :2], np.log(b[:, 2]), np.log(b[:, 3]), np.sin(2 * b[:, 4]),
                 np.cos(2 * b[:, 4])]
    n = len(b)
    z = np.zeros((n, 6, 6))
    return Detections(mean, z, z, np.asarray(scores, float), np.asarray(labels),
                      np.full((n, 4), 0.25))


def test_riders_inside_a_stronger_cyclist_are_dropped():
    from detector.inference import drop_riders

    cyc = [5.0, 0.0, 1.76, 0.6, 0.0]
    det = _det([cyc, [5.3, 0.0, 0.8, 0.6, 0.0],    # rider, wholly inside: dropped
                [5.0, 0.0, 0.8, 0.6, np.pi / 2],    # across: 0.36 of its 0.48 m2 inside
                [5.0, 0.9, 0.8, 0.6, 0.0],          # beside, 0.3 m off the cyclist's side
                [20.0, 0.0, 0.8, 0.6, 0.0]],        # elsewhere
               [2, 1, 1, 1, 1], [0.9, 0.8, 0.8, 0.8, 0.95])
    assert drop_riders(det, None) is det
    assert drop_riders(det, 0.5).scores.tolist() == [0.9, 0.8, 0.95]
    assert drop_riders(det, 0.5).labels.tolist() == [2, 1, 1]
    # 0.75 inside: kept at 0.8, dropped at 0.75 (touching the threshold counts)
    assert len(drop_riders(det, 0.8)) == 4 and len(drop_riders(det, 0.75)) == 3
    # a pedestrian scoring above the cyclist stays, at equal scores the cyclist wins
    stronger = _det([cyc, [5.3, 0.0, 0.8, 0.6, 0.0]], [2, 1], [0.7, 0.71])
    assert len(drop_riders(stronger, 0.5)) == 2
    assert len(drop_riders(_det([cyc, [5.3, 0.0, 0.8, 0.6, 0.0]], [2, 1], [0.7, 0.7]),
                           0.5)) == 1
    # only pedestrians go, never a car or a cyclist inside another box
    inside_car = _det([[5.0, 0.0, 4.0, 1.8, 0.0], [5.0, 0.0, 1.76, 0.6, 0.0]], [0, 2],
                      [0.9, 0.5])
    assert len(drop_riders(inside_car, 0.5)) == 2
    with pytest.raises(ValueError, match="rider_ioa"):
        InferenceSettings(rider_ioa=0.0)


def test_rider_ioa_acts_in_run_inference():
    torch.manual_seed(1)
    m = TwoStageDetector("baseline", 5, width=16, num_rois=30, fine=12,
                         per_class_reg=True).eval()
    grid = torch.rand(1, 5, 64, 64, generator=torch.Generator().manual_seed(2))
    st = InferenceSettings(score_threshold=0.0, min_points=0)
    from detector.inference import drop_riders

    plain = run_inference(m, grid, GEO, 1, "deterministic", st)
    st.rider_ioa = 0.5
    dropped = run_inference(m, grid, GEO, 1, "deterministic", st)
    expect = drop_riders(plain, 0.5)
    assert len(expect) < len(plain)  # the untrained net's candidates overlap
    np.testing.assert_array_equal(dropped.mean, expect.mean)

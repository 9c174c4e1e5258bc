"""Mirror test-time augmentation: the mirror map, the fusion of two looks, and its
symmetry end to end (a scene and its mirror image get the same scores)."""

import numpy as np
import pytest
import torch

from detector.flip_tta import fuse_mirrored, mirror_detections
from detector.inference import Detections, InferenceSettings, params_to_boxes_np, run_inference
from detector.model import GridGeometry, TwoStageDetector

torch.set_num_threads(1)
GEO = GridGeometry(0.0, -5.12, 0.16)


def _det(xy_yaw, labels, scores, lw=(0.8, 0.6)):
    rows = [[x, y, np.log(lw[0]), np.log(lw[1]), np.sin(2 * a), np.cos(2 * a)]
            for x, y, a in xy_yaw]
    n = len(rows)
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, 6, 6))
    cov = a @ a.transpose(0, 2, 1) * 0.01
    probs = np.zeros((n, 4))
    probs[np.arange(n), labels] = scores
    probs[:, 3] = 1 - np.asarray(scores)
    return Detections(np.array(rows, float).reshape(n, 6), cov, 0.5 * cov,
                      np.asarray(scores, float), np.asarray(labels, np.int64), probs)


def test_mirror_maps_each_box_onto_its_mirror_image():
    det = _det([(5.0, 1.5, 0.4), (12.0, -3.0, -1.1)], [1, 0], [0.7, 0.6], lw=(4.0, 1.8))
    m = mirror_detections(det)
    for b, bm in zip(params_to_boxes_np(det.mean), params_to_boxes_np(m.mean)):
        assert bm[0] == pytest.approx(b[0]) and bm[1] == pytest.approx(-b[1])
        assert bm[2:4] == pytest.approx(b[2:4])
        # the heading's axis mirrored: the same line up to pi
        assert np.sin(bm[4] + b[4]) == pytest.approx(0.0, abs=1e-12)
    # covariances: y and sin 2phi change sign, so their cross terms with the rest do
    assert m.cov[0, 0, 1] == pytest.approx(-det.cov[0, 0, 1])
    assert m.cov[0, 1, 4] == pytest.approx(det.cov[0, 1, 4])
    assert m.cov[0, 1, 1] == pytest.approx(det.cov[0, 1, 1])
    twice = mirror_detections(m)
    np.testing.assert_allclose(twice.mean, det.mean, atol=1e-15)
    np.testing.assert_allclose(twice.cov, det.cov, atol=1e-15)


def test_fusion_averages_confirmed_and_halves_unconfirmed_detections():
    # pedestrians at x = 5 (both looks), 9 (only this look), 14 (only the mirrored one);
    # a car only in this look, which is not fused
    a = _det([(5.0, 1.0, 0.0), (9.0, 0.0, 0.0), (20.0, 2.0, 0.0)], [1, 1, 0],
             [0.8, 0.3, 0.9])
    b = _det([(5.05, 1.0, 0.02), (14.0, -2.0, 0.0), (30.0, 0.0, 0.0)], [1, 1, 0],
             [0.6, 0.5, 0.95])
    out = fuse_mirrored(a, b, classes=[1], iou_threshold=0.3, score_threshold=0.2)
    got = {(round(float(x), 2), int(c)): round(float(s), 6)
           for x, c, s in zip(out.mean[:, 0], out.labels, out.scores)}
    # (0.8 + 0.6) / 2, 0.3 / 2 < 0.2 dropped, 0.5 / 2, the car as it was, b's car not taken
    assert got == {(5.0, 1): 0.7, (14.0, 1): 0.25, (20.0, 0): 0.9}
    assert np.all(np.diff(out.scores) <= 0)
    k = int(np.flatnonzero(out.mean[:, 0] == 5.0)[0])
    np.testing.assert_allclose(out.mean[k], a.mean[0])  # the unmirrored look's box
    np.testing.assert_allclose(out.cov[k], a.cov[0])
    np.testing.assert_allclose(out.class_probs[k], 0.5 * (a.class_probs[0] + b.class_probs[0]))
    np.testing.assert_allclose(out.class_probs.sum(axis=1), 1.0)
    # a mirrored look that only re-scores adds nothing of its own
    own = fuse_mirrored(a, b, classes=[1], iou_threshold=0.3, score_threshold=0.0,
                        add_unconfirmed=False)
    assert sorted(own.scores.round(6).tolist()) == [0.15, 0.7, 0.9]
    # a pair under the IoU threshold is two unconfirmed detections
    far = fuse_mirrored(a, b, classes=[1], iou_threshold=0.99, score_threshold=0.0)
    assert sorted(far.scores[far.labels == 1].round(6).tolist()) == [0.15, 0.25, 0.3, 0.4]


def test_a_scene_and_its_mirror_image_score_alike():
    """Deterministic passes: the fused scores of a grid and of its mirror image are the
    same multiset (each look of one is the other look of the other); without the
    augmentation they differ (the network is not mirror-equivariant)."""
    torch.manual_seed(0)
    model = TwoStageDetector("dropout_head", 5, width=16, num_rois=20).eval()
    grid = torch.rand(1, 5, 64, 64, generator=torch.Generator().manual_seed(3))
    st = InferenceSettings(score_threshold=0.0, mc_prune_score=0.0, flip_classes=(0, 1, 2))
    plain = InferenceSettings(score_threshold=0.0, mc_prune_score=0.0)

    def scores(g, s):
        d = run_inference(model, g, GEO, 1, "deterministic", s)
        return np.sort(d.scores), d

    s1, _ = scores(grid, st)
    s2, _ = scores(grid.flip(-1), st)
    assert len(s1) > 5
    np.testing.assert_allclose(s1, s2, atol=1e-6)
    p1, _ = scores(grid, plain)
    p2, _ = scores(grid.flip(-1), plain)
    assert len(p1) != len(p2) or not np.allclose(p1, p2, atol=1e-6)


def test_the_mirrored_look_is_mapped_back_before_fusion(monkeypatch):
    """A stand-in network that finds one pedestrian at the hottest cell of the grid: the
    mirrored look finds it in the mirrored column, and mapped back it confirms the
    unmirrored look's detection (one detection at full score, where it is), not two at
    half score."""
    import detector.inference as inf

    def fake(model, grid, geo, T, mode, st):
        g = grid[0, 0].numpy()
        i, j = np.unravel_index(np.argmax(g), g.shape)
        x, y = geo.x0 + (i + 0.5) * geo.cell, geo.y0 + (j + 0.5) * geo.cell
        return _det([(x, y, 0.3)], [1], [0.6])

    monkeypatch.setattr(inf, "_run_inference", fake)
    grid = torch.zeros(1, 5, 64, 64)
    grid[0, 0, 20, 10] = 1.0  # x = 3.28 m, y = -3.44 m
    st = InferenceSettings(flip_classes=(1,))
    det = run_inference(None, grid, GEO, 1, "deterministic", st)
    assert len(det) == 1 and det.scores[0] == pytest.approx(0.6)
    assert det.mean[0, :2] == pytest.approx([3.28, -3.44])
    assert np.arctan2(det.mean[0, 4], det.mean[0, 5]) / 2 == pytest.approx(0.3)


def test_flip_settings_are_checked():
    with pytest.raises(ValueError, match="flip_classes"):
        InferenceSettings(flip_classes=(3,))
    with pytest.raises(ValueError, match="flip_iou"):
        InferenceSettings(flip_iou=0.0)
    torch.manual_seed(0)
    model = TwoStageDetector("dropout_head", 5, width=16, num_rois=20).eval()
    with pytest.raises(ValueError, match="symmetric"):
        run_inference(model, torch.rand(1, 5, 64, 64), GridGeometry(0.0, -4.0, 0.16), 1,
                      "deterministic", InferenceSettings(flip_classes=(1,)))

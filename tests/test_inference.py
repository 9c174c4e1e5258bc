"""MC inference: Eq. 4 by hand, canonical form, pass matching, the three schemes, the API."""

import math

import numpy as np
import pytest
import torch

from detector.api import Detector, load_detector
from detector.checkpoint import save_checkpoint
from detector.gridmap import GridSpec
from detector.inference import (
    InferenceSettings,
    align_to,
    canonicalize,
    entropy,
    match_passes,
    predictive_moments,
    run_inference,
    swap_axes,
)
from detector.model import GridGeometry, TwoStageDetector

torch.set_num_threads(1)
GEO = GridGeometry(0.0, -5.12, 0.16)
ALL = InferenceSettings(score_threshold=0.0, min_pass_fraction=0.0, mc_prune_score=0.0)
SPEC = GridSpec(x_range=(0.0, 10.24), y_range=(-5.12, 5.12))


def _model(key, seed=0):
    torch.manual_seed(seed)
    return TwoStageDetector(key, 5, width=16, num_rois=20).eval()


def _grid(seed=0):
    return torch.rand(1, 5, 64, 64, generator=torch.Generator().manual_seed(seed))


def test_eq4_hand_example():
    y = np.array([[[1.0]], [[3.0]]])  # T=2, N=1, D=1
    s2 = np.array([[[0.5]], [[1.5]]])
    mean, epi, ale = predictive_moments(y, s2)
    # E = 2; Var = mean(y^2 + s2) - E^2 = (1.5 + 10.5) / 2 - 4 = 2 = 1 (epi) + 1 (ale)
    assert mean[0, 0] == 2.0 and epi[0, 0, 0] == 1.0 and ale[0, 0, 0] == 1.0


def test_eq4_full_covariance_hand_example():
    y = np.array([[[1.0, 2.0]], [[3.0, 0.0]]])
    mean, epi, _ = predictive_moments(y)
    np.testing.assert_allclose(mean, [[2.0, 1.0]])
    np.testing.assert_allclose(epi[0], [[1.0, -1.0], [-1.0, 1.0]])


def test_canonicalize_and_align():
    m = np.array([[0, 0, math.log(1.0), math.log(3.0), 0.0, 1.0]])
    cov = np.diag([1, 2, 3, 4, 5, 6.0])[None]
    cm, cc = canonicalize(m, cov)
    np.testing.assert_allclose(cm[0], [0, 0, math.log(3.0), math.log(1.0), 0.0, -1.0])
    np.testing.assert_allclose(np.diag(cc[0]), [1, 2, 4, 3, 5, 6])
    ref = cm[0]
    a, flip = align_to(np.stack([m[0], cm[0]]), ref)
    assert flip.tolist() == [True, False]
    np.testing.assert_allclose(a, [ref, ref])
    np.testing.assert_allclose(swap_axes(swap_axes(m)), m)


def test_entropy():
    np.testing.assert_allclose(entropy(np.array([[0.25] * 4, [1, 0, 0, 0]])),
                               [math.log(4), 0.0], atol=1e-12)


def test_match_passes_groups_one_per_pass():
    a = np.array([[0, 0, 4, 2, 0], [10, 0, 4, 2, 0]], float)
    b = np.array([[10.1, 0, 4, 2, 0], [0.1, 0, 4, 2, 0], [0.2, 0, 4, 2, 0]], float)
    clusters = match_passes([a, b], [np.array([0.9, 0.8]), np.array([0.7, 0.6, 0.5])], 0.5)
    as_sets = [sorted(map(tuple, c.tolist())) for c in clusters]
    assert as_sets[0] == [(0, 0), (1, 1)] and as_sets[1] == [(0, 1), (1, 0)]
    assert as_sets[2] == [(1, 2)]


@pytest.mark.parametrize("mode", ["deterministic", "full_passes", "batched_head",
                                  "anchorwise"])
def test_T_is_ignored_without_dropout(mode):
    model = _model("aleatoric_l1")
    one = run_inference(model, _grid(), GEO, 1, "deterministic", ALL)
    many = run_inference(model, _grid(), GEO, 15, mode, ALL)
    assert len(one) > 0 and len(many) == len(one)
    np.testing.assert_allclose(many.mean, one.mean, atol=1e-9)
    assert np.all(many.cov_epistemic == 0)
    assert np.all(np.diagonal(many.cov_aleatoric, 0, 1, 2) > 0)  # Laplace head


@pytest.mark.parametrize("mode", ["full_passes", "batched_head", "anchorwise"])
@pytest.mark.parametrize("key", ["conv_dropout", "dropout_fully", "l1_dropout"])
def test_dropout_schemes_give_epistemic_covariance(key, mode):
    torch.manual_seed(3)
    det = run_inference(_model(key), _grid(), GEO, 6, mode, ALL)
    n = len(det)
    assert n > 0
    assert det.mean.shape == (n, 6) and det.cov.shape == (n, 6, 6)
    assert det.class_probs.shape == (n, 4)
    np.testing.assert_allclose(det.class_probs.sum(1), 1.0, atol=1e-9)
    assert np.all(det.mean[:, 2] >= det.mean[:, 3])  # canonical l >= w
    assert np.any(np.diagonal(det.cov_epistemic, 0, 1, 2) > 0)
    eig = np.linalg.eigvalsh(det.cov)
    assert eig.min() > -1e-9


@pytest.mark.parametrize("mode", ["batched_head", "anchorwise"])
def test_mc_pruning_drops_background_proposals(mode):
    model = _model("dropout_head")
    some = run_inference(model, _grid(), GEO, 4, mode, ALL)
    none = run_inference(model, _grid(), GEO, 4, mode,
                         InferenceSettings(score_threshold=0.0, mc_prune_score=1.0))
    assert len(some) > 0 and len(none) == 0


def test_deterministic_mode_is_repeatable_for_dropout_configs():
    model = _model("dropout_head")
    a = run_inference(model, _grid(), GEO, 15, "deterministic", ALL)
    b = run_inference(model, _grid(), GEO, 15, "deterministic", ALL)
    np.testing.assert_array_equal(a.mean, b.mean)


def test_bad_T_and_mode():
    model = _model("dropout_head")
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="T must be"):
            run_inference(model, _grid(), GEO, bad, "anchorwise")
    with pytest.raises(ValueError, match="mode must be one of"):
        run_inference(model, _grid(), GEO, 3, "anchor_wise")


@pytest.fixture()
def detector_ckpt(tmp_path):
    model = _model("dropout_head")
    path = save_checkpoint(tmp_path / "dh.pt", model, SPEC.to_dict())
    return path


def _points(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(0, 10, n), rng.uniform(-5, 5, n), rng.uniform(-1.7, 0, n),
                         rng.uniform(0, 1, n)])
    return p.astype(np.float32)


def test_detector_api_roundtrip_and_bad_input(detector_ckpt, tmp_path):
    det = load_detector(detector_ckpt, device="cpu")
    assert isinstance(det, Detector) and det.config.key == "dropout_head"
    d = det.detect_detections(_points(), T=4, mode="anchorwise")
    assert d.mean.shape[1:] == (6,)
    empty = det.detect(np.zeros((0, 4), np.float32))
    assert len(empty) == 0
    with pytest.raises(ValueError, match="shape"):
        det.detect(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="dtype"):
        det.detect(np.array([["a"] * 4]))
    bad = _points()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        det.detect(bad)
    with pytest.raises(ValueError, match="T must be"):
        det.detect(_points(), T=0)
    # anch_dropout shares dropout_head's architecture; aleatoric_l1 does not
    assert load_detector("anch_dropout", checkpoint=detector_ckpt).config.key == "anch_dropout"
    with pytest.raises(ValueError, match="does not fit"):
        load_detector("aleatoric_l1", checkpoint=detector_ckpt)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="not a readable"):
        load_detector(corrupt)
    with pytest.raises(FileNotFoundError):
        load_detector(tmp_path / "missing.pt")


def test_saved_and_loaded_detector_agree(detector_ckpt):
    det = load_detector(detector_ckpt, device="cpu")
    model = _model("dropout_head")
    from detector.gridmap import build_gridmap

    grid = torch.from_numpy(build_gridmap(_points(), SPEC))[None]
    direct = run_inference(model, grid, GEO, 1, "deterministic")
    via = det.detect_detections(_points(), mode="deterministic")
    np.testing.assert_allclose(via.mean, direct.mean, atol=1e-6)


def test_anchorwise_agrees_with_the_pure_moments():
    from detector.model.box_coding import decode, decode_jacobian
    from detector.model.dropout import set_mc_dropout

    model = _model("l1_dropout")
    st = InferenceSettings(score_threshold=0.0, nms_iou=1.0, mc_prune_score=0.0,
                           per_class=False)
    torch.manual_seed(11)
    det = run_inference(model, _grid(), GEO, 5, "anchorwise", st)
    # the same stages by hand, same random stream
    torch.manual_seed(11)
    set_mc_dropout(model, True)
    with torch.no_grad():
        feats = model.backbone(_grid())
        anchors = model.anchors(feats.shape[2], feats.shape[3], GEO)
        rois = model.propose(model.rpn(feats), anchors, model.num_rois, model.pre_nms)[0][0]
        flat = model.head.features(model.pool_rois(feats, [rois], GEO))
        out = model.head.fully_connected(flat[None].expand(5, -1, -1))
    set_mc_dropout(model, False)
    y = decode(out.reg, rois).double().numpy()
    a = decode_jacobian(rois).double().numpy()
    var = torch.exp(out.reg_logvar).double().numpy()
    ale = np.einsum("rij,trj,rkj->trik", a, var, a)
    mean, epi, al = canonicalize(*predictive_moments(y, ale))
    score = torch.softmax(out.cls_logits, -1).mean(0)[:, :3].max(1).values.numpy()
    order = np.argsort(-score, kind="stable")
    assert len(det) == len(order)
    np.testing.assert_allclose(det.mean, mean[order], atol=1e-5)
    np.testing.assert_allclose(det.cov_epistemic, epi[order], atol=1e-6)
    np.testing.assert_allclose(det.cov_aleatoric, al[order], atol=1e-6)


def test_shared_overlap_nms_matches_rotated_nms_for_equal_passes():
    from detector.inference import _Passes, _postprocess_passes, _shared_overlap

    rng = np.random.default_rng(5)
    r, t = 40, 3
    y = np.column_stack([rng.uniform(0, 20, r), rng.uniform(-5, 5, r),
                         np.log(rng.uniform(2, 4.5, r)), np.log(rng.uniform(1, 1.8, r)),
                         np.zeros(r), np.ones(r)])
    probs = rng.dirichlet(np.ones(4), r)
    p = _Passes(np.repeat(y[None], t, 0), np.zeros((t, r, 6, 6)), np.repeat(probs[None], t, 0))
    passes = [_Passes(p.y[i:i + 1], p.ale[i:i + 1], p.probs[i:i + 1]) for i in range(t)]
    st = InferenceSettings(score_threshold=0.1)
    a = _postprocess_passes(passes, st)
    b = _postprocess_passes(passes, st, _shared_overlap(p, st))
    assert 0 < len(a) < r
    np.testing.assert_allclose(a.mean, b.mean)
    np.testing.assert_allclose(a.scores, b.scores)

"""MC inference: T stochastic passes -> predictive mean, covariance, class probabilities.

Schemes (the paper's three, plus one deterministic pass):

- ``deterministic``: dropout off, one pass (T ignored).
- ``full_passes`` (Conv. Dropout): the grid map through the whole network T times;
  per-pass post-processing (score threshold, rotated NMS), passes matched by BEV IoU.
- ``batched_head`` (Dropout Head): the extractor's feature map copied T times and the
  rest run as one batch; post-processed and matched as ``full_passes``. Stages without
  active dropout give the same output on every copy, so they run once and are shared.
- ``anchorwise`` (Anch. Dropout): moments per proposal straight after the head, before
  NMS (matrix operations only).

Moments follow the seed's Eq. 4, kept apart: with passes y_t and aleatoric covariances
S_t, ``E = mean_t y_t``, epistemic ``mean_t (y_t - E)(y_t - E)^T`` and aleatoric
``mean_t S_t``; their diagonals sum to ``mean_t (y_t^2 + s_t^2) - E^2``. Proposal-relative
outputs decode affinely (``y = A t + b``), so covariances decode as ``A S A^T``. The
parameter vector is ``[x, y, log l, log w, sin 2phi, cos 2phi]`` (sensor frame, [m]),
canonical ``l >= w``; passes are aligned to their cluster's seed before moments so that
an axis swap between passes cannot inflate the heading variance.

Classes (``InferenceSettings.per_class``, the default): every RoI gives one candidate
per class, scored by the head's probability of that class and boxed by that class's
regression (with per-class regression); NMS runs per class with per-class IoU
thresholds and MC passes are matched only within a class. A pedestrian-sized proposal
on a cyclist thus still gives a cyclist, and a car never suppresses the pedestrian
beside it (``docs/design.md``, post-processing). ``per_class=False`` is the first
post-processing: the most probable class per RoI, class-agnostic NMS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from detector.detections import Detections, params_to_boxes_np
from detector.model.anchors import CLASSES
from detector.model.box_coding import decode, decode_jacobian
from detector.model.configs import MCMode
from detector.model.detector import GridGeometry, TwoStageDetector
from detector.model.dropout import set_mc_dropout
from detector.model.head import HeadOutput
from uncertain_objects.boxes import canonical_swap
from uncertain_objects.metrics import entropy  # one implementation, re-exported

__all__ = ["Detections", "InferenceSettings", "predictive_moments", "swap_axes",
           "canonicalize", "align_to", "entropy", "params_to_boxes_np", "run_inference",
           "match_passes", "drop_riders"]

_PASS_SHIFT = 1.0e4  # [m], separates passes in the joint NMS
_SWAP = np.zeros((6, 6))
_SWAP[0, 0] = _SWAP[1, 1] = 1.0
_SWAP[2, 3] = _SWAP[3, 2] = 1.0
_SWAP[4, 4] = _SWAP[5, 5] = -1.0


@dataclass
class InferenceSettings:
    """Post-processing settings.

    score_threshold : lowest score kept; nms_iou : rotated-NMS IoU per pass;
    match_iou : IoU that joins detections of different passes; min_pass_fraction :
    share of the T passes a matched object must appear in; cls_samples : noise samples
    for the Aleatoric Cls. configurations; max_detections : per frame;
    mc_prune_score : in ``batched_head`` and ``anchorwise``, proposals whose foreground
    score in a pass without head dropout is below this skip the T passes (0: none skip).
    per_class : one candidate per class per RoI, per-class NMS at ``class_nms_iou``
        (car, pedestrian, cyclist) and passes matched per class (see the module
        docstring); False: the most probable class per RoI and NMS at ``nms_iou``.
    class_ratio : with ``per_class``, a RoI's candidate of a class whose probability is
        below this share of the RoI's most probable object class's scores 0 (0: every
        class competes; 1: only the most probable, as without ``per_class``).
    cross_class_iou : with ``per_class``, candidates of different classes suppress
        each other (the lower score goes) above this IoU (1: never).
    min_points : fewest returns more than 0.2 m above the ground a detection's
        footprint must hold (:mod:`detector.evidence`); applied where the scan is at
        hand (:meth:`detector.api.Detector.detect_grid` given the points), 0 keeps all.
    rider_ioa : with ``per_class``, a pedestrian detection lying inside a cyclist
        detection that scores at least as high, by at least this share of its area,
        is dropped (a cyclist's rider is not a pedestrian); None (the default) keeps
        them. On the shipped baseline's test frames 0.5 lifts pedestrian AP40 by about
        3 points and leaves the cyclists' unchanged (``docs/design.md``,
        post-processing).
    flip_classes : class indices whose detections are also taken from the grid map
        mirrored across the sensor's x axis, scores averaged over both looks
        (:mod:`detector.flip_tta`; the grid's y range must be symmetric); () (the
        default) runs one look. It doubles the network's work.
    flip_iou : BEV IoU that matches a detection of one look with the other's.
    flip_single_pass : the mirrored look as one pass without dropout, which then only
        re-scores the main look's detections (True), or with the main look's MC scheme
        and T, adding the detections only it finds at half score (False, default).
    """

    score_threshold: float = 0.05
    nms_iou: float = 0.2
    match_iou: float = 0.3
    min_pass_fraction: float = 0.5
    cls_samples: int = 16
    max_detections: int = 100
    mc_prune_score: float = 0.02
    per_class: bool = True
    class_nms_iou: tuple[float, float, float] = (0.2, 0.2, 0.2)
    min_points: int = 5
    class_ratio: float = 0.0
    cross_class_iou: float = 1.0
    rider_ioa: float | None = None
    flip_classes: tuple[int, ...] = ()
    flip_iou: float = 0.3
    flip_single_pass: bool = False

    def __post_init__(self):
        if len(self.class_nms_iou) != len(CLASSES):
            raise ValueError(f"class_nms_iou needs one IoU per class {CLASSES}, got "
                             f"{self.class_nms_iou!r}")
        if self.rider_ioa is not None and not 0 < self.rider_ioa <= 1:
            raise ValueError(f"rider_ioa must be None or in (0, 1], got {self.rider_ioa!r}")
        bad = [c for c in self.flip_classes if not 0 <= int(c) < len(CLASSES)]
        if bad:
            raise ValueError(f"flip_classes must be class indices of {CLASSES}, got "
                             f"{self.flip_classes!r}")
        if not 0 < self.flip_iou <= 1:
            raise ValueError(f"flip_iou must be in (0, 1], got {self.flip_iou!r}")


# -- pure numpy pieces ------------------------------------------------------------------
def predictive_moments(samples: np.ndarray, aleatoric: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 4 with full covariances.

    Parameters
    ----------
    samples : (T, N, D) pass outputs y_t.
    aleatoric : (T, N, D, D) per-pass aleatoric covariances, or (T, N, D) variances,
        or None (zero).

    Returns
    -------
    mean (N, D), epistemic covariance (N, D, D) (1/T normalised), aleatoric (N, D, D).
    """
    y = np.asarray(samples, dtype=np.float64)
    if y.ndim != 3 or y.shape[0] < 1:
        raise ValueError(f"samples must have shape (T>=1, N, D), got {y.shape}")
    mean = y.mean(0)
    r = y - mean
    epi = np.einsum("tni,tnj->nij", r, r) / y.shape[0]
    if aleatoric is None:
        ale = np.zeros_like(epi)
    else:
        a = np.asarray(aleatoric, dtype=np.float64)
        if a.shape == y.shape:
            a = a[..., None] * np.eye(y.shape[-1])
        if a.shape != y.shape + (y.shape[-1],):
            raise ValueError(f"aleatoric must have shape {y.shape} or "
                             f"{y.shape + (y.shape[-1],)}, got {a.shape}")
        ale = a.mean(0)
    return mean, epi, ale


def swap_axes(y: np.ndarray) -> np.ndarray:
    """The same footprint with l and w exchanged: (log w, log l, -sin 2phi, -cos 2phi)."""
    return np.asarray(y) @ _SWAP.T


def canonicalize(mean: np.ndarray, *covs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Swap axes where ``log l < log w`` in ``mean`` (N, 6), covariances (N, 6, 6) alike
    (:func:`uncertain_objects.boxes.canonical_swap`, the one implementation)."""
    return (canonical_swap(mean)[1], *(canonical_swap(mean, c)[2] for c in covs))


def align_to(samples: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample (..., 6), the representation (as is or axis-swapped) nearer ``ref``
    (broadcastable) in (log l, log w, sin, cos); returns (aligned, swapped mask)."""
    s = np.asarray(samples, dtype=np.float64)
    sw = swap_axes(s)
    d0 = np.sum((s[..., 2:] - ref[..., 2:]) ** 2, -1)
    d1 = np.sum((sw[..., 2:] - ref[..., 2:]) ** 2, -1)
    flip = d1 < d0
    return np.where(flip[..., None], sw, s), flip


def _scores_labels(probs: np.ndarray, cls: np.ndarray | None = None, ratio: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Scores and labels of candidates with class probabilities (..., R, 4): the most
    probable object class, or the fixed classes ``cls`` (R,) with their probability,
    zero where it is below ``ratio`` times the candidate's most probable object class's
    (``InferenceSettings.class_ratio``)."""
    if cls is None:
        return probs[..., :3].max(-1), probs[..., :3].argmax(-1)
    idx = np.broadcast_to(np.asarray(cls), probs.shape[:-1])
    score = np.take_along_axis(probs, idx[..., None], -1)[..., 0]
    if ratio > 0:
        score = np.where(score >= ratio * probs[..., :3].max(-1), score, 0.0)
    return score, idx


def match_passes(boxes: list[np.ndarray], scores: list[np.ndarray], iou_threshold: float,
                 labels: list[np.ndarray] | None = None) -> list[np.ndarray]:
    """Cluster detections of T passes: greedy by score, each cluster takes at most one
    detection per pass (its best IoU >= threshold with the seed), of the seed's class
    when ``labels`` are given.

    Returns a list of clusters, each an (n, 2) int array of (pass, index) pairs with
    the seed first.
    """
    from detector.bev_iou import bev_iou_paired

    owner = np.concatenate([np.full(len(b), t) for t, b in enumerate(boxes)]).astype(int)
    local = np.concatenate([np.arange(len(b)) for b in boxes]).astype(int)
    if owner.size == 0:
        return []
    allb = np.concatenate(boxes, 0)
    alls = np.concatenate(scores, 0)
    alll = (np.zeros(len(allb), np.int64) if labels is None
            else np.concatenate(labels).astype(np.int64))
    # rotated IoU is computed lazily, seed by seed, for free boxes of other passes whose
    # circumscribed circles meet the seed's
    rad = 0.5 * np.hypot(allb[:, 2], allb[:, 3])
    free = np.ones(len(allb), bool)
    clusters = []
    for seed in np.argsort(-alls, kind="stable"):
        if not free[seed]:
            continue
        free[seed] = False
        d2 = (allb[:, 0] - allb[seed, 0]) ** 2 + (allb[:, 1] - allb[seed, 1]) ** 2
        cand = np.where(free & (owner != owner[seed]) & (alll == alll[seed])
                        & (d2 < (rad + rad[seed]) ** 2))[0]
        members = [seed]
        if cand.size:
            iou = bev_iou_paired(np.repeat(allb[seed:seed + 1], cand.size, 0), allb[cand])
            cand, iou = cand[iou >= iou_threshold], iou[iou >= iou_threshold]
            order = cand[np.argsort(-iou, kind="stable")]
            _, first = np.unique(owner[order], return_index=True)
            chosen = order[first]
            members.extend(chosen.tolist())
            free[chosen] = False
        m = np.asarray(members)
        clusters.append(np.stack([owner[m], local[m]], 1))
    return clusters


# -- torch side ---------------------------------------------------------------------------
@dataclass
class _Passes:
    """Per-RoI outputs of T passes over (shared or per-pass) proposals, numpy float64.

    y : (T, R, 6) decoded; ale : (T, R, 6, 6); probs : (T, R, 4); cls : (R,) the fixed
    class of each candidate (one per class per RoI), or None (the most probable)."""

    y: np.ndarray
    ale: np.ndarray
    probs: np.ndarray
    cls: np.ndarray | None = None

    def pass_(self, t: int) -> _Passes:
        """Pass t alone (T = 1)."""
        return _Passes(self.y[t:t + 1], self.ale[t:t + 1], self.probs[t:t + 1], self.cls)


def _class_probs(out: HeadOutput, samples: int) -> torch.Tensor:
    if out.cls_logvar is None:
        return torch.softmax(out.cls_logits, -1)
    gen = torch.Generator().manual_seed(0)
    std = torch.exp(0.5 * out.cls_logvar.clamp(-10, 10))
    eps = torch.randn((samples, *out.cls_logits.shape), generator=gen).to(std.device)
    return torch.softmax(out.cls_logits[None] + std[None] * eps, -1).mean(0)


def _decode_passes(out: HeadOutput, rois: torch.Tensor, samples: int,
                   per_class: bool = False) -> _Passes:
    """Decode head outputs (T, R, .) relative to rois (R, 5); with ``per_class``, into
    3 R candidates (RoI r, class c at row 3 r + c)."""
    probs = _class_probs(out, samples)
    if per_class:
        k = len(CLASSES)
        t_, r_ = probs.shape[:2]

        def rows(v):
            if v is None:
                return None
            if not out.per_class:
                v = v.unsqueeze(-2).expand(*v.shape[:-1], k, 6)
            return v.reshape(t_, r_ * k, 6)
        out = HeadOutput(out.cls_logits, rows(out.reg), rows(out.reg_logvar), out.cls_logvar)
        rois = rois.repeat_interleave(k, 0)
        probs = probs.repeat_interleave(k, 1)
    elif out.per_class:  # each pass regresses its most probable class's box
        idx = probs[..., :3].argmax(-1)[..., None, None].expand(*probs.shape[:-1], 1, 6)
        out = HeadOutput(out.cls_logits, out.reg.gather(-2, idx)[..., 0, :],
                         None if out.reg_logvar is None
                         else out.reg_logvar.gather(-2, idx)[..., 0, :], out.cls_logvar)
    y = decode(out.reg, rois).double().cpu().numpy()
    if out.reg_logvar is None:
        ale = np.zeros(y.shape + (6,))
    else:
        a = decode_jacobian(rois).double().cpu().numpy()  # (R, 6, 6)
        var = torch.exp(out.reg_logvar.clamp(-10, 10)).double().cpu().numpy()  # (T, R, 6)
        ale = np.einsum("rij,trj,rkj->trik", a, var, a)
    cls = np.tile(np.arange(len(CLASSES)), rois.shape[0] // len(CLASSES)) if per_class else None
    return _Passes(y, ale, probs.double().cpu().numpy(), cls)


def _class_nms(boxes: np.ndarray, scores: np.ndarray, cls: np.ndarray | None,
               st: InferenceSettings) -> np.ndarray:
    """Rotated NMS of boxes (K, 5): per class at ``class_nms_iou`` when ``cls`` (K,) is
    given, else class-agnostic at ``nms_iou``; kept indices by descending score."""
    from detector.bev_iou import rotated_nms

    if cls is None:
        return rotated_nms(boxes, scores, st.nms_iou)
    kept = []
    for c, iou in enumerate(st.class_nms_iou):
        idx = np.where(cls == c)[0]
        if idx.size:
            kept.append(idx[rotated_nms(boxes[idx], scores[idx], iou)])
    kept = np.concatenate(kept) if kept else np.zeros(0, np.int64)
    kept = kept[np.argsort(-scores[kept], kind="stable")]
    if st.cross_class_iou < 1.0 and kept.size > 1:  # then across classes, more loosely
        kept = kept[rotated_nms(boxes[kept], scores[kept], st.cross_class_iou)]
    return kept


def _nms(y: np.ndarray, scores: np.ndarray, st: InferenceSettings,
         cls: np.ndarray | None = None) -> np.ndarray:
    keep = np.where(scores >= st.score_threshold)[0]
    if keep.size == 0:
        return keep
    k = _class_nms(params_to_boxes_np(y[keep]), scores[keep],
                   None if cls is None else cls[keep], st)
    return keep[k][: st.max_detections]


def _anchorwise(p: _Passes, st: InferenceSettings) -> Detections:
    mean, epi, ale = predictive_moments(p.y, p.ale)
    mean, epi, ale = canonicalize(mean, epi, ale)
    probs = p.probs.mean(0)
    scores, labels = _scores_labels(probs, p.cls, st.class_ratio)
    keep = _nms(mean, scores, st, p.cls)
    return Detections(mean, epi, ale, scores, labels, probs).select(keep)


def _joint_rotated_nms(passes: list[_Passes], st: InferenceSettings) -> list[np.ndarray]:
    """Rotated NMS of every pass in one call: each pass is shifted far along x, so boxes
    of different passes never overlap and only pairs within a pass are clipped."""
    cand = []
    for t, p in enumerate(passes):  # each p has T=1
        scores, _ = _scores_labels(p.probs[0], p.cls, st.class_ratio)
        idx = np.where(scores >= st.score_threshold)[0]
        cand.append((t, idx, scores[idx]))
    boxes = np.concatenate([params_to_boxes_np(passes[t].y[0][idx])
                            + [_PASS_SHIFT * t, 0, 0, 0, 0] for t, idx, _ in cand])
    allscores = np.concatenate([sc for _, _, sc in cand])
    owner = np.concatenate([np.full(len(idx), t) for t, idx, _ in cand]).astype(int)
    local = np.concatenate([idx for _, idx, _ in cand]).astype(int)
    cls = (None if passes[0].cls is None
           else np.concatenate([passes[t].cls[idx] for t, idx, _ in cand]))
    kept = _class_nms(boxes, allscores, cls, st) if len(boxes) else np.zeros(0, int)
    return [local[kept[owner[kept] == t]] for t in range(len(passes))]


def _shared_overlap(p: _Passes, st: InferenceSettings) -> np.ndarray:
    """Overlap graph (R, R) bool, IoU > nms_iou, of the mean decoded boxes of passes
    over shared proposals (a box moves by centimetres between dropout passes)."""
    from detector.bev_iou import bev_iou

    live_score = _scores_labels(p.probs, p.cls, st.class_ratio)[0].max(0)
    live = np.where(live_score >= st.score_threshold)[0]
    over = np.zeros((p.y.shape[1],) * 2, bool)
    if live.size:
        mean = canonicalize(p.y[:, live].mean(0))[0]
        b = params_to_boxes_np(mean)
        iou = bev_iou(b, b)
        if p.cls is None:
            over[np.ix_(live, live)] = iou > st.nms_iou
        else:
            c = p.cls[live]
            thr = np.asarray(st.class_nms_iou)[c]
            over[np.ix_(live, live)] = (((iou > thr[:, None]) & (c[:, None] == c[None, :]))
                                        | (iou > st.cross_class_iou))
    return over


def _greedy_nms(scores: np.ndarray, idx: np.ndarray, over: np.ndarray) -> np.ndarray:
    """Greedy NMS of candidates ``idx`` by ``scores`` on a precomputed overlap graph."""
    order = idx[np.argsort(-scores[idx], kind="stable")]
    suppressed = np.zeros(over.shape[0], bool)
    keep = []
    for i in order:
        if not suppressed[i]:
            keep.append(i)
            suppressed |= over[i]
    return np.asarray(keep, dtype=np.int64)


def _postprocess_passes(passes: list[_Passes], st: InferenceSettings,
                        overlap: np.ndarray | None = None) -> Detections:
    """Per-pass NMS, matching across passes, moments per matched object. ``overlap``:
    a shared overlap graph for passes over the same proposals (else rotated NMS per
    pass)."""
    t_count = len(passes)
    fixed = passes[0].cls  # None for every pass, or a class per candidate of each
    if overlap is not None:
        kept_per_pass = []
        for p in passes:
            scores, _ = _scores_labels(p.probs[0], p.cls, st.class_ratio)
            idx = np.where(scores >= st.score_threshold)[0]
            kept_per_pass.append(_greedy_nms(scores, idx, overlap))
    else:
        kept_per_pass = _joint_rotated_nms(passes, st)
    per_y, per_ale, per_probs, per_boxes, per_scores, per_cls = [], [], [], [], [], []
    for t, p in enumerate(passes):
        keep = kept_per_pass[t][: st.max_detections]
        y, ale = canonicalize(p.y[0][keep], p.ale[0][keep])
        probs = p.probs[0][keep]
        per_y.append(y)
        per_ale.append(ale)
        per_probs.append(probs)
        per_boxes.append(params_to_boxes_np(y))
        cls = None if fixed is None else p.cls[keep]
        per_scores.append(_scores_labels(probs, cls, st.class_ratio)[0])
        per_cls.append(cls)
    clusters = match_passes(per_boxes, per_scores, st.match_iou,
                            None if fixed is None else per_cls)
    need = max(1, math.ceil(st.min_pass_fraction * t_count))
    out = []
    bg = np.array([0.0, 0.0, 0.0, 1.0])
    for c in clusters:
        if len(c) < need:
            continue
        ys = np.stack([per_y[t][i] for t, i in c])
        ales = np.stack([per_ale[t][i] for t, i in c])
        ys, flip = align_to(ys, ys[0])
        ales = np.where(flip[:, None, None], _SWAP @ ales @ _SWAP.T, ales)
        mean, epi, ale = predictive_moments(ys[:, None], ales[:, None])
        probs = (np.sum([per_probs[t][i] for t, i in c], 0) + (t_count - len(c)) * bg) / t_count
        label = -1 if fixed is None else per_cls[c[0, 0]][c[0, 1]]
        out.append((mean[0], epi[0], ale[0], probs, label))
    if not out:
        return Detections.empty()
    mean = np.stack([o[0] for o in out])
    epi, ale = np.stack([o[1] for o in out]), np.stack([o[2] for o in out])
    mean, epi, ale = canonicalize(mean, epi, ale)
    probs = np.stack([o[3] for o in out])
    scores, labels = _scores_labels(probs, None if fixed is None
                                    else np.array([o[4] for o in out], np.int64),
                                    st.class_ratio)
    det = Detections(mean, epi, ale, scores, labels, probs)
    keep = np.where(scores >= st.score_threshold)[0]
    return det.select(keep[np.argsort(-scores[keep], kind="stable")][: st.max_detections])


def drop_riders(det: Detections, ioa: float | None) -> Detections:
    """Without the pedestrian detections that lie inside a cyclist detection scoring at
    least as high, by at least ``ioa`` of their area (``InferenceSettings.rider_ioa``;
    None keeps all)."""
    from detector.bev_iou import bev_iou

    ped, cyc = CLASSES.index("Pedestrian"), CLASSES.index("Cyclist")
    p, c = np.flatnonzero(det.labels == ped), np.flatnonzero(det.labels == cyc)
    if ioa is None or not len(p) or not len(c):
        return det
    b = det.boxes
    iou = bev_iou(b[p], b[c])
    area_p, area_c = b[p, 2] * b[p, 3], b[c, 2] * b[c, 3]
    inside = iou * (area_p[:, None] + area_c[None, :]) / (1 + iou) / area_p[:, None]
    rider = ((inside >= ioa) & (det.scores[c][None, :] >= det.scores[p][:, None])).any(1)
    return det.select(np.setdiff1d(np.arange(len(det)), p[rider]))


def run_inference(model: TwoStageDetector, grid: torch.Tensor, geo: GridGeometry, T: int,
                  mode: MCMode | str, settings: InferenceSettings | None = None
                  ) -> Detections:
    """Detect objects in one grid map (1, C, H, W) with scheme ``mode`` and T passes.

    T is ignored (one pass) for ``deterministic`` and for configurations without
    dropout. Returns :class:`Detections` in the grid's sensor frame.
    """
    st = settings or InferenceSettings()
    width = grid.shape[-1] * geo.cell
    if st.flip_classes and abs(2.0 * geo.y0 + width) > 1e-6 * max(width, 1.0):
        raise ValueError(f"flip_classes needs a grid symmetric about y = 0, got y from "
                         f"{geo.y0:g} to {geo.y0 + width:g} m (the mirror augmentation off: "
                         f"load_detector(..., flip_tta=()) or --flip-tta none)")
    det = _run_inference(model, grid, geo, T, mode, st)
    if st.flip_classes:
        from detector.flip_tta import fuse_mirrored, mirror_detections

        look = (1, MCMode.DETERMINISTIC) if st.flip_single_pass else (T, mode)
        flipped = mirror_detections(_run_inference(model, grid.flip(-1), geo, *look, st))
        det = fuse_mirrored(det, flipped, st.flip_classes, st.flip_iou, st.score_threshold,
                            add_unconfirmed=not st.flip_single_pass)
    return drop_riders(det, st.rider_ioa) if st.per_class else det


@torch.no_grad()
def _run_inference(model: TwoStageDetector, grid: torch.Tensor, geo: GridGeometry, T: int,
                   mode: MCMode | str, st: InferenceSettings) -> Detections:
    mode = MCMode.parse(mode)
    if isinstance(T, bool) or not isinstance(T, (int, np.integer)) or T < 1:
        raise ValueError(f"T must be an integer >= 1, got {T!r}")
    if grid.ndim != 4 or grid.shape[0] != 1:
        raise ValueError(f"grid must have shape (1, C, H, W), got {tuple(grid.shape)}")
    model.eval()
    stochastic = model.config.has_dropout and mode is not MCMode.DETERMINISTIC
    T = int(T) if stochastic else 1
    set_mc_dropout(model, stochastic)
    try:
        if mode is MCMode.FULL_PASSES or not stochastic:
            passes = []
            for _ in range(T):
                props, out = model(grid, geo)
                passes.append(_decode_passes(_unsqueeze(out), props[0], st.cls_samples,
                                             st.per_class))
            if not stochastic and mode is not MCMode.FULL_PASSES:
                return _anchorwise(passes[0], st)
            return _postprocess_passes(passes, st)
        return _batched(model, grid, geo, T, mode, st)
    finally:
        set_mc_dropout(model, False)


def _unsqueeze(out: HeadOutput) -> HeadOutput:
    def f(x):
        return None if x is None else x[None]
    return HeadOutput(f(out.cls_logits), f(out.reg), f(out.reg_logvar), f(out.cls_logvar),
                      out.per_class)


def _batched(model: TwoStageDetector, grid: torch.Tensor, geo: GridGeometry, T: int,
             mode: MCMode, st: InferenceSettings) -> Detections:
    sites = model.config.dropout_sites
    feats = model.backbone(grid)
    anchors = model.anchors(feats.shape[2], feats.shape[3], geo)
    if "rpn" in sites and mode is MCMode.BATCHED_HEAD:
        rpn = model.rpn(feats.expand(T, -1, -1, -1))
        props = [p[0] for p in model.propose(rpn, anchors, model.num_rois, model.pre_nms)]
        passes = []
        for t in range(T):
            out = model.head(model.pool_rois(feats, [props[t]], geo, grid))
            passes.append(_decode_passes(_unsqueeze(out), props[t], st.cls_samples,
                                         st.per_class))
        return _postprocess_passes(passes, st)
    rpn = model.rpn(feats)
    rois = model.propose(rpn, anchors, model.num_rois, model.pre_nms)[0][0]
    pooled = model.pool_rois(feats, [rois], geo, grid)
    if st.mc_prune_score > 0 and rois.shape[0]:
        # proposals that a pass without dropout scores as clear background skip the
        # T passes: their MC mean score would not reach the score threshold
        set_mc_dropout(model.head, False)
        probs = _class_probs(model.head(pooled), st.cls_samples)
        set_mc_dropout(model.head, True)
        keep = torch.nonzero(probs[:, :3].max(1).values >= st.mc_prune_score).flatten()
        rois, pooled = rois[keep], pooled[keep]
    r = pooled.shape[0]
    if "roi_conv" in sites:
        flat = model.head.features(pooled.repeat(T, 1)).view(T, r, -1)
    else:
        flat = model.head.features(pooled)[None].expand(T, -1, -1)
    p = _decode_passes(model.head.fully_connected(flat), rois, st.cls_samples, st.per_class)
    if mode is MCMode.ANCHORWISE:
        return _anchorwise(p, st)
    return _postprocess_passes([p.pass_(t) for t in range(T)], st, _shared_overlap(p, st))

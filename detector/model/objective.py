"""The training objective: RPN and head losses of one batch for any configuration.

RPN: focal loss on objectness (MC-integrated over learned logit noise for Aleatoric
Cls. + RPN Cls.), smooth-L1 on anchor-relative regression of positive anchors.
Head: softmax cross-entropy (MC-integrated for the Aleatoric Cls. configurations) on
sampled RoIs, and on foreground RoIs smooth-L1, Kendall's Gaussian NLL (Aleatoric L2)
or the Laplace NLL (Aleatoric L1, L1 & Dropout) of the proposal-relative regression.
Ground-truth boxes (and, with ``jitter`` > 0, perturbed copies of them) join the
proposals during training; labels the batch marks as ignored (too few points) count
neither as objects nor as background (:mod:`detector.model.targets`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F

from detector.model.anchors import anchor_classes
from detector.model.configs import Likelihood
from detector.model.detector import GridBatch, TwoStageDetector
from detector.model.losses import (
    gaussian_nll,
    laplace_nll,
    mc_sigmoid_focal,
    mc_softmax_ce,
    sigmoid_focal_loss,
    smooth_l1,
)
from detector.model.targets import (
    TargetRule,
    assign_anchors,
    assign_rois,
    jitter_boxes,
    sample_rois,
)

__all__ = ["LossTerms", "compute_losses"]

# Head cross-entropy weights: car, pedestrian, cyclist, background (rare classes count
# more).
_CLS_WEIGHT = torch.tensor([1.0, 2.0, 2.0, 1.0])
_RPN_POS_WEIGHT = torch.tensor([1.0, 3.0, 3.0])


@dataclass
class LossTerms:
    """Scalar loss tensors of one batch; ``total`` is what is minimised."""

    rpn_cls: torch.Tensor
    rpn_reg: torch.Tensor
    head_cls: torch.Tensor
    head_reg: torch.Tensor

    @property
    def total(self) -> torch.Tensor:
        return self.rpn_cls + 2.0 * self.rpn_reg + self.head_cls + self.head_reg

    def as_floats(self) -> dict[str, float]:
        return {"loss": float(self.total.detach()), "rpn_cls": float(self.rpn_cls.detach()),
                "rpn_reg": float(self.rpn_reg.detach()), "head_cls": float(self.head_cls.detach()),
                "head_reg": float(self.head_reg.detach())}


def compute_losses(model: TwoStageDetector, batch: GridBatch, num_rois: int = 128,
                   pre_nms: int = 1000, generator: torch.Generator | None = None,
                   rule: TargetRule | None = None, jitter: int = 0) -> LossTerms:
    """Forward a batch in training mode and return its loss terms.

    ``rule``: how RoIs are labelled (default :class:`TargetRule`); ``jitter``: perturbed
    copies of each ground-truth box added as RoIs."""
    rule = rule or TargetRule()
    cfg = model.config
    geo = batch.geometry
    feats = model.backbone(batch.grid)
    rpn = model.rpn(feats)
    anchors = model.anchors(feats.shape[2], feats.shape[3], geo)
    acls = anchor_classes(feats.device).repeat(feats.shape[2] * feats.shape[3])
    nb = batch.grid.shape[0]

    cls_terms, reg_terms, n_pos = [], [], 0
    for b in range(nb):
        labels, reg_t = assign_anchors(anchors, acls, batch.boxes[b], batch.labels[b],
                                       batch.ignored_boxes(b))
        valid = labels >= 0
        if cfg.cls_noise_rpn:
            fl = mc_sigmoid_focal(rpn.obj_logits[b][valid], rpn.obj_logvar[b][valid],
                                  labels[valid], generator=generator)
        else:
            fl = sigmoid_focal_loss(rpn.obj_logits[b][valid], labels[valid])
        # positives of the rare classes weigh more (car 1, pedestrian 3, cyclist 3)
        w = torch.where(labels[valid] == 1, _RPN_POS_WEIGHT.to(fl.device)[acls[valid]], 1.0)
        pos = labels == 1
        cls_terms.append((fl * w).sum())
        reg_terms.append(smooth_l1(rpn.reg[b][pos] - reg_t[pos]).sum())
        n_pos += int(pos.sum())
    norm = max(n_pos, 1)
    rpn_cls = torch.stack(cls_terms).sum() / norm
    rpn_reg = torch.stack(reg_terms).sum() / norm

    props = model.propose(rpn, anchors, num_rois, pre_nms)
    rois, cls_t, reg_t = [], [], []
    for b in range(nb):
        extra = torch.cat([batch.boxes[b], jitter_boxes(batch.boxes[b], jitter, generator)], 0)
        r = torch.cat([props[b][0], extra], 0)
        score = torch.cat([props[b][1], extra.new_zeros(extra.shape[0])])
        c, t = assign_rois(r, batch.boxes[b], batch.labels[b], rule, batch.ignored_boxes(b))
        keep = sample_rois(c, generator, scores=score, hard_share=rule.hard_bg)
        rois.append(r[keep])
        cls_t.append(c[keep])
        reg_t.append(t[keep])
    out = model.head(model.pool_rois(feats, rois, geo, batch.grid))
    cls_t, reg_t = torch.cat(cls_t), torch.cat(reg_t)
    if cfg.cls_noise_head:
        w = _CLS_WEIGHT.to(cls_t.device)[cls_t]
        head_cls = (mc_softmax_ce(out.cls_logits, out.cls_logvar, cls_t, generator=generator)
                    * w).sum() / w.sum()
    else:
        head_cls = F.cross_entropy(out.cls_logits, cls_t, weight=_CLS_WEIGHT.to(cls_t.device))
    fg = cls_t < 3
    if fg.any():
        reg, logvar = out.for_class(cls_t.clamp(0, 2))
        res = reg[fg] - reg_t[fg]
        if cfg.likelihood is Likelihood.GAUSSIAN:
            head_reg = gaussian_nll(res, logvar[fg]).sum(1).mean()
        elif cfg.likelihood is Likelihood.LAPLACE:
            head_reg = laplace_nll(res, logvar[fg]).sum(1).mean()
        else:
            head_reg = smooth_l1(res).sum(1).mean()
    else:
        head_reg = out.reg.sum() * 0.0
    return LossTerms(rpn_cls, rpn_reg, head_cls, head_reg)

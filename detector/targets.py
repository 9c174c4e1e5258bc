"""Training targets: anchor labels for the RPN and class/regression targets for RoIs.

Assignment uses the axis-aligned IoU of boxes turned to the nearest of 0/90 degrees
(:func:`detector.model.anchors.nearest_bev`); anchors are axis-aligned already.
"""

from __future__ import annotations

import torch

from detector.model.anchors import aligned_iou, nearest_bev
from detector.model.box_coding import encode

__all__ = ["assign_anchors", "assign_rois", "sample_rois", "ANCHOR_IOU", "ROI_FG_IOU",
           "ROI_FG_RADIUS", "ROI_BG_IOU"]

# (positive, negative) IoU thresholds per class: car, pedestrian, cyclist. Anchors are
# 0.64 m apart at the default cells, so an object between two anchor centres overlaps
# its best anchor by less than at finer strides: the thresholds are lower than
# SECOND's (0.6/0.45, 0.5/0.35).
ANCHOR_IOU = ((0.5, 0.35), (0.3, 0.15), (0.35, 0.2))
ROI_FG_IOU = (0.5, 0.35, 0.4)
ROI_FG_RADIUS = (0.6, 0.3, 0.4)  # [m]
ROI_BG_IOU = 0.2


def assign_anchors(anchors: torch.Tensor, anchor_cls: torch.Tensor, gt_boxes: torch.Tensor,
                   gt_labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Label anchors (K, 5) of classes ``anchor_cls`` (K,) against ground truth (G, 5).

    Returns
    -------
    labels : (K,) float, 1 positive, 0 negative, -1 ignored.
    reg_targets : (K, 6) anchor-relative targets (valid where labels == 1).
    """
    k = anchors.shape[0]
    labels = torch.zeros(k, device=anchors.device)
    reg = torch.zeros(k, 6, device=anchors.device)
    if gt_boxes.shape[0] == 0:
        return labels, reg
    iou = aligned_iou(nearest_bev(anchors), nearest_bev(gt_boxes))  # (K, G)
    iou = torch.where(anchor_cls[:, None] == gt_labels[None, :], iou, torch.zeros_like(iou))
    best, idx = iou.max(1)
    pos_t = torch.tensor([t[0] for t in ANCHOR_IOU], device=anchors.device)[anchor_cls]
    neg_t = torch.tensor([t[1] for t in ANCHOR_IOU], device=anchors.device)[anchor_cls]
    labels[(best >= neg_t) & (best < pos_t)] = -1
    pos = best >= pos_t
    # every object keeps its best anchor (if it overlaps one at all)
    gbest, gidx = iou.max(0)
    forced = gidx[gbest > 0]
    pos[forced] = True
    idx[gidx[gbest > 0]] = torch.nonzero(gbest > 0).flatten()
    labels[pos] = 1
    reg[pos] = encode(gt_boxes[idx[pos]], anchors[pos])
    return labels, reg


def assign_rois(rois: torch.Tensor, gt_boxes: torch.Tensor, gt_labels: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Class targets (R,) long (0..2 object, 3 background, -1 ignore) and proposal-relative
    regression targets (R, 6) for RoIs (R, 5).

    A RoI is foreground for its best-overlapping object when the IoU reaches the class's
    ``ROI_FG_IOU`` or its centre lies within the class's ``ROI_FG_RADIUS`` [m] of the
    object's centre (IoU alone is too harsh on pedestrians, where a 0.3 m offset halves
    it); it is ignored up to twice that radius or from ``ROI_BG_IOU``, else background.
    """
    r = rois.shape[0]
    cls = torch.full((r,), 3, dtype=torch.long, device=rois.device)
    reg = torch.zeros(r, 6, device=rois.device)
    if gt_boxes.shape[0] == 0 or r == 0:
        return cls, reg
    iou = aligned_iou(nearest_bev(rois), nearest_bev(gt_boxes))
    dist = torch.cdist(rois[:, :2], gt_boxes[:, :2])  # (R, G) centre distances [m]
    radius = torch.tensor(ROI_FG_RADIUS, device=rois.device)[gt_labels]  # (G,)
    # match by IoU, or by centre distance where the IoU is low
    score = torch.maximum(iou, 1.0 - dist / (2 * radius[None, :]))
    _, idx = score.max(1)
    best = iou.gather(1, idx[:, None])[:, 0]
    near = dist.gather(1, idx[:, None])[:, 0]
    lab = gt_labels[idx]
    fg_t = torch.tensor(ROI_FG_IOU, device=rois.device)[lab]
    fg = (best >= fg_t) | (near <= radius[idx])
    ignore = ~fg & ((best >= ROI_BG_IOU) | (near <= 2 * radius[idx]))
    cls[ignore] = -1
    cls[fg] = lab[fg]
    reg[fg] = encode(gt_boxes[idx[fg]], rois[fg])
    return cls, reg


def sample_rois(cls: torch.Tensor, generator: torch.Generator | None = None,
                bg_ratio: int = 3, min_bg: int = 32) -> torch.Tensor:
    """Indices of the RoIs to train on: every foreground RoI and at most
    ``max(bg_ratio * n_fg, min_bg)`` random background RoIs."""
    fg = torch.nonzero((cls >= 0) & (cls < 3)).flatten()
    bg = torch.nonzero(cls == 3).flatten()
    n_bg = min(bg.numel(), max(bg_ratio * fg.numel(), min_bg))
    perm = torch.randperm(bg.numel(), generator=generator)[:n_bg].to(bg.device)
    return torch.cat([fg, bg[perm]])

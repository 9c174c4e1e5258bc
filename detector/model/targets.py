"""Training targets: anchor labels for the RPN and class/regression targets for RoIs.

Assignment uses the axis-aligned IoU of boxes turned to the nearest of 0/90 degrees
(:func:`detector.model.anchors.nearest_bev`); anchors are axis-aligned already.

Two recipes (``docs/design.md``, detector training), chosen by :class:`TargetRule`:

- ``TargetRule.legacy()``, the rule the first bundled weights were trained with: RoIs
  are foreground at a per-class IoU (0.5 / 0.35 / 0.4) *or* within a centre radius;
  every label counts, whatever its point count.
- ``TargetRule()`` (the default): RoIs are foreground at IoU >= 0.5 for every class
  (the benchmark's pedestrian and cyclist threshold), with no radius rule; labels with
  too few points are *ignored*: anchors and RoIs that overlap them are neither
  positive nor negative, so the network is not taught to fire on empty cells nor to
  call a real object background.
- ``TargetRule(nested_ioa=0.8)`` (recipe ``small_objects_nested``) also labels *nested*
  RoIs: a RoI in the ignore band whose footprint and its object's are nested (the
  smaller lies inside the larger by ``nested_ioa`` of its area) is foreground of that
  object, so a pedestrian-sized proposal on a cyclist is taught "cyclist" and a
  cyclist-sized one on a pedestrian "pedestrian". Under the default rule those RoIs
  (IoU about 0.45: 0.48 m2 inside 1.06 m2) are ignored, and the head's class there is
  untrained: on the shipped baseline, pedestrian detections on cyclists and cyclist
  detections on pedestrians were 133 of the 262 and 121 of the 169 confident false
  positives of those classes on 300 test frames (``docs/design.md``, detector training).

Anchor thresholds stay lower than SECOND's (0.6/0.45, 0.5/0.35) in both: anchors are
0.64 m apart at the default cells, so a pedestrian between two anchor centres overlaps
its best anchor by about 0.4 (the median), and SECOND's 0.5 would leave most of them
with only their forced match.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from detector.bev_iou import bev_iou_paired
from detector.model.anchors import aligned_iou, nearest_bev
from detector.model.box_coding import encode

__all__ = ["TargetRule", "assign_anchors", "assign_rois", "sample_rois", "jitter_boxes",
           "nested_share", "ANCHOR_IOU"]

# (positive, negative) IoU thresholds per class: car, pedestrian, cyclist.
ANCHOR_IOU = ((0.5, 0.35), (0.3, 0.15), (0.35, 0.2))


@dataclass(frozen=True)
class TargetRule:
    """How RoIs become foreground, background or ignored.

    roi_fg_iou : per-class IoU (car, pedestrian, cyclist) from which a RoI is
        foreground for its best-overlapping object.
    roi_fg_radius : per-class centre distance [m] within which a RoI is foreground
        too (None: IoU only); RoIs up to twice the radius are ignored.
    roi_bg_iou : IoU from which a non-foreground RoI is ignored rather than background.
    hard_bg : share of the background RoIs of a batch taken by highest objectness
        (the rest at random).
    nested_ioa : None, or the share of the smaller footprint's area that must lie in
        the larger for a RoI in the ignore band (IoU in [roi_bg_iou, roi_fg_iou)) to be
        foreground of its best-overlapping object (nested RoIs, see the module notes).
    """

    roi_fg_iou: tuple[float, float, float] = (0.5, 0.5, 0.5)
    roi_fg_radius: tuple[float, float, float] | None = None
    roi_bg_iou: float = 0.25
    hard_bg: float = 0.5
    nested_ioa: float | None = None

    def __post_init__(self):
        if len(self.roi_fg_iou) != 3 or not all(0 < t <= 1 for t in self.roi_fg_iou):
            raise ValueError(f"roi_fg_iou must be three IoUs in (0, 1], got {self.roi_fg_iou}")
        if not 0 <= self.roi_bg_iou <= min(self.roi_fg_iou):
            raise ValueError(f"roi_bg_iou must be in [0, min(roi_fg_iou)], got "
                             f"{self.roi_bg_iou}")
        if not 0 <= self.hard_bg <= 1:
            raise ValueError(f"hard_bg must be in [0, 1], got {self.hard_bg}")
        if self.nested_ioa is not None and not 0 < self.nested_ioa <= 1:
            raise ValueError(f"nested_ioa must be None or in (0, 1], got {self.nested_ioa}")

    @classmethod
    def legacy(cls) -> TargetRule:
        """The first recipe's rule (the weights bundled before the small-object recipe)."""
        return cls(roi_fg_iou=(0.5, 0.35, 0.4), roi_fg_radius=(0.6, 0.3, 0.4),
                   roi_bg_iou=0.2, hard_bg=0.0)


def nested_share(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(K,) share of the smaller footprint's area of each pair of boxes a (K, 5) and
    b (K, 5) that lies in the larger one (rotated BEV intersection; 1 when one
    contains the other)."""
    if a.shape[0] == 0:
        return a.new_zeros(0)
    an, bn = a.detach().double().cpu().numpy(), b.detach().double().cpu().numpy()
    iou = torch.as_tensor(bev_iou_paired(an, bn), dtype=a.dtype, device=a.device)
    area_a, area_b = a[:, 2] * a[:, 3], b[:, 2] * b[:, 3]
    inter = iou * (area_a + area_b) / (1 + iou)
    return inter / torch.minimum(area_a, area_b).clamp(min=1e-9)


def _ignored_overlap(boxes: torch.Tensor, ignored: torch.Tensor | None, iou_min: float
                     ) -> torch.Tensor:
    """(K,) bool: boxes overlapping any ignored box (M, 5) by at least ``iou_min``."""
    if ignored is None or ignored.shape[0] == 0 or boxes.shape[0] == 0:
        return torch.zeros(boxes.shape[0], dtype=torch.bool, device=boxes.device)
    iou = aligned_iou(nearest_bev(boxes), nearest_bev(ignored))
    return (iou >= iou_min).any(1)


def assign_anchors(anchors: torch.Tensor, anchor_cls: torch.Tensor, gt_boxes: torch.Tensor,
                   gt_labels: torch.Tensor, ignored: torch.Tensor | None = None
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Label anchors (K, 5) of classes ``anchor_cls`` (K,) against ground truth (G, 5).

    ``ignored`` (M, 5): labels that count neither way (too few points); anchors that
    overlap one by more than the lowest negative threshold are ignored.

    Returns
    -------
    labels : (K,) float, 1 positive, 0 negative, -1 ignored.
    reg_targets : (K, 6) anchor-relative targets (valid where labels == 1).
    """
    k = anchors.shape[0]
    labels = torch.zeros(k, device=anchors.device)
    reg = torch.zeros(k, 6, device=anchors.device)
    if gt_boxes.shape[0]:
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
        idx[forced] = torch.nonzero(gbest > 0).flatten()
        labels[pos] = 1
        reg[pos] = encode(gt_boxes[idx[pos]], anchors[pos])
    skip = _ignored_overlap(anchors, ignored, min(t[1] for t in ANCHOR_IOU)) & (labels != 1)
    labels[skip] = -1
    return labels, reg


def assign_rois(rois: torch.Tensor, gt_boxes: torch.Tensor, gt_labels: torch.Tensor,
                rule: TargetRule | None = None, ignored: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Class targets (R,) long (0..2 object, 3 background, -1 ignore) and proposal-relative
    regression targets (R, 6) for RoIs (R, 5), by ``rule`` (default ``TargetRule()``).

    A RoI is foreground for its best-overlapping object when the IoU reaches the class's
    ``rule.roi_fg_iou`` (or, with ``rule.roi_fg_radius``, its centre lies within that
    radius of the object's centre); it is ignored from ``rule.roi_bg_iou`` (or within
    twice the radius), and when it overlaps an ``ignored`` label (M, 5) by
    ``rule.roi_bg_iou``; else background. With ``rule.nested_ioa``, a RoI in the
    ignore band whose footprint and its object's are nested is foreground too.
    """
    rule = rule or TargetRule()
    r = rois.shape[0]
    cls = torch.full((r,), 3, dtype=torch.long, device=rois.device)
    reg = torch.zeros(r, 6, device=rois.device)
    if r == 0:
        return cls, reg
    if gt_boxes.shape[0]:
        iou = aligned_iou(nearest_bev(rois), nearest_bev(gt_boxes))
        if rule.roi_fg_radius is not None:
            dist = torch.cdist(rois[:, :2], gt_boxes[:, :2])  # (R, G) centre distances [m]
            radius = torch.tensor(rule.roi_fg_radius, device=rois.device)[gt_labels]  # (G,)
            # match by IoU, or by centre distance where the IoU is low
            _, idx = torch.maximum(iou, 1.0 - dist / (2 * radius[None, :])).max(1)
            near = dist.gather(1, idx[:, None])[:, 0]
            rad = radius[idx]
        else:
            _, idx = iou.max(1)
            near = torch.full((r,), float("inf"), device=rois.device)
            rad = torch.zeros(r, device=rois.device)
        best = iou.gather(1, idx[:, None])[:, 0]
        lab = gt_labels[idx]
        fg_t = torch.tensor(rule.roi_fg_iou, device=rois.device)[lab]
        fg = (best >= fg_t) | (near <= rad)
        if rule.nested_ioa is not None:
            band = ~fg & (best >= rule.roi_bg_iou)
            if band.any():
                fg[band] = nested_share(rois[band], gt_boxes[idx[band]]) >= rule.nested_ioa
        ignore = ~fg & ((best >= rule.roi_bg_iou) | (near <= 2 * rad))
        cls[ignore] = -1
        cls[fg] = lab[fg]
        reg[fg] = encode(gt_boxes[idx[fg]], rois[fg])
    skip = _ignored_overlap(rois, ignored, max(rule.roi_bg_iou, 1e-6)) & (cls == 3)
    cls[skip] = -1
    return cls, reg


def sample_rois(cls: torch.Tensor, generator: torch.Generator | None = None,
                bg_ratio: int = 3, min_bg: int = 32, scores: torch.Tensor | None = None,
                hard_share: float = 0.0) -> torch.Tensor:
    """Indices of the RoIs to train on: every foreground RoI and at most
    ``max(bg_ratio * n_fg, min_bg)`` background RoIs, a share ``hard_share`` of them
    those of highest ``scores`` (R,) (hard negatives: objectness of the proposal), the
    rest at random."""
    fg = torch.nonzero((cls >= 0) & (cls < 3)).flatten()
    bg = torch.nonzero(cls == 3).flatten()
    n_bg = min(bg.numel(), max(bg_ratio * fg.numel(), min_bg))
    n_hard = int(round(hard_share * n_bg)) if scores is not None else 0
    hard = bg[torch.argsort(scores[bg], descending=True)[:n_hard]] if n_hard else bg[:0]
    rest = bg if not n_hard else bg[~torch.isin(bg, hard)]
    perm = torch.randperm(rest.numel(), generator=generator)[:n_bg - n_hard].to(bg.device)
    return torch.cat([fg, hard, rest[perm]])


def jitter_boxes(boxes: torch.Tensor, copies: int, generator: torch.Generator | None = None,
                 shift: float = 0.1, scale: float = 0.1, yaw: float = 0.15) -> torch.Tensor:
    """``copies`` perturbed copies (copies * G, 5) of boxes (G, 5), as extra foreground
    RoIs for the head: centres moved by up to ``shift`` times the box's length / width
    along / across its heading, sizes scaled by up to ``1 +- scale``, yaw turned by up
    to ``yaw`` [rad] (uniform)."""
    if copies < 1 or boxes.shape[0] == 0:
        return boxes.new_zeros(0, 5)
    b = boxes.repeat(copies, 1)
    u = torch.rand(b.shape[0], 5, generator=generator).to(b.device) * 2 - 1
    out = b.clone()
    along, across = u[:, 0] * shift * b[:, 2], u[:, 1] * shift * b[:, 3]
    c, s = torch.cos(b[:, 4]), torch.sin(b[:, 4])
    out[:, 0] = b[:, 0] + along * c - across * s
    out[:, 1] = b[:, 1] + along * s + across * c
    out[:, 2] = b[:, 2] * (1 + scale * u[:, 2])
    out[:, 3] = b[:, 3] * (1 + scale * u[:, 3])
    out[:, 4] = b[:, 4] + yaw * u[:, 4]
    return out

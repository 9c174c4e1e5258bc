"""The two-stage detector: backbone -> RPN -> rotated RoI pooling -> head.

Stages are explicit methods so that the MC schemes of :mod:`detector.inference` can
recompute only what dropout makes random. Grid maps are (B, C, H, W) with H along the
sensor x axis and W along y; ``GridGeometry`` says where the grid lies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from detector.model.anchors import NUM_ANCHORS, aligned_iou, make_anchors, nearest_bev
from detector.model.backbone import FEATURE_STRIDE, Backbone
from detector.model.box_coding import decode, params_to_boxes
from detector.model.configs import DetectorConfig, get_config
from detector.model.head import Head, HeadOutput
from detector.model.roi_pool import rotated_roi_pool, rotated_window
from detector.model.rpn import RPN, RPNOutput

__all__ = ["TwoStageDetector", "GridGeometry", "GridBatch", "nms_aligned", "PROPOSAL_SHARE"]

# Share of the proposals given to car, pedestrian and cyclist anchors.
PROPOSAL_SHARE = (0.5, 0.3, 0.2)


@dataclass(frozen=True)
class GridGeometry:
    """Placement of a grid map: corner (x0, y0) [m] (sensor frame) and cell size [m]."""

    x0: float
    y0: float
    cell: float

    @property
    def step(self) -> float:
        """Feature cell size [m]."""
        return self.cell * FEATURE_STRIDE


@dataclass
class GridBatch:
    """A training batch.

    grid : (B, C, H, W) float32 grid maps.
    boxes : B tensors (G_b, 5) ``[x, y, l, w, yaw]`` in the grid's frame.
    labels : B tensors (G_b,) long class indices (0 car, 1 pedestrian, 2 cyclist).
    geometry : where the grid lies.
    ignored : None or B tensors (M_b, 5): labels that count neither as objects nor as
        background (too few points to be seen).
    """

    grid: torch.Tensor
    boxes: list[torch.Tensor]
    labels: list[torch.Tensor]
    geometry: GridGeometry
    ignored: list[torch.Tensor] | None = None

    def ignored_boxes(self, b: int) -> torch.Tensor | None:
        """Frame b's ignored labels (M, 5), or None."""
        return None if self.ignored is None else self.ignored[b]


def nms_aligned(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float,
                max_out: int) -> torch.Tensor:
    """Greedy NMS on nearest-bev axis-aligned boxes (K, 5) -> kept indices (by score)."""
    if boxes.shape[0] == 0:
        return torch.zeros(0, dtype=torch.long, device=boxes.device)
    order = torch.argsort(scores, descending=True)
    nb = nearest_bev(boxes[order])
    over = (aligned_iou(nb, nb) > iou_threshold).cpu().numpy()
    suppressed = np.zeros(len(order), bool)
    keep = []
    for i in range(len(order)):
        if suppressed[i]:
            continue
        keep.append(i)
        if len(keep) >= max_out:
            break
        suppressed |= over[i]
    return order[torch.as_tensor(keep, dtype=torch.long, device=order.device)]


class TwoStageDetector(nn.Module):
    """The detector of one configuration.

    Parameters
    ----------
    config : registry key or :class:`DetectorConfig`.
    in_channels : grid map layers C.
    width : backbone output channels (= pooled RoI channels).
    pool : RoI pooling size S.
    num_rois : proposals kept after the RPN's NMS at inference.
    fine, fine_side : samples per side and side [m] of the head's fine window on the
        raw grid map (0: no fine branch, the first recipe's head).
    per_class_reg : one box regression per class in the head.

    The defaults of ``fine`` and ``per_class_reg`` are the first recipe's, so that
    checkpoints written before them (whose ``hparams`` lack them) load unchanged.
    """

    def __init__(self, config: str | DetectorConfig, in_channels: int, width: int = 64,
                 pool: int = 7, num_rois: int = 100, pre_nms: int = 400,
                 rpn_nms_iou: float = 0.6, fine: int = 0, fine_side: float = 3.2,
                 per_class_reg: bool = False):
        super().__init__()
        cfg = get_config(config)
        self.config = cfg
        if in_channels < 1:
            raise ValueError(f"in_channels must be >= 1, got {in_channels}")
        p = cfg.p_drop
        sites = cfg.dropout_sites
        self.backbone = Backbone(in_channels, width, p if "backbone" in sites else 0.0)
        self.rpn = RPN(self.backbone.out_channels, p if "rpn" in sites else 0.0,
                       cls_noise=cfg.cls_noise_rpn)
        self.head = Head(self.backbone.out_channels, pool,
                         p_conv=p if "roi_conv" in sites else 0.0,
                         p_input=p if "head_input" in sites else 0.0,
                         p_fc=p if "fc" in sites else 0.0,
                         reg_var=cfg.aleatoric_regression, cls_noise=cfg.cls_noise_head,
                         fine=fine, fine_channels=in_channels if fine else 0,
                         per_class_reg=per_class_reg)
        if fine and not fine_side > 0:
            raise ValueError(f"fine_side must be positive, got {fine_side}")
        self.fine, self.fine_side, self.per_class_reg = fine, float(fine_side), per_class_reg
        self.in_channels, self.width, self.pool = in_channels, width, pool
        self.num_rois, self.pre_nms, self.rpn_nms_iou = num_rois, pre_nms, rpn_nms_iou
        self._anchor_cache: dict = {}

    def hparams(self) -> dict:
        """Constructor arguments other than the configuration (stored in checkpoints)."""
        return {"in_channels": self.in_channels, "width": self.width, "pool": self.pool,
                "num_rois": self.num_rois, "pre_nms": self.pre_nms,
                "rpn_nms_iou": self.rpn_nms_iou, "fine": self.fine,
                "fine_side": self.fine_side, "per_class_reg": self.per_class_reg}

    # -- stages --------------------------------------------------------------------
    def anchors(self, hf: int, wf: int, geo: GridGeometry) -> torch.Tensor:
        """Anchors (Hf * Wf * A, 5) of a feature map, cached by shape and geometry, on
        the model's device."""
        device = next(self.parameters()).device
        key = (hf, wf, geo, str(device))
        if key not in self._anchor_cache:
            if len(self._anchor_cache) > 8:
                self._anchor_cache.clear()
            self._anchor_cache[key] = make_anchors(hf, wf, geo.x0, geo.y0, geo.step, device)
        return self._anchor_cache[key]

    def propose(self, rpn: RPNOutput, anchors: torch.Tensor, num: int, pre_nms: int
                ) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """Top proposals per frame: list of (boxes (R, 5) canonical, objectness (R,),
        anchor class (R,) long).

        Each class's anchors compete only among themselves, with a share
        ``PROPOSAL_SHARE`` of ``pre_nms`` and of ``num``: otherwise the many confident
        car anchors crowd pedestrians and cyclists out of the top proposals.
        """
        n_cls = len(PROPOSAL_SHARE)
        per_cls = NUM_ANCHORS // n_cls
        out = []
        with torch.no_grad():
            for b in range(rpn.obj_logits.shape[0]):
                logits = rpn.obj_logits[b].view(-1, n_cls, per_cls)
                boxes_all, score_all, cls_all = [], [], []
                for c, share in enumerate(PROPOSAL_SHARE):
                    lc = logits[:, c, :].reshape(-1)
                    k = max(1, min(int(round(share * pre_nms)), lc.numel()))
                    j = torch.topk(lc, k).indices
                    top = (j // per_cls) * NUM_ANCHORS + c * per_cls + j % per_cls
                    boxes = params_to_boxes(decode(rpn.reg[b, top], anchors[top]))
                    score = torch.sigmoid(lc[j])
                    ok = (torch.isfinite(boxes).all(1) & (boxes[:, 2] > 1e-2)
                          & (boxes[:, 3] > 1e-2))
                    boxes, score = boxes[ok], score[ok]
                    keep = nms_aligned(boxes, score, self.rpn_nms_iou,
                                       max(1, int(round(share * num))))
                    boxes_all.append(boxes[keep])
                    score_all.append(score[keep])
                    cls_all.append(torch.full((len(keep),), c, dtype=torch.long,
                                              device=boxes.device))
                out.append((torch.cat(boxes_all), torch.cat(score_all), torch.cat(cls_all)))
        return out

    def pool_rois(self, features: torch.Tensor, rois: list[torch.Tensor], geo: GridGeometry,
                  grid: torch.Tensor | None = None) -> torch.Tensor:
        """The head's flat inputs over a batch: rotated RoI pooling of the features
        (F * S * S per RoI), then, with a fine branch, the fixed window on the raw grid
        map ``grid`` (B, C, H, W) (C * P * P) -> (sum R_b, head.input_size)."""
        if self.fine and grid is None:
            raise ValueError("this model's head has a fine branch: pool_rois needs the grid")
        out = []
        for b, r in enumerate(rois):
            parts = [rotated_roi_pool(features[b], r, geo.x0, geo.y0, geo.step,
                                      self.pool).flatten(1)]
            if self.fine:
                parts.append(rotated_window(grid[b], r, geo.x0, geo.y0, geo.cell, self.fine,
                                            self.fine_side).flatten(1))
            out.append(torch.cat(parts, 1))
        return torch.cat(out, 0)

    def forward(self, grid: torch.Tensor, geo: GridGeometry
                ) -> tuple[list[torch.Tensor], HeadOutput]:
        """One pass at inference: proposals per frame and head outputs for all RoIs."""
        feats = self.backbone(grid)
        rpn = self.rpn(feats)
        anchors = self.anchors(feats.shape[2], feats.shape[3], geo)
        props = [p[0] for p in self.propose(rpn, anchors, self.num_rois, self.pre_nms)]
        return props, self.head(self.pool_rois(feats, props, geo, grid))

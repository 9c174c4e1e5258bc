"""Region proposal network: per-anchor objectness and anchor-relative regression."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from detector.model.anchors import NUM_ANCHORS
from detector.model.backbone import ConvBNDrop

__all__ = ["RPN", "RPNOutput"]


@dataclass
class RPNOutput:
    """RPN outputs for B frames with K = Hf * Wf * A anchors.

    obj_logits : (B, K) objectness logits.
    reg : (B, K, 6) anchor-relative regression (see :mod:`detector.model.box_coding`).
    obj_logvar : (B, K) log-variance of the logit noise, or None.
    """

    obj_logits: torch.Tensor
    reg: torch.Tensor
    obj_logvar: torch.Tensor | None = None


class RPN(nn.Module):
    """3x3 convolution (F -> F/2) then 1x1 outputs for the A anchors of each feature cell.

    Parameters
    ----------
    channels : feature channels F.
    p : dropout at the convolution (``rpn`` site).
    cls_noise : predict a log-variance of logit noise (Aleatoric Cls. + RPN Cls.).
    """

    def __init__(self, channels: int, p: float = 0.0, cls_noise: bool = False):
        super().__init__()
        self.conv = ConvBNDrop(channels, channels // 2, p=p)
        self.per_anchor = 8 if cls_noise else 7
        self.out = nn.Conv2d(channels // 2, NUM_ANCHORS * self.per_anchor, 1)
        self.cls_noise = cls_noise
        with torch.no_grad():  # start with low objectness (focal-loss prior 0.01)
            bias = self.out.bias.view(NUM_ANCHORS, self.per_anchor)
            bias.zero_()
            bias[:, 0] = -4.6
            if cls_noise:
                bias[:, 7] = -4.0

    def forward(self, features: torch.Tensor) -> RPNOutput:
        b, _, hf, wf = features.shape
        o = self.out(self.conv(features))  # (B, A*k, Hf, Wf)
        o = o.view(b, NUM_ANCHORS, self.per_anchor, hf, wf).permute(0, 3, 4, 1, 2)
        o = o.reshape(b, hf * wf * NUM_ANCHORS, self.per_anchor)
        return RPNOutput(o[..., 0], o[..., 1:7], o[..., 7] if self.cls_noise else None)

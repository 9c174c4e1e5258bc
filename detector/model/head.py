"""Second stage: a per-RoI convolution block, then three fully connected layers.

Pooled RoI features (R, F, S, S) -> conv 3x3 (F -> 32) -> conv 3x3 stride 2 (32 -> 32)
-> flatten -> fc1 (-> 256) -> fc2 (-> 256) -> the third FC layer, as parallel linear
outputs: class logits (car, pedestrian, cyclist, background), six proposal-relative
regression parameters and, for aleatoric configurations, their log-variances and/or
the log-variances of the class-logit noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from detector.model.dropout import MCDropout

__all__ = ["Head", "HeadOutput", "NUM_CLASSES_BG"]

NUM_CLASSES_BG = 4


@dataclass
class HeadOutput:
    """Head outputs for R RoIs (leading dims may include T passes).

    cls_logits : (..., R, 4); reg : (..., R, 6) proposal-relative;
    reg_logvar : (..., R, 6) log-variance of ``reg`` or None;
    cls_logvar : (..., R, 4) log-variance of the logit noise or None.
    """

    cls_logits: torch.Tensor
    reg: torch.Tensor
    reg_logvar: torch.Tensor | None = None
    cls_logvar: torch.Tensor | None = None


class Head(nn.Module):
    """Per-RoI head.

    Parameters
    ----------
    channels : pooled feature channels F.
    pool : pooled size S.
    p_conv, p_input, p_fc : dropout at the RoI convolutions, before fc1, after fc1/fc2
        (pre-activation).
    reg_var, cls_noise : add the aleatoric outputs.
    width : FC width (<= 512).
    """

    def __init__(self, channels: int = 64, pool: int = 7, p_conv: float = 0.0,
                 p_input: float = 0.0, p_fc: float = 0.0, reg_var: bool = False,
                 cls_noise: bool = False, width: int = 256, conv_width: int = 32):
        super().__init__()
        if width > 512:
            raise ValueError(f"width must be <= 512, got {width}")
        self.conv1 = nn.Conv2d(channels, conv_width, 3, padding=1)
        self.conv2 = nn.Conv2d(conv_width, conv_width, 3, stride=2, padding=1)
        self.drop_c1, self.drop_c2 = MCDropout(p_conv), MCDropout(p_conv)
        side = (pool + 1) // 2
        self.drop_in = MCDropout(p_input)
        self.fc1 = nn.Linear(conv_width * side * side, width)
        self.fc2 = nn.Linear(width, width)
        self.drop_f1, self.drop_f2 = MCDropout(p_fc), MCDropout(p_fc)
        self.cls = nn.Linear(width, NUM_CLASSES_BG)
        self.reg = nn.Linear(width, 6)
        self.reg_logvar = nn.Linear(width, 6) if reg_var else None
        self.cls_logvar = nn.Linear(width, NUM_CLASSES_BG) if cls_noise else None
        for lin in (self.reg_logvar, self.cls_logvar):
            if lin is not None:
                nn.init.normal_(lin.weight, std=1e-3)
                nn.init.constant_(lin.bias, -3.0)

    def features(self, pooled: torch.Tensor) -> torch.Tensor:
        """The RoI convolution block: (R, F, S, S) -> flattened (R, D)."""
        x = F.relu(self.drop_c1(self.conv1(pooled)))
        x = F.relu(self.drop_c2(self.conv2(x)))
        return x.flatten(1)

    def fully_connected(self, x: torch.Tensor) -> HeadOutput:
        """The three FC layers on flattened RoI features (..., D)."""
        x = F.relu(self.drop_f1(self.fc1(self.drop_in(x))))
        x = F.relu(self.drop_f2(self.fc2(x)))
        return HeadOutput(self.cls(x), self.reg(x),
                          None if self.reg_logvar is None else self.reg_logvar(x),
                          None if self.cls_logvar is None else self.cls_logvar(x))

    def forward(self, pooled: torch.Tensor) -> HeadOutput:
        return self.fully_connected(self.features(pooled))

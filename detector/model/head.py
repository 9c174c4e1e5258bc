"""Second stage: a per-RoI convolution block, then three fully connected layers.

Pooled RoI features (R, F, S, S) -> conv 3x3 (F -> 32) -> conv 3x3 stride 2 (32 -> 32)
-> flatten -> fc1 (-> 256) -> fc2 (-> 256) -> the third FC layer, as parallel linear
outputs: class logits (car, pedestrian, cyclist, background), six proposal-relative
regression parameters and, for aleatoric configurations, their log-variances and/or
the log-variances of the class-logit noise.

Two options of the small-object recipe (``docs/design.md``, second stage):

- ``fine`` (P > 0): a fine branch on the raw grid layers sampled over a fixed window
  around the RoI (:func:`detector.model.roi_pool.rotated_window`, (R, C, P, P)):
  conv 3x3 (C -> 16) -> conv 3x3 stride 2 (16 -> 32) -> max-pool 2, flattened and
  joined to the pooled features before fc1. Its convolutions are part of the RoI
  convolution block (the ``roi_conv`` dropout site acts on them too).
- ``per_class_reg``: one set of six regression outputs (and log-variances) per class,
  ``reg`` of shape (..., R, 3, 6); training regresses the target class's, inference
  the detection's class.

The head's input is one flat tensor per RoI (``TwoStageDetector.pool_rois``): the
pooled features, then the fine window when there is one.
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

    cls_logits : (..., R, 4); reg : (..., R, 6) proposal-relative, or (..., R, 3, 6)
    per class when ``per_class``; reg_logvar : log-variance of ``reg`` (its shape) or
    None; cls_logvar : (..., R, 4) log-variance of the logit noise or None.
    """

    cls_logits: torch.Tensor
    reg: torch.Tensor
    reg_logvar: torch.Tensor | None = None
    cls_logvar: torch.Tensor | None = None
    per_class: bool = False

    def for_class(self, cls: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Regression (R, 6) and its log-variance of class ``cls`` (R,) per RoI, for
        outputs without pass dimension (shared regression: returned as is)."""
        if not self.per_class:
            return self.reg, self.reg_logvar
        idx = cls.clamp(0, self.reg.shape[-2] - 1)[:, None, None].expand(-1, 1, 6)
        reg = self.reg.gather(-2, idx)[:, 0]
        var = None if self.reg_logvar is None else self.reg_logvar.gather(-2, idx)[:, 0]
        return reg, var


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
    fine : samples per side P of the fine window (0: no fine branch).
    fine_channels : grid map layers C of the fine window.
    per_class_reg : one regression per class.
    """

    def __init__(self, channels: int = 64, pool: int = 7, p_conv: float = 0.0,
                 p_input: float = 0.0, p_fc: float = 0.0, reg_var: bool = False,
                 cls_noise: bool = False, width: int = 256, conv_width: int = 32,
                 fine: int = 0, fine_channels: int = 0, per_class_reg: bool = False):
        super().__init__()
        if width > 512:
            raise ValueError(f"width must be <= 512, got {width}")
        if fine < 0 or (fine and (fine < 4 or fine_channels < 1)):
            raise ValueError(f"fine must be 0 or >= 4 with fine_channels >= 1, got "
                             f"fine={fine}, fine_channels={fine_channels}")
        self.channels, self.pool = channels, pool
        self.fine, self.fine_channels = fine, fine_channels
        self.conv1 = nn.Conv2d(channels, conv_width, 3, padding=1)
        self.conv2 = nn.Conv2d(conv_width, conv_width, 3, stride=2, padding=1)
        self.drop_c1, self.drop_c2 = MCDropout(p_conv), MCDropout(p_conv)
        side = (pool + 1) // 2
        n_in = conv_width * side * side
        if fine:
            self.fine1 = nn.Conv2d(fine_channels, 16, 3, padding=1)
            self.fine2 = nn.Conv2d(16, 32, 3, stride=2, padding=1)
            self.drop_f_c1, self.drop_f_c2 = MCDropout(p_conv), MCDropout(p_conv)
            n_in += 32 * (((fine + 1) // 2) // 2) ** 2
        self.drop_in = MCDropout(p_input)
        self.fc1 = nn.Linear(n_in, width)
        self.fc2 = nn.Linear(width, width)
        self.drop_f1, self.drop_f2 = MCDropout(p_fc), MCDropout(p_fc)
        self.cls = nn.Linear(width, NUM_CLASSES_BG)
        self.n_reg = 3 if per_class_reg else 1
        self.reg = nn.Linear(width, 6 * self.n_reg)
        self.reg_logvar = nn.Linear(width, 6 * self.n_reg) if reg_var else None
        self.cls_logvar = nn.Linear(width, NUM_CLASSES_BG) if cls_noise else None
        for lin in (self.reg_logvar, self.cls_logvar):
            if lin is not None:
                nn.init.normal_(lin.weight, std=1e-3)
                nn.init.constant_(lin.bias, -3.0)

    @property
    def input_size(self) -> int:
        """Length of one RoI's flat input: pooled features, then the fine window."""
        return self.channels * self.pool ** 2 + self.fine_channels * self.fine ** 2

    def features(self, pooled: torch.Tensor) -> torch.Tensor:
        """The RoI convolution block: RoI inputs (R, input_size) (or pooled features
        (R, F, S, S) without fine branch) -> flattened (R, D)."""
        r = pooled.shape[0]
        n_pool = self.channels * self.pool ** 2
        flat = pooled.reshape(r, self.input_size)
        coarse = flat[:, :n_pool].reshape(r, self.channels, self.pool, self.pool)
        x = F.relu(self.drop_c1(self.conv1(coarse)))
        x = F.relu(self.drop_c2(self.conv2(x))).flatten(1)
        if not self.fine:
            return x
        win = flat[:, n_pool:].reshape(r, self.fine_channels, self.fine, self.fine)
        f = F.relu(self.drop_f_c1(self.fine1(win)))
        f = F.max_pool2d(F.relu(self.drop_f_c2(self.fine2(f))), 2)
        return torch.cat([x, f.flatten(1)], 1)

    def fully_connected(self, x: torch.Tensor) -> HeadOutput:
        """The three FC layers on flattened RoI features (..., D)."""
        x = F.relu(self.drop_f1(self.fc1(self.drop_in(x))))
        x = F.relu(self.drop_f2(self.fc2(x)))
        reg = self.reg(x)
        var = None if self.reg_logvar is None else self.reg_logvar(x)
        if self.n_reg > 1:
            reg = reg.unflatten(-1, (self.n_reg, 6))
            var = None if var is None else var.unflatten(-1, (self.n_reg, 6))
        return HeadOutput(self.cls(x), reg, var,
                          None if self.cls_logvar is None else self.cls_logvar(x),
                          per_class=self.n_reg > 1)

    def forward(self, pooled: torch.Tensor) -> HeadOutput:
        return self.fully_connected(self.features(pooled))

"""Residual feature extractor: grid map (B, C, H, W) -> features (B, F, H/4, W/4).

At the default 0.16 m cells a feature cell covers 0.64 m, fine enough for pedestrians.
Layout: a stride-2 stem, a stride-2 residual stage (the output resolution), a further
stride-2 residual stage for context, upsampled and added to a 1x1 projection of the
stride-4 stage (about 0.7 GMAC on the default 320 x 320 map). Every
convolution is conv -> batch norm -> MC dropout (pre-activation, Gal-style) -> ReLU.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from detector.model.dropout import MCDropout

__all__ = ["Backbone", "ConvBNDrop", "FEATURE_STRIDE"]

FEATURE_STRIDE = 4


class ConvBNDrop(nn.Module):
    """3x3 (or k x k) convolution, batch norm, dropout before the activation, ReLU."""

    def __init__(self, cin: int, cout: int, stride: int = 1, p: float = 0.0, k: int = 3,
                 relu: bool = True):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False)
        self.bn = nn.BatchNorm2d(cout)
        self.drop = MCDropout(p)
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.drop(self.bn(self.conv(x)))
        return F.relu(x) if self.relu else x


class ResBlock(nn.Module):
    """Two 3x3 convolutions with an identity shortcut."""

    def __init__(self, ch: int, p: float = 0.0):
        super().__init__()
        self.a = ConvBNDrop(ch, ch, p=p)
        self.b = ConvBNDrop(ch, ch, p=p, relu=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.b(self.a(x)))


class Backbone(nn.Module):
    """Residual extractor with feature stride 4.

    Parameters
    ----------
    in_channels : grid map layers C.
    width : channels at stride 4 (the output width F).
    p : dropout probability at every convolution (``backbone`` site).
    """

    def __init__(self, in_channels: int, width: int = 64, p: float = 0.0):
        super().__init__()
        w1, w2, w3 = width * 3 // 8, width * 3 // 4, width * 3 // 2
        self.stem = ConvBNDrop(in_channels, w1, stride=2, p=p)
        self.down2 = ConvBNDrop(w1, w2, stride=2, p=p)
        self.stage2 = ResBlock(w2, p)
        self.down3 = ConvBNDrop(w2, w3, stride=2, p=p)
        self.stage3 = ResBlock(w3, p)
        self.lateral = ConvBNDrop(w3, width, p=p, k=1)
        self.skip = ConvBNDrop(w2, width, p=p, k=1)
        self.out_channels = width

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        x = self.stage2(self.down2(self.stem(grid)))
        y = self.lateral(self.stage3(self.down3(x)))
        y = F.interpolate(y, size=x.shape[-2:], mode="nearest")
        return self.skip(x) + y

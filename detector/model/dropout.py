"""MC dropout that stays active at inference.

:class:`MCDropout` drops values while the module is training *or* while MC sampling is
switched on with :func:`set_mc_dropout`; in plain ``eval()`` it is the identity (weight
scaling inference). A dropout with ``p == 0`` is always the identity, so configurations
without dropout at a site cost nothing there.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["MCDropout", "set_mc_dropout", "mc_dropout_active"]


class MCDropout(nn.Module):
    """Element-wise Bernoulli dropout, active in training and in MC sampling.

    Parameters
    ----------
    p : drop probability in [0, 1).
    """

    def __init__(self, p: float = 0.0):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"p must be in [0, 1), got {p}")
        self.p = float(p)
        self.mc = False

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.p == 0.0 or not (self.training or self.mc):
            return x
        return F.dropout(x, self.p, training=True)

    def extra_repr(self) -> str:
        return f"p={self.p}"


def set_mc_dropout(module: nn.Module, active: bool) -> None:
    """Switch MC sampling on or off for every :class:`MCDropout` inside ``module``."""
    for m in module.modules():
        if isinstance(m, MCDropout):
            m.mc = bool(active)


def mc_dropout_active(module: nn.Module) -> bool:
    """Whether any dropout with ``p > 0`` in ``module`` is currently sampling."""
    return any(isinstance(m, MCDropout) and m.p > 0 and (m.training or m.mc)
               for m in module.modules())

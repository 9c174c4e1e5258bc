"""Losses of the detector's configurations.

- :func:`sigmoid_focal_loss`: RPN objectness (binary, per anchor).
- :func:`smooth_l1`: deterministic regression.
- :func:`gaussian_nll`: Kendall's aleatoric L2, ``r^2 / s2 + log s2`` (the seed's Eq. 3).
- :func:`laplace_nll`: aleatoric L1, ``|r| / b + log b`` with ``s2 = 2 b^2``.
- :func:`mc_softmax_ce`, :func:`mc_sigmoid_focal`: aleatoric classification, logits
  corrupted by learned Gaussian noise ``N(0, s2)``, cross-entropy averaged over J
  samples (the seed's Eq. 5).

All regression losses take the predicted log-variance ``log s2`` (clamped to
[-10, 10] for stability) and return element-wise losses.
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

__all__ = ["sigmoid_focal_loss", "smooth_l1", "gaussian_nll", "laplace_nll",
           "mc_softmax_ce", "mc_sigmoid_focal", "LOGVAR_MIN", "LOGVAR_MAX"]

LOGVAR_MIN, LOGVAR_MAX = -10.0, 10.0


def sigmoid_focal_loss(logits: torch.Tensor, targets: torch.Tensor, alpha: float = 0.25,
                       gamma: float = 2.0) -> torch.Tensor:
    """Element-wise binary focal loss; ``targets`` in {0, 1}."""
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return a_t * (1 - p_t) ** gamma * ce


def smooth_l1(residual: torch.Tensor, beta: float = 1.0 / 9.0) -> torch.Tensor:
    """Element-wise smooth-L1 (Huber) of residuals."""
    a = residual.abs()
    return torch.where(a < beta, 0.5 * a**2 / beta, a - 0.5 * beta)


def gaussian_nll(residual: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """Kendall's aleatoric L2 loss ``r^2 / s2 + log s2`` (element-wise)."""
    s = logvar.clamp(LOGVAR_MIN, LOGVAR_MAX)
    return residual**2 * torch.exp(-s) + s


def laplace_nll(residual: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """Laplace (aleatoric L1) loss ``|r| / b + log b`` with ``b = sqrt(s2 / 2)``."""
    s = logvar.clamp(LOGVAR_MIN, LOGVAR_MAX)
    log_b = 0.5 * (s - math.log(2.0))
    return residual.abs() * torch.exp(-log_b) + log_b


def _noisy(logits: torch.Tensor, logvar: torch.Tensor, samples: int,
           generator: torch.Generator | None) -> torch.Tensor:
    std = torch.exp(0.5 * logvar.clamp(LOGVAR_MIN, LOGVAR_MAX))
    eps = torch.randn((samples, *logits.shape), generator=generator,
                      dtype=logits.dtype).to(logits.device)  # the generator lives on the CPU
    return logits[None] + std[None] * eps


def mc_softmax_ce(logits: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor,
                  samples: int = 10, generator: torch.Generator | None = None) -> torch.Tensor:
    """MC-integrated softmax cross-entropy of noisy logits (N, K) -> (N,)."""
    z = _noisy(logits, logvar, samples, generator)  # (J, N, K)
    ce = F.cross_entropy(z.reshape(-1, z.shape[-1]), target.repeat(samples), reduction="none")
    return ce.view(samples, -1).mean(0)


def mc_sigmoid_focal(logits: torch.Tensor, logvar: torch.Tensor, targets: torch.Tensor,
                     samples: int = 10, generator: torch.Generator | None = None
                     ) -> torch.Tensor:
    """Binary focal loss averaged over noisy logits (element-wise)."""
    z = _noisy(logits, logvar, samples, generator)
    return sigmoid_focal_loss(z, targets[None].expand_as(z)).mean(0)

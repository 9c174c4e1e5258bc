"""Box encodings, in torch, shared by anchors, RPN, head and inference.

Boxes are ``[x, y, l, w, yaw]`` (sensor frame, [m], [rad]); the paper's parameter
vector is ``y = [x, y, log l, log w, sin 2phi, cos 2phi]``.

A box relative to a reference box ``(xa, ya, la, wa, ta)`` with diagonal
``d = sqrt(la^2 + wa^2)`` is encoded in the reference's own frame:

``tx = ( (x-xa) cos ta + (y-ya) sin ta) / d``,
``ty = (-(x-xa) sin ta + (y-ya) cos ta) / d``,
``tl = log(l/la)``, ``tw = log(w/wa)``,
``ts = sin 2(phi-ta)``, ``tc = cos 2(phi-ta)``.

Decoding is affine in ``t``: ``y = A t + b`` with ``A`` block-diagonal
(``d R(ta)``, identity, ``R(2 ta)``), so covariances decode exactly as ``A S A^T``
(:func:`decode_jacobian`).
"""

from __future__ import annotations

import math

import torch

__all__ = ["encode", "decode", "decode_jacobian", "params_to_boxes", "canonical_boxes",
           "boxes_to_params"]


def encode(boxes: torch.Tensor, refs: torch.Tensor) -> torch.Tensor:
    """Encode boxes (N, 5) relative to reference boxes (N, 5) -> (N, 6)."""
    dx, dy = boxes[:, 0] - refs[:, 0], boxes[:, 1] - refs[:, 1]
    d = torch.sqrt(refs[:, 2] ** 2 + refs[:, 3] ** 2)
    c, s = torch.cos(refs[:, 4]), torch.sin(refs[:, 4])
    dphi = 2.0 * (boxes[:, 4] - refs[:, 4])
    return torch.stack([(dx * c + dy * s) / d, (-dx * s + dy * c) / d,
                        torch.log(boxes[:, 2] / refs[:, 2]), torch.log(boxes[:, 3] / refs[:, 3]),
                        torch.sin(dphi), torch.cos(dphi)], dim=1)


def decode(t: torch.Tensor, refs: torch.Tensor) -> torch.Tensor:
    """Decode relative parameters (..., N, 6) against refs (N, 5) -> absolute y (..., N, 6)."""
    d = torch.sqrt(refs[:, 2] ** 2 + refs[:, 3] ** 2)
    c, s = torch.cos(refs[:, 4]), torch.sin(refs[:, 4])
    c2, s2 = torch.cos(2 * refs[:, 4]), torch.sin(2 * refs[:, 4])
    tx, ty, tl, tw, ts, tc = t.unbind(-1)
    return torch.stack([refs[:, 0] + d * (tx * c - ty * s), refs[:, 1] + d * (tx * s + ty * c),
                        torch.log(refs[:, 2]) + tl, torch.log(refs[:, 3]) + tw,
                        ts * c2 + tc * s2, tc * c2 - ts * s2], dim=-1)


def decode_jacobian(refs: torch.Tensor) -> torch.Tensor:
    """The matrices A (N, 6, 6) of the affine decoding ``y = A t + b``."""
    n = refs.shape[0]
    d = torch.sqrt(refs[:, 2] ** 2 + refs[:, 3] ** 2)
    c, s = torch.cos(refs[:, 4]), torch.sin(refs[:, 4])
    c2, s2 = torch.cos(2 * refs[:, 4]), torch.sin(2 * refs[:, 4])
    a = torch.zeros(n, 6, 6, dtype=refs.dtype, device=refs.device)
    a[:, 0, 0], a[:, 0, 1], a[:, 1, 0], a[:, 1, 1] = d * c, -d * s, d * s, d * c
    a[:, 2, 2] = 1.0
    a[:, 3, 3] = 1.0
    a[:, 4, 4], a[:, 4, 5], a[:, 5, 4], a[:, 5, 5] = c2, s2, -s2, c2
    return a


def params_to_boxes(y: torch.Tensor) -> torch.Tensor:
    """Parameter vectors (..., 6) -> canonical boxes (..., 5) with l >= w, yaw in (-pi/2, pi/2]."""
    return canonical_boxes(torch.stack([y[..., 0], y[..., 1], torch.exp(y[..., 2]),
                                        torch.exp(y[..., 3]),
                                        0.5 * torch.atan2(y[..., 4], y[..., 5])], dim=-1))


def boxes_to_params(b: torch.Tensor) -> torch.Tensor:
    """Boxes (..., 5) -> parameter vectors (..., 6)."""
    return torch.stack([b[..., 0], b[..., 1], torch.log(b[..., 2]), torch.log(b[..., 3]),
                        torch.sin(2 * b[..., 4]), torch.cos(2 * b[..., 4])], dim=-1)


def canonical_boxes(b: torch.Tensor) -> torch.Tensor:
    """Swap (l, w) and turn yaw by pi/2 where w > l; wrap yaw to (-pi/2, pi/2]."""
    swap = b[..., 3] > b[..., 2]
    l = torch.where(swap, b[..., 3], b[..., 2])
    w = torch.where(swap, b[..., 2], b[..., 3])
    yaw = b[..., 4] + swap.to(b.dtype) * (math.pi / 2)
    yaw = yaw - math.pi * torch.ceil((yaw - math.pi / 2) / math.pi)
    return torch.stack([b[..., 0], b[..., 1], l, w, yaw], dim=-1)

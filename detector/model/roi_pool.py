"""Rotated RoI pooling with ``torch.nn.functional.grid_sample``.

Each RoI ``[x, y, l, w, yaw]`` (sensor frame) is enlarged to
``(l * scale + 2 margin) x (w * scale + 2 margin)`` and sampled bilinearly on an
``S x S`` grid in its own frame: output row a runs along the heading (length), column b
across it (width). Feature cell (i, j) covers x in [x0 + i step, x0 + (i+1) step) and
y in [y0 + j step, ...) as the grid map does.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

__all__ = ["rotated_roi_pool", "rotated_window"]


def rotated_roi_pool(features: torch.Tensor, rois: torch.Tensor, x0: float, y0: float,
                     step: float, size: int = 7, scale: float = 1.25,
                     margin: float = 0.4) -> torch.Tensor:
    """Pool one frame's features (F, Hf, Wf) over rois (R, 5) -> (R, F, size, size).

    Parameters
    ----------
    x0, y0 : sensor-frame grid corner [m]; step : feature cell size [m].
    size : samples per side; scale, margin : enlargement of the RoI ([-], [m]).
    """
    f, hf, wf = features.shape
    r = rois.shape[0]
    if r == 0:
        return features.new_zeros(0, f, size, size)
    u = (torch.arange(size, device=rois.device, dtype=rois.dtype) + 0.5) / size - 0.5
    length = rois[:, 2] * scale + 2 * margin
    width = rois[:, 3] * scale + 2 * margin
    lu = u[None, :, None] * length[:, None, None]  # (R, S, 1) along heading
    wv = u[None, None, :] * width[:, None, None]  # (R, 1, S) across
    c, s = torch.cos(rois[:, 4])[:, None, None], torch.sin(rois[:, 4])[:, None, None]
    px = rois[:, 0, None, None] + lu * c - wv * s
    py = rois[:, 1, None, None] + lu * s + wv * c
    gx = 2.0 * (py - y0) / (step * wf) - 1.0  # grid_sample x indexes width (sensor y)
    gy = 2.0 * (px - x0) / (step * hf) - 1.0
    grid = torch.stack([gx, gy], -1).reshape(1, r * size, size, 2)
    out = F.grid_sample(features[None], grid, mode="bilinear", padding_mode="zeros",
                        align_corners=False)  # (1, F, R*S, S)
    return out[0].reshape(f, r, size, size).permute(1, 0, 2, 3)


def rotated_window(grid: torch.Tensor, rois: torch.Tensor, x0: float, y0: float, cell: float,
                   size: int = 20, side: float = 3.2) -> torch.Tensor:
    """Sample one frame's raw grid map (C, H, W) over a fixed ``side x side`` [m] window
    centred on each RoI (R, 5) and turned to its heading -> (R, C, size, size).

    Unlike :func:`rotated_roi_pool` the window does not scale with the RoI: a
    pedestrian-sized proposal on a cyclist still sees the whole bicycle, and small
    objects are seen at the grid's own resolution (``side / size`` = 0.16 m by default)
    rather than the feature map's (see ``docs/design.md``, second stage).
    """
    if size < 1 or not side > 0:
        raise ValueError(f"size must be >= 1 and side > 0, got size={size}, side={side}")
    r = rois.shape[0]
    window = rois.new_zeros(r, 5)
    window[:, :2] = rois[:, :2]
    window[:, 2:4] = side
    window[:, 4] = rois[:, 4]
    return rotated_roi_pool(grid, window, x0, y0, cell, size, scale=1.0, margin=0.0)

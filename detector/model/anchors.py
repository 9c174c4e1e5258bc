"""Class-sized anchors at two orientations, and axis-aligned BEV IoU for assignment.

Classes are indexed ``0 car, 1 pedestrian, 2 cyclist``; the head adds ``3 background``.
Anchors sit at every feature cell centre (feature stride 4 cells) with yaw 0 and
pi/2 for each class: ``A = 6`` anchors per cell, ordered (class, orientation).
"""

from __future__ import annotations

import math

import torch

from uncertain_objects.classes import CLASSES

__all__ = ["CLASSES", "ANCHOR_SIZES", "NUM_ANCHORS", "make_anchors", "nearest_bev",
           "aligned_iou", "anchor_classes"]

# Mean footprint (l, w) [m] of each class.
ANCHOR_SIZES = ((3.9, 1.6), (0.8, 0.6), (1.76, 0.6))
ANCHOR_YAWS = (0.0, math.pi / 2)
NUM_ANCHORS = len(ANCHOR_SIZES) * len(ANCHOR_YAWS)


def anchor_classes(device=None) -> torch.Tensor:
    """Class index of each of the A anchors of a cell, (A,)."""
    return torch.arange(len(ANCHOR_SIZES), device=device).repeat_interleave(len(ANCHOR_YAWS))


def make_anchors(hf: int, wf: int, x0: float, y0: float, step: float,
                 device=None) -> torch.Tensor:
    """Anchors of a (hf, wf) feature map -> (hf * wf * A, 5) ``[x, y, l, w, yaw]``.

    Parameters
    ----------
    hf, wf : feature map rows (along x) and columns (along y).
    x0, y0 : sensor-frame corner of the grid map [m].
    step : feature cell size [m] (grid cell size times the feature stride).
    """
    xs = x0 + (torch.arange(hf, device=device, dtype=torch.float32) + 0.5) * step
    ys = y0 + (torch.arange(wf, device=device, dtype=torch.float32) + 0.5) * step
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    shape = torch.tensor([[l, w, yaw] for (l, w) in ANCHOR_SIZES for yaw in ANCHOR_YAWS],
                         device=device, dtype=torch.float32)
    a = shape.shape[0]
    centre = torch.stack([gx, gy], -1)[:, :, None, :].expand(hf, wf, a, 2)
    return torch.cat([centre, shape.expand(hf, wf, a, 3)], -1).reshape(-1, 5)


def nearest_bev(boxes: torch.Tensor) -> torch.Tensor:
    """Axis-aligned extents (N, 4) ``[xmin, ymin, xmax, ymax]`` of boxes (N, 5), each
    turned to the nearest of 0 / 90 degrees first."""
    yaw = torch.remainder(boxes[:, 4], math.pi)
    turned = (yaw > math.pi / 4) & (yaw < 3 * math.pi / 4)
    ex = torch.where(turned, boxes[:, 3], boxes[:, 2]) / 2
    ey = torch.where(turned, boxes[:, 2], boxes[:, 3]) / 2
    return torch.stack([boxes[:, 0] - ex, boxes[:, 1] - ey, boxes[:, 0] + ex,
                        boxes[:, 1] + ey], 1)


def aligned_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """IoU (N, M) of axis-aligned boxes a (N, 4) and b (M, 4) ``[xmin, ymin, xmax, ymax]``."""
    lo = torch.maximum(a[:, None, :2], b[None, :, :2])
    hi = torch.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = (hi - lo).clamp(min=0).prod(-1)
    area_a = (a[:, 2:] - a[:, :2]).prod(-1)
    area_b = (b[:, 2:] - b[:, :2]).prod(-1)
    return inter / (area_a[:, None] + area_b[None, :] - inter).clamp(min=1e-9)

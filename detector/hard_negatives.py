"""Hard-negative crops: where a scan holds compact unlabelled obstacles of about a
pedestrian's size (bins, poles, trunks, cabinets, hydrants, parked bicycles), found
from the points alone (``docs/design.md``, detector training).

Training crops are centred on labelled objects most of the time
(``TrainSettings.focus``); the ``small_objects_nested`` recipe centres a share of them
(``Recipe.clutter_crops``) on these obstacles instead, so the second stage meets the
clutter that the shipped baseline called a pedestrian: on 300 test frames its
pedestrian false positives stood on tree trunks (130 of 785), poles (110), bins (83),
bushes (58) and guard rails (53), besides cyclists.

An obstacle is compact when its returns 0.3-2.0 m above the ground fill few cells of a
coarse grid around it: a wall, a hedge or a building fills a row of them, a pole or a
bin one or two.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compact_obstacles"]


def compact_obstacles(points, boxes, spec, cell: float = 0.4, heights=(0.3, 2.0),
                      max_cells: int = 4, min_points: int = 3, margin: float = 0.5
                      ) -> np.ndarray:
    """Centres (K, 2) [m] (sensor frame) of compact obstacles in a scan.

    Parameters
    ----------
    points : (N, >=3) scan, sensor frame [m].
    boxes : (G, 5) ``[x, y, l, w, yaw]`` labelled (or ignored) objects: their points,
        and those within ``margin`` [m] of them, are not clutter.
    spec : the grid map spec: its extent bounds the search, its ground (flat
        ``ground_z`` or the fitted plane) gives the heights.
    cell : side of the coarse cells [m]; heights : (low, high) band above the ground
        [m] whose returns count; max_cells : most occupied cells in the 5 x 5 cells
        around a cell for it to be compact; min_points : fewest returns in the cell.

    Returns
    -------
    (K, 2) cell centres of the compact occupied cells, K >= 0.
    """
    from detector.gridmap import fit_ground_plane

    if not cell > 0 or heights[0] >= heights[1] or max_cells < 1 or min_points < 1:
        raise ValueError(f"need cell > 0, heights low < high, max_cells >= 1 and "
                         f"min_points >= 1; got cell={cell}, heights={heights}, "
                         f"max_cells={max_cells}, min_points={min_points}")
    p = np.asarray(points, dtype=np.float64)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    if len(p) == 0:
        return np.zeros((0, 2))
    coef = fit_ground_plane(p, spec) if spec.ground == "plane" else None
    a, bb, c = coef if coef is not None else (0.0, 0.0, spec.ground_z)
    h = p[:, 2] - (a * p[:, 0] + bb * p[:, 1] + c)
    (x0, x1), (y0, y1) = spec.x_range, spec.y_range
    keep = ((h >= heights[0]) & (h <= heights[1]) & (p[:, 0] >= x0) & (p[:, 0] < x1)
            & (p[:, 1] >= y0) & (p[:, 1] < y1))
    q = p[keep, :2]
    for x, y, length, width, yaw in b:  # drop the labelled objects' points
        co, si = np.cos(yaw), np.sin(yaw)
        dx, dy = q[:, 0] - x, q[:, 1] - y
        inside = ((np.abs(co * dx + si * dy) <= length / 2 + margin)
                  & (np.abs(-si * dx + co * dy) <= width / 2 + margin))
        q = q[~inside]
    if len(q) == 0:
        return np.zeros((0, 2))
    nx, ny = int(np.ceil((x1 - x0) / cell)), int(np.ceil((y1 - y0) / cell))
    i = np.minimum(((q[:, 0] - x0) / cell).astype(np.int64), nx - 1)
    j = np.minimum(((q[:, 1] - y0) / cell).astype(np.int64), ny - 1)
    count = np.zeros((nx + 4, ny + 4), np.int64)
    np.add.at(count, (i + 2, j + 2), 1)
    occ = (count > 0).astype(np.int64)
    s = np.cumsum(np.cumsum(np.pad(occ, ((1, 0), (1, 0))), 0), 1)  # 5 x 5 box sums
    around = s[5:, 5:] - s[:-5, 5:] - s[5:, :-5] + s[:-5, :-5]  # (nx, ny)
    ci, cj = np.nonzero((count[2:-2, 2:-2] >= min_points) & (around <= max_cells))
    return np.c_[x0 + (ci + 0.5) * cell, y0 + (cj + 0.5) * cell]

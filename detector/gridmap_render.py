"""Pictures of grid maps in the style of the paper's Fig. 3: one panel per layer, top
view with x (forward) up and y (left) to the left, ground-truth footprints drawn."""

from __future__ import annotations

import numpy as np

from detector.gridmap import GridSpec

__all__ = ["render_gridmap", "LAYER_TITLES"]

LAYER_TITLES = {
    "count": "detections (log count)",
    "min_height": "min. height above ground",
    "max_height": "max. height above ground",
    "intensity": "mean intensity",
    "occlusion_height": "occlusion height",
    "free_space": "free-space observations (log)",
}
_CMAPS = {"intensity": "inferno", "occlusion_height": "magma", "free_space": "cividis"}


def render_gridmap(gridmap, spec: GridSpec, boxes=None, labels=None, path=None,
                   title: str | None = None, dpi: int = 110):
    """Draw every layer of ``gridmap`` (C, H, W) as a panel.

    Parameters
    ----------
    gridmap : (C, H, W) array from :func:`detector.gridmap.build_gridmap` with ``spec``.
    spec : the map's GridSpec.
    boxes : optional (N, 7) velodyne boxes ``[x, y, z, l, w, h, yaw]`` drawn as
        footprints, with a tick from the centre towards the heading.
    labels : optional N strings written beside the boxes.
    path : write a PNG there when given.
    title : figure title.

    Returns
    -------
    The matplotlib Figure (close it with ``matplotlib.pyplot.close``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from detector.kitti import box_corners_bev

    m = np.asarray(gridmap)
    if m.ndim != 3 or m.shape[0] != len(spec.channels) or m.shape[1:] != spec.shape:
        raise ValueError(f"gridmap must have shape {(len(spec.channels), *spec.shape)} for "
                         f"this spec, got {m.shape}")
    boxes = np.zeros((0, 7)) if boxes is None else np.asarray(boxes, dtype=np.float64)
    corners = box_corners_bev(boxes) if len(boxes) else np.zeros((0, 4, 2))
    ncol = 3
    nrow = int(np.ceil(len(spec.channels) / ncol))
    x0, x1, y0, y1 = spec.extent
    aspect = (x1 - x0) / (y1 - y0)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 4.2 * nrow * aspect + 0.6),
                             squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= len(spec.channels):
            ax.axis("off")
            continue
        name = spec.channels[k]
        im = ax.imshow(m[k], origin="lower", extent=(y0, y1, x0, x1), vmin=0, vmax=1,
                       cmap=_CMAPS.get(name, "viridis"), interpolation="nearest")
        ax.set_title(LAYER_TITLES.get(name, name), fontsize=9)
        ax.set_xlabel("y [m]", fontsize=8)
        ax.set_ylabel("x [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        for n, c in enumerate(corners):
            ring = np.vstack([c, c[:1]])
            ax.plot(ring[:, 1], ring[:, 0], color="#00e5ff", lw=0.9)
            b = boxes[n]
            tip = b[:2] + 0.5 * b[3] * np.array([np.cos(b[6]), np.sin(b[6])])
            ax.plot([b[1], tip[1]], [b[0], tip[0]], color="#00e5ff", lw=0.9)
            if labels is not None and k == 0 and x0 <= b[0] < x1 and y0 <= b[1] < y1:
                ax.text(b[1] - 1.5, b[0], str(labels[n]), color="white", fontsize=6)
        ax.set_xlim(y1, y0)  # y points left: draw it growing to the left
        ax.set_ylim(x0, x1)  # boxes beyond the map are cut off
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig

"""The report's PNG figures (matplotlib, Agg backend), drawn from the analysis dicts.

Each function writes one PNG and returns its path. Colours: one per class (car,
pedestrian, cyclist) and black for all classes together; in the scene views ground
truth is green, the median box blue and the 95 % hull red, as in the paper's Fig. 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detector.report.cache import CLASSES

__all__ = ["plot_convergence", "plot_uncertainty_vs_iou", "plot_uncertainty_vs_distance",
           "plot_base_angle", "plot_coverage", "plot_scenes"]

CLASS_COLOURS = {"all": "black", "Car": "tab:blue", "Pedestrian": "tab:orange",
                 "Cyclist": "tab:green"}
METHOD_COLOURS = {"median": "tab:blue", "paper": "tab:purple", "joint": "tab:red",
                  "sampled": "tab:orange", "calibrated": "tab:green"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _col(rows, j=None) -> np.ndarray:
    """Column j of binned means (None -> NaN)."""
    out = []
    for r in rows:
        if r is None:
            out.append(np.nan)
        else:
            out.append(r[j] if j is not None else r)
    return np.asarray(out, dtype=np.float64)


def _legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _centres(edges) -> np.ndarray:
    e = np.asarray(edges, dtype=np.float64)
    return 0.5 * (e[:-1] + e[1:])


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def plot_convergence(convergence: dict, path) -> Path:
    """Std over repeated runs of scores and of total variance against T, one line per
    model (``convergence``: model name -> :func:`~detector.report.cache.convergence_study`
    result or None)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for name, c in convergence.items():
        if not c:
            continue
        for ax, key in zip(axes, ("score_std", "tv_std")):
            ax.plot(c["T"], _col(c[key]), marker="o", label=name)
    for ax, lab in zip(axes, ("std of score over runs", "std of total variance over runs")):
        ax.set_xlabel("forward passes T")
        ax.set_ylabel(lab)
        ax.axvline(10, color="grey", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    _legend(axes[0], fontsize=8)
    return _save(fig, path)


def _hist(ax, edges, counts, colour="grey", label=None, bottom=None):
    e = np.asarray(edges)
    ax.bar(e[:-1], counts, width=np.diff(e), align="edge", color=colour, alpha=0.6,
           edgecolor="white", label=label, bottom=bottom)


def _class_lines(ax, stats: dict, j: int, x, style="-", label_suffix=""):
    for name in ("all", *CLASSES):
        y = _col(stats[name]["mean"], j)
        if np.isfinite(y).any():
            ax.plot(x, y, style, marker=".", color=CLASS_COLOURS[name],
                    label=f"{name}{label_suffix}")


def plot_uncertainty_vs_iou(stats: dict, path, title: str = "") -> Path:
    """Entropy, epistemic and aleatoric total variance against IoU (10 % bins), per
    class, with the IoU histogram (``stats`` = ``uncertainty_stats(...)["by_iou"]``)."""
    plt = _plt()
    x = _centres(stats["all"]["edges"])
    fig, axes = plt.subplots(4, 1, figsize=(6, 8), sharex=True)
    for ax, j, lab in zip(axes, (0, 2, 3), ("Shannon entropy [nat]", "TV epistemic",
                                            "TV aleatoric")):
        _class_lines(ax, stats, j, x)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    _legend(axes[0], fontsize=7, ncol=4)
    bottom = np.zeros(len(x))
    for name in CLASSES:
        c = np.asarray(stats[name]["n"], dtype=float)
        _hist(axes[3], stats["all"]["edges"], c, CLASS_COLOURS[name], name, bottom)
        bottom += c
    axes[3].set_ylabel("detections")
    axes[3].set_xlabel("best BEV IoU with a labelled object")
    _legend(axes[3], fontsize=7)
    if title:
        axes[0].set_title(title)
    return _save(fig, path)


def plot_uncertainty_vs_distance(stats: dict, path, title: str = "") -> Path:
    """Std of x, y [m], multiplicative std of l, w and epistemic/aleatoric total variance
    against distance (matched detections), per class, with the histogram of labelled
    objects' distances (``stats`` = ``uncertainty_stats(...)["by_distance"]``)."""
    plt = _plt()
    x = _centres(stats["all"]["edges"])
    fig, axes = plt.subplots(5, 1, figsize=(6, 10), sharex=True)
    _class_lines(axes[0], stats, 0, x, "-", " x")
    _class_lines(axes[0], stats, 1, x, "--", " y")
    axes[0].set_ylabel("std [m]")
    _class_lines(axes[1], stats, 2, x, "-", " l")
    _class_lines(axes[1], stats, 3, x, "--", " w")
    axes[1].set_ylabel("multiplicative std")
    _class_lines(axes[2], stats, 13, x, "-", " epistemic")
    axes[2].set_ylabel("TV epistemic")
    _class_lines(axes[3], stats, 14, x, "-", " aleatoric")
    axes[3].set_ylabel("TV aleatoric")
    for ax in axes[:4]:
        ax.grid(alpha=0.3)
    _legend(axes[0], fontsize=6, ncol=4)
    gh = stats["gt_histogram"]
    bottom = np.zeros(len(x))
    for name in CLASSES:
        c = np.asarray(gh[name]["n"], dtype=float)
        _hist(axes[4], gh["all"]["edges"], c, CLASS_COLOURS[name], name, bottom)
        bottom += c
    axes[4].set_ylabel("labelled objects")
    axes[4].set_xlabel("distance from the sensor [m]")
    _legend(axes[4], fontsize=7)
    if title:
        axes[0].set_title(title)
    return _save(fig, path)


def plot_base_angle(stats: dict, path, title: str = "") -> Path:
    """Heading std [deg] and std of sin 2phi, cos 2phi against the offset from the
    nearest base angle, with the histogram of labelled headings
    (``stats`` = ``uncertainty_stats(...)["by_base_angle"]``)."""
    plt = _plt()
    x = _centres(stats["all"]["edges"])
    fig, axes = plt.subplots(3, 1, figsize=(6, 6.5), sharex=True)
    _class_lines(axes[0], stats, 2, x)
    axes[0].plot(x, _col(stats["all"]["mean"], 3), ":", color="grey", label="all epistemic")
    axes[0].plot(x, _col(stats["all"]["mean"], 4), "-.", color="grey", label="all aleatoric")
    axes[0].set_ylabel("heading std [deg]")
    _legend(axes[0], fontsize=7, ncol=3)
    axes[1].plot(x, _col(stats["all"]["mean"], 0), "-", marker=".", color="black",
                 label="sin 2phi")
    axes[1].plot(x, _col(stats["all"]["mean"], 1), "--", marker=".", color="black",
                 label="cos 2phi")
    axes[1].set_ylabel("std")
    _legend(axes[1], fontsize=7)
    for ax in axes[:2]:
        ax.grid(alpha=0.3)
    gh = stats["gt_histogram"]
    _hist(axes[2], gh["all"]["edges"], np.asarray(gh["all"]["n"], dtype=float))
    axes[2].set_ylabel("labelled objects")
    axes[2].set_xlabel("difference to the nearest base angle (0 or 90 deg) [deg]")
    if title:
        axes[0].set_title(title)
    return _save(fig, path)


def plot_coverage(coverage: dict, path, title: str = "") -> Path:
    """Coverage (with Clopper-Pearson 95 % bars) and mean area ratio against nominal p,
    per method, and the joint hull's coverage curve (``hull_coverage`` result)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ps = coverage["p_levels"]
    for m in coverage["methods"]:
        cells = [coverage["table"][m][str(p)]["all"] for p in ps]
        cov = _col([c["coverage"] for c in cells])
        lo = np.array([c["ci95"][0] for c in cells])
        hi = np.array([c["ci95"][1] for c in cells])
        err = np.vstack([np.nan_to_num(cov - lo), np.nan_to_num(hi - cov)])
        axes[0].errorbar(ps, cov, yerr=err, marker="o", capsize=3, label=m,
                         color=METHOD_COLOURS[m])
        axes[1].plot(ps, _col([c["mean_area_ratio"] for c in cells]), marker="o", label=m,
                     color=METHOD_COLOURS[m])
    axes[0].plot([0, 1], [0, 1], ":", color="grey")
    axes[0].set_xlabel("nominal p")
    axes[0].set_ylabel("share of true footprints inside")
    _legend(axes[0], fontsize=7)
    axes[1].set_yscale("log")
    axes[1].set_xlabel("nominal p")
    axes[1].set_ylabel("hull area / true area")
    c = coverage["curve"]
    if c["joint"] is not None:
        axes[2].plot(c["p"], c["joint"], color=METHOD_COLOURS["joint"], label="joint")
    if c["calibrated"] is not None:
        axes[2].plot(c["p"], _col(c["calibrated"]), color=METHOD_COLOURS["calibrated"],
                     label="calibrated joint")
    axes[2].plot([0, 1], [0, 1], ":", color="grey")
    axes[2].set_xlabel("nominal p")
    axes[2].set_ylabel("empirical coverage")
    _legend(axes[2], fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        axes[0].set_title(title)
    return _save(fig, path)


def _polygon(ax, corners, colour, lw=1.2, ls="-"):
    c = np.vstack([corners, corners[:1]])
    ax.plot(c[:, 0], c[:, 1], color=colour, lw=lw, ls=ls)


def plot_scenes(cache, matches, path, calibrator=None, p: float = 0.95,
                max_scenes: int = 4, title: str = "") -> Path:
    """Top views of the cached scenes: lidar points, ground truth (green), median box
    (blue), p hull (red; calibrated joint when a calibration is given, else joint) and
    each detection's total variance."""
    from detector.bev_iou import bev_corners
    from uncertain_objects import confidence_hulls

    plt = _plt()
    frames = sorted(cache.scenes)[:max_scenes] or [0]
    ncol = min(2, len(frames))
    nrow = int(np.ceil(len(frames) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.5 * ncol, 5.5 * nrow), squeeze=False)
    for ax, f in zip(axes.ravel(), frames):
        pts = cache.scenes.get(f)
        if pts is not None and len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], s=0.2, color="0.6", rasterized=True)
        gsel = np.flatnonzero(cache.gt["frame"] == f)
        for c in bev_corners(cache.gt["boxes"][gsel]) if len(gsel) else []:
            _polygon(ax, c, "tab:green", 1.5)
        dsel = np.flatnonzero((cache.det["frame"] == f) & (cache.det["scores"] >= 0.3))
        if len(dsel):
            boxes = cache.detections(dsel)
            hulls = None
            if calibrator is not None:
                try:
                    hulls = calibrator.hulls(boxes, p)
                except ValueError:
                    hulls = None
            if hulls is None:
                hulls = confidence_hulls(boxes, p, "joint")
            tv = boxes.var.sum(axis=1)
            for b_c, h, t, (x, y) in zip(boxes.corners(), hulls, tv, boxes.mean[:, :2]):
                _polygon(ax, h.vertices, "tab:red", 1.0)
                _polygon(ax, b_c, "tab:blue", 1.0)
                ax.annotate(f"{t:.2g}", (x, y), fontsize=6, color="tab:red",
                            xytext=(3, 3), textcoords="offset points")
        rng = cache.meta.get("grid_range")
        if rng:
            ax.set_xlim(*rng[0])
            ax.set_ylim(*rng[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        fid = cache.meta["frame_ids"][f] if f < len(cache.meta["frame_ids"]) else f
        ax.set_title(f"{title} frame {fid}".strip(), fontsize=9)
    for ax in axes.ravel()[len(frames):]:
        ax.axis("off")
    return _save(fig, path)

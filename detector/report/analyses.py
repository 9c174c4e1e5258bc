"""The report's numbers: matching, binned uncertainty statistics, rates, timing, AP.

Everything works on a :class:`~detector.report.cache.ModelCache` (numpy only). The
statistics follow the paper's Sec. V ("Validation", "Uncertainty vs. distance"):

- against IoU: each detection's best rotated BEV IoU with a labelled object of its
  frame (any class), in 10 % bins; mean Shannon entropy of the class distribution and
  mean total variance (TV, sum of the six parameter variances), epistemic and
  aleatoric apart; the IoU histogram. Detections with IoU < 0.1 are mostly false
  positives, as in the paper.
- against distance from the sensor (5 m bins to 60 m): std of x and y [m] and the
  multiplicative std ``exp(sigma_log)`` of l and w, each total / epistemic / aleatoric,
  over *matched* detections (the project's matching rule,
  :func:`uncertain_objects.match_boxes`); the histogram of labelled objects' distance.
- against the heading's offset from the nearest base angle (0 or 90 degrees, the
  anchors' orientations; 5-degree bins): std of sin 2phi and cos 2phi and the heading
  std ``0.5 * std(2 phi)`` by the delta method [deg], matched detections.

Per-class curves use the detection's label. Bins with no detection give None.
"""

from __future__ import annotations

import numpy as np

from detector.report.cache import CLASSES, ModelCache
from uncertain_objects.metrics import entropy
from uncertain_objects.stats import clopper_pearson

__all__ = ["IOU_EDGES", "DIST_EDGES", "ANGLE_EDGES", "Matches", "clopper_pearson",
           "binned_mean", "match_cache", "heading_std", "base_angle_offset",
           "class_entropy", "uncertainty_stats", "matching_rates", "timing_summary",
           "ap_summary", "frame_slices"]

IOU_EDGES = tuple(np.round(np.linspace(0.0, 1.0, 11), 10).tolist())
DIST_EDGES = tuple(float(v) for v in np.arange(0.0, 61.0, 5.0))
ANGLE_EDGES = tuple(float(v) for v in np.arange(0.0, 46.0, 5.0))


def binned_mean(x, y, edges) -> dict:
    """Counts and means of ``y`` in bins of ``x``.

    Parameters
    ----------
    x : (N,) values to bin; bins ``[edges[i], edges[i+1])``, the last one closed.
        Values outside the edges are left out.
    y : (N,) or (N, K) values to average, or None (counts only).
    edges : increasing bin edges (B + 1,).

    Returns
    -------
    dict with ``edges`` (list), ``n`` (B ints) and ``mean`` (B values, or B lists of K,
    None where a bin is empty).

    Examples
    --------
    >>> binned_mean([0.05, 0.15, 0.17], [1.0, 2.0, 4.0], [0.0, 0.1, 0.2])["mean"]
    [1.0, 3.0]
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    e = np.asarray(edges, dtype=np.float64)
    if e.ndim != 1 or len(e) < 2 or (np.diff(e) <= 0).any():
        raise ValueError(f"edges must be increasing with at least 2 entries, got {edges!r}")
    b = np.searchsorted(e, x, side="right") - 1
    b[x == e[-1]] = len(e) - 2
    ok = (b >= 0) & (b < len(e) - 1) & np.isfinite(x)
    nb = len(e) - 1
    counts = np.bincount(b[ok], minlength=nb)
    out = {"edges": e.tolist(), "n": counts.astype(int).tolist()}
    if y is None:
        return out
    y = np.asarray(y, dtype=np.float64)
    if y.shape[0] != x.shape[0]:
        raise ValueError(f"y must have {x.shape[0]} rows (one per x), got {y.shape[0]}")
    y2 = y.reshape(len(x), -1 if y.ndim == 1 or len(x) else int(np.prod(y.shape[1:])))
    sums = np.stack([np.bincount(b[ok], weights=y2[ok, j], minlength=nb)
                     for j in range(y2.shape[1])], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = sums / counts[:, None]
    rows = [None if counts[i] == 0 else (mean[i].tolist() if y.ndim > 1 else float(mean[i, 0]))
            for i in range(nb)]
    out["mean"] = rows
    return out


def frame_slices(frame: np.ndarray, n_frames: int) -> list[slice]:
    """Slices of rows per frame for a sorted frame-index array."""
    starts = np.searchsorted(frame, np.arange(n_frames + 1))
    return [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]


class Matches:
    """Detections paired with labelled objects, frame by frame.

    Attributes
    ----------
    det_gt : (N,) int, the matched ground-truth row of each detection, -1 if none.
    gt_det : (G,) int, the matched detection of each object, -1 if missed.
    iou : (N,) best rotated BEV IoU of each detection with any object of its frame.
    det_dist, gt_dist : distances from the sensor [m] of detections and objects.
    """

    def __init__(self, det_gt, gt_det, iou, det_dist, gt_dist):
        self.det_gt, self.gt_det, self.iou = det_gt, gt_det, iou
        self.det_dist, self.gt_dist = det_dist, gt_dist

    @property
    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(detection rows, ground-truth rows) of the matched pairs."""
        d = np.flatnonzero(self.det_gt >= 0)
        return d, self.det_gt[d]


def match_cache(cache: ModelCache) -> Matches:
    """Match every frame's detections to its objects (:func:`uncertain_objects.match_boxes`)
    and take each detection's best BEV IoU."""
    from detector.bev_iou import bev_corners, bev_iou
    from uncertain_objects import match_boxes

    d, g = cache.det, cache.gt
    n, m = len(d["scores"]), len(g["labels"])
    det_gt = np.full(n, -1, np.int64)
    gt_det = np.full(m, -1, np.int64)
    iou = np.zeros(n)
    boxes = cache.detections()
    det5 = np.column_stack([boxes.mean[:, :2], boxes.length, boxes.width, boxes.yaw])
    ds_ = frame_slices(d["frame"], cache.n_frames)
    gs_ = frame_slices(g["frame"], cache.n_frames)
    gt_labels = [CLASSES[int(i)] for i in g["labels"]]
    for sd, sg in zip(ds_, gs_):
        if sd.stop == sd.start or sg.stop == sg.start:
            continue
        gb = g["boxes"][sg]
        iou[sd] = bev_iou(det5[sd], gb).max(axis=1)
        res = match_boxes(boxes[sd], bev_corners(gb), gt_labels[sg])
        det_gt[sd.start + res.pairs[:, 0]] = sg.start + res.pairs[:, 1]
        gt_det[sg.start + res.pairs[:, 1]] = sd.start + res.pairs[:, 0]
    return Matches(det_gt, gt_det, iou, np.hypot(d["mean"][:, 0], d["mean"][:, 1]),
                   np.hypot(g["boxes"][:, 0], g["boxes"][:, 1]))


def heading_std(mean, cov) -> np.ndarray:
    """Heading std [rad] by the delta method: ``0.5 * std(atan2(s, c))`` for
    ``(s, c) = (sin 2phi, cos 2phi)`` with covariance ``cov[..., 4:, 4:]`` (or variances
    ``cov[..., 4:]`` when ``cov`` is (N, 6))."""
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    s, c = mean[:, 4], mean[:, 5]
    r2 = np.maximum(s**2 + c**2, 1e-12)
    if cov.ndim == 2:
        vs, vc, vsc = cov[:, 4], cov[:, 5], 0.0
    else:
        vs, vc, vsc = cov[:, 4, 4], cov[:, 5, 5], cov[:, 4, 5]
    var2 = (c**2 * vs + s**2 * vc - 2 * s * c * vsc) / r2**2
    return 0.5 * np.sqrt(np.maximum(var2, 0.0))


def base_angle_offset(yaw) -> np.ndarray:
    """Difference [deg] of headings to the nearest base angle (0 or 90 degrees), in
    [0, 45]."""
    a = np.mod(np.degrees(np.asarray(yaw, dtype=np.float64)), 90.0)
    return np.minimum(a, 90.0 - a)


def class_entropy(class_probs) -> np.ndarray:
    """Shannon entropy [nat] of each row (N, C) of class probabilities (0 log 0 = 0):
    :func:`uncertain_objects.entropy`."""
    return np.asarray(entropy(np.asarray(class_probs, dtype=np.float64).reshape(
        -1, np.shape(class_probs)[-1])), dtype=np.float64)


def _per_class(labels: np.ndarray, fn) -> dict:
    out = {"all": fn(np.ones(len(labels), dtype=bool))}
    for i, name in enumerate(CLASSES):
        out[name] = fn(labels == i)
    return out


def uncertainty_stats(cache: ModelCache, matches: Matches) -> dict:
    """The paper's uncertainty curves (see the module docstring), overall and per class."""
    d = cache.det
    var, epi, ale = d["cov"].diagonal(axis1=1, axis2=2), d["var_epistemic"], d["var_aleatoric"]
    ent = class_entropy(d["class_probs"])
    labels = d["labels"]
    y_iou = np.column_stack([ent, var.sum(1), epi.sum(1), ale.sum(1)])
    by_iou = _per_class(labels, lambda m: binned_mean(matches.iou[m], y_iou[m], IOU_EDGES))

    matched = matches.det_gt >= 0
    parts = []
    for v in (var, epi, ale):
        parts += [np.sqrt(v[:, 0]), np.sqrt(v[:, 1]), np.exp(np.sqrt(v[:, 2])),
                  np.exp(np.sqrt(v[:, 3]))]
    y_dist = np.column_stack(parts + [ent, epi.sum(1), ale.sum(1)])
    by_dist = _per_class(labels, lambda m: binned_mean(matches.det_dist[m & matched],
                                                       y_dist[m & matched], DIST_EDGES))
    gl = cache.gt["labels"]
    gt_hist = _per_class(gl, lambda m: binned_mean(matches.gt_dist[m], None, DIST_EDGES))

    yaw = 0.5 * np.arctan2(d["mean"][:, 4], d["mean"][:, 5])
    off = base_angle_offset(yaw)
    y_ang = np.column_stack([np.sqrt(var[:, 4]), np.sqrt(var[:, 5]),
                             np.degrees(heading_std(d["mean"], d["cov"])),
                             np.degrees(heading_std(d["mean"], epi)),
                             np.degrees(heading_std(d["mean"], ale))])
    by_angle = _per_class(labels, lambda m: binned_mean(off[m & matched], y_ang[m & matched],
                                                        ANGLE_EDGES))
    gyaw = cache.gt["boxes"][:, 4]
    gt_angle = _per_class(gl, lambda m: binned_mean(base_angle_offset(gyaw[m]), None,
                                                    ANGLE_EDGES))
    return {
        "by_iou": {"columns": ["entropy", "tv_total", "tv_epistemic", "tv_aleatoric"],
                   **by_iou},
        "by_distance": {"columns": [f"{q}_{part}" for part in ("total", "epistemic",
                                                               "aleatoric")
                                    for q in ("std_x", "std_y", "mstd_l", "mstd_w")]
                        + ["entropy", "tv_epistemic", "tv_aleatoric"], **by_dist,
                        "gt_histogram": gt_hist},
        "by_base_angle": {"columns": ["std_sin2phi", "std_cos2phi", "heading_std_deg_total",
                                      "heading_std_deg_epistemic",
                                      "heading_std_deg_aleatoric"], **by_angle,
                          "gt_histogram": gt_angle},
    }


def matching_rates(cache: ModelCache, matches: Matches) -> dict:
    """Per class: labelled objects and the share no detection matched (all, and those
    some lidar return reached: occlusion level < 3), detections and the share with no
    object. Rates carry Clopper-Pearson 95 % intervals."""
    gl, dl = cache.gt["labels"], cache.det["labels"]
    vis = cache.gt["occluded"] < 3

    def rate(k, n):
        lo, hi = clopper_pearson(k, n)
        return {"k": int(k), "n": int(n), "rate": (k / n) if n else None, "ci95": [lo, hi]}

    def entry(cls_mask_gt, cls_mask_det):
        missed = matches.gt_det < 0
        fp = matches.det_gt < 0
        return {"missed": rate(int((missed & cls_mask_gt).sum()), int(cls_mask_gt.sum())),
                "missed_visible": rate(int((missed & cls_mask_gt & vis).sum()),
                                       int((cls_mask_gt & vis).sum())),
                "false_positive": rate(int((fp & cls_mask_det).sum()), int(cls_mask_det.sum()))}

    out = {"all": entry(np.ones(len(gl), bool), np.ones(len(dl), bool))}
    for i, name in enumerate(CLASSES):
        out[name] = entry(gl == i, dl == i)
    return out


def timing_summary(meta: dict) -> dict:
    """Median and mean inference time per frame [ms], with the T passes and with one
    deterministic pass (grid map building included in both)."""
    out = {}
    for key in ("T", "deterministic"):
        t = np.asarray(meta.get("timing_ms", {}).get(key, []), dtype=np.float64)
        t = t[1:] if len(t) > 2 else t  # the first call warms caches up
        out[key] = {"n": int(len(t)), "median_ms": float(np.median(t)) if len(t) else None,
                    "mean_ms": float(np.mean(t)) if len(t) else None}
    return out


def ap_summary(meta: dict, difficulty: str = "moderate") -> dict:
    """BEV AP40 and AP11 [%] per class at one difficulty, from the cached result."""
    ap = meta.get("ap") or {}
    return {c: {k: (ap.get(c, {}).get(difficulty, {}).get(k)) for k in ("ap40", "ap11")}
            for c in CLASSES}


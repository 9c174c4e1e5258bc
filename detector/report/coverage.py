"""Hull coverage on matched detections: how often each hull really holds the truth.

For each nominal level p and method, over matched (detection, true footprint) pairs:
the fraction of true footprints inside the hull, with its Clopper-Pearson 95 %
interval, and the mean ratio of hull area to true footprint area; overall, by class
and by distance bin. Methods:

- ``median``: the median box itself (no uncertainty; the same for every p), the
  baseline a planner without uncertainty would use;
- ``paper``: the seed paper's per-face construction;
- ``joint``: the proven joint hull (coverage >= p if the covariances are right);
- ``sampled``: the smallest joint-family level holding p of sampled footprints;
- ``calibrated``: the calibrated joint hull, :meth:`uncertain_objects.Calibrator.hulls`
  (variance scales, then the conformal level), when a calibration is given.

The Monte Carlo methods (``paper``, ``sampled``) cost milliseconds per hull, so they
run on a seeded random subsample of at most ``max_mc`` matched detections (the same
subsample for both and for every p; its size is reported); the other methods use
every matched detection. A calibration whose class has too few samples for some p
reports that cell as unavailable (None) rather than guessing.

``curve`` gives the empirical coverage of the joint hull, uncalibrated and calibrated,
on a fine grid of p from :func:`uncertain_objects.coverage_level` (vectorised): a
footprint is in the joint hull at level p exactly when its coverage level is <= p.
"""

from __future__ import annotations

import numpy as np

from detector.report.analyses import clopper_pearson
from detector.report.cache import CLASSES
from uncertain_objects import Calibrator, Hulls, UncertainBoxes, confidence_hulls, coverage_level

__all__ = ["P_LEVELS", "METHODS", "COVERAGE_DIST_EDGES", "DEFAULT_MAX_MC", "hull_coverage",
           "coverage_cell", "coverage_curve"]

P_LEVELS = (0.5, 0.9, 0.95, 0.99)
METHODS = ("median", "paper", "joint", "sampled", "calibrated")
COVERAGE_DIST_EDGES = (0.0, 10.0, 20.0, 30.0, 40.0, 80.0)
DEFAULT_MAX_MC = 300
CURVE_P = tuple(np.round(np.linspace(0.05, 0.99, 48), 4).tolist())


def coverage_cell(inside: np.ndarray, ratio: np.ndarray) -> dict:
    """One table cell: ``n``, ``k`` (held), ``coverage``, ``ci95``, ``mean_area_ratio``;
    rows with NaN in ``inside`` (not computed) are left out."""
    ok = np.isfinite(inside)
    n = int(ok.sum())
    k = int(inside[ok].sum())
    lo, hi = clopper_pearson(k, n)
    return {"n": n, "k": k, "coverage": k / n if n else None, "ci95": [lo, hi],
            "mean_area_ratio": float(np.mean(ratio[ok])) if n else None}


def _summary(inside, ratio, labels, dist) -> dict:
    out = {"all": coverage_cell(inside, ratio)}
    for i, name in enumerate(CLASSES):
        m = labels == i
        out[name] = coverage_cell(inside[m], ratio[m])
    e = COVERAGE_DIST_EDGES
    out["by_distance"] = [{"range": [e[j], e[j + 1]],
                           **coverage_cell(inside[(dist >= e[j]) & (dist < e[j + 1])],
                                           ratio[(dist >= e[j]) & (dist < e[j + 1])])}
                          for j in range(len(e) - 1)]
    return out


def _contains(hulls: Hulls, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether each hull holds its true footprint (as 0/1) and each hull's area [m^2]."""
    if len(hulls) == 0:
        return np.zeros(0), np.zeros(0)
    return hulls.contains(np.asarray(corners)).astype(np.float64), hulls.area


def _calibrated(cal: Calibrator, boxes: UncertainBoxes, corners, p) -> tuple:
    """Calibrated hulls class by class; NaN where the class's calibration cannot give p."""
    k = len(boxes)
    inside, area = np.full(k, np.nan), np.full(k, np.nan)
    labels = np.array(boxes.labels, dtype=object)
    for name in sorted(set(boxes.labels)):
        idx = np.flatnonzero(labels == name)
        try:
            hulls = cal.hulls(boxes[idx], p)
        except ValueError:
            continue
        inside[idx], area[idx] = _contains(hulls, corners[idx])
    return inside, area


def coverage_curve(boxes: UncertainBoxes, corners, calibrator: Calibrator | None = None,
                   p_grid=CURVE_P) -> dict:
    """Empirical coverage of joint (and calibrated joint) hulls over a grid of p."""
    p_grid = np.asarray(p_grid, dtype=np.float64)
    out = {"p": p_grid.tolist(), "joint": None, "calibrated": None}
    if len(boxes) == 0:
        return out
    lev = np.asarray(coverage_level(boxes, corners))
    out["joint"] = [(lev <= p).mean() for p in p_grid]
    out["joint"] = [float(v) for v in out["joint"]]
    if calibrator is not None:
        scaled = calibrator.apply(boxes)
        lev_c = np.asarray(coverage_level(scaled, corners))
        labels = np.array(boxes.labels, dtype=object)
        vals = []
        for p in p_grid:
            qs = np.full(len(boxes), np.nan)
            for name in set(labels.tolist()):  # per class (and distance bin, if any)
                idx = np.flatnonzero(labels == name)
                try:
                    qs[idx] = calibrator.levels(boxes[idx], float(p))
                except ValueError:
                    pass
            ok = np.isfinite(qs)
            vals.append(float((lev_c[ok] <= qs[ok]).mean()) if ok.any() else None)
        out["calibrated"] = vals
    return out


def hull_coverage(boxes: UncertainBoxes, true_corners, distances=None,
                  p_levels=P_LEVELS, methods=METHODS, calibrator: Calibrator | None = None,
                  max_mc: int = DEFAULT_MAX_MC, seed: int = 0, progress: bool = False) -> dict:
    """Coverage and area tables of hull methods on matched pairs.

    Parameters
    ----------
    boxes : UncertainBoxes (K), matched detections with the detector's covariances.
    true_corners : (K, 4, 2) true footprints [m], row k matched to box k.
    distances : (K,) distances [m] for the distance bins (default: of the boxes' centres).
    p_levels : nominal levels. methods : subset of :data:`METHODS` (``calibrated`` is
        skipped without a calibrator).
    calibrator : a fitted :class:`uncertain_objects.Calibrator`, optional.
    max_mc : the largest subsample for the Monte Carlo methods (see the module docstring).
    seed : seeds the subsample and the Monte Carlo hulls.
    progress : a tqdm bar over (method, p).

    Returns
    -------
    dict with ``p_levels``, ``methods`` (those run), ``n_matched``, ``n_mc``,
    ``table`` (``{method: {str(p): {"all", "Car", "Pedestrian", "Cyclist": cell,
    "by_distance": [cells]}}}``, cells as :func:`coverage_cell`) and ``curve``.
    """
    if not isinstance(boxes, UncertainBoxes):
        raise ValueError(f"boxes must be UncertainBoxes, got {type(boxes).__name__}")
    corners = np.asarray(true_corners, dtype=np.float64).reshape(-1, 4, 2)
    k = len(boxes)
    if corners.shape[0] != k:
        raise ValueError(f"true_corners must have {k} rows (one per box), got "
                         f"{corners.shape[0]}")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"methods: {m!r} is not one of {list(METHODS)}")
    if isinstance(max_mc, bool) or not isinstance(max_mc, (int, np.integer)) or max_mc < 1:
        raise ValueError(f"max_mc must be a positive integer, got {max_mc!r}")
    methods = [m for m in methods if m != "calibrated" or calibrator is not None]
    dist = (np.hypot(boxes.mean[:, 0], boxes.mean[:, 1]) if distances is None
            else np.asarray(distances, dtype=np.float64))
    labels = np.array([CLASSES.index(s) if s in CLASSES else -1 for s in boxes.labels])
    e0 = corners[:, 1] - corners[:, 0]
    e1 = corners[:, 2] - corners[:, 1]
    true_area = np.hypot(*e0.T) * np.hypot(*e1.T) if k else np.zeros(0)
    rng = np.random.default_rng(seed)
    mc_idx = np.sort(rng.choice(k, min(k, int(max_mc)), replace=False)) if k else np.zeros(0, int)
    table = {}
    jobs = [(m, p) for m in methods for p in p_levels]
    from tqdm import tqdm

    median_cache = None
    for m, p in tqdm(jobs, desc="hull coverage", disable=not progress):
        inside, area = np.full(k, np.nan), np.full(k, np.nan)
        if k == 0:
            pass
        elif m == "median":
            if median_cache is None:
                median_cache = _contains(confidence_hulls(boxes, p, "median"), corners)
            inside, area = median_cache
        elif m == "joint":
            inside, area = _contains(confidence_hulls(boxes, p, "joint"), corners)
        elif m in ("paper", "sampled"):
            sub = boxes[mc_idx]
            hulls = confidence_hulls(sub, p, m, rng=seed)
            inside[mc_idx], area[mc_idx] = _contains(hulls, corners[mc_idx])
        else:
            inside, area = _calibrated(calibrator, boxes, corners, p)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = area / true_area
        table.setdefault(m, {})[str(p)] = _summary(inside, ratio, labels, dist)
    return {"p_levels": [float(p) for p in p_levels], "methods": list(methods),
            "n_matched": int(k), "n_mc": int(len(mc_idx)), "max_mc": int(max_mc),
            "distance_edges": list(COVERAGE_DIST_EDGES), "table": table,
            "curve": coverage_curve(boxes, corners, calibrator)}

"""Frame-bootstrap intervals of KITTI BEV AP.

A 300-frame synthetic set holds about 130 moderate pedestrians; its pedestrian AP40
moves by several points from one such set to the next. :func:`bootstrap_ap` redraws
the frames with replacement (the unit that is sampled: objects of one frame share its
scene) and evaluates each redraw with :func:`detector.evaluation.kitti_ap.evaluate`,
giving a percentile interval per class and difficulty.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from detector.evaluation.kitti_ap import evaluate

__all__ = ["bootstrap_ap"]

DIFFICULTIES = ("easy", "moderate", "hard")


def bootstrap_ap(gt: Sequence, dt: Sequence, calibs: Sequence | None, reps: int,
                 seed: int = 0, level: float = 0.95,
                 classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist"),
                 progress: bool = False) -> dict:
    """Percentile intervals of AP11 and AP40 over ``reps`` frame redraws.

    Parameters
    ----------
    gt, dt, calibs : per frame, as :func:`~detector.evaluation.kitti_ap.evaluate` takes
        them (calibs may be None).
    reps : redraws (>= 1). seed : of the redraws. level : of the intervals, in (0, 1).
    progress : a progress bar over the redraws.

    Returns
    -------
    ``{class: {difficulty: {"ap40": [lo, hi], "ap11": [lo, hi], "ap40_sd": sd}}}`` plus
    ``"reps"``, ``"level"`` and ``"frames"``.
    """
    n = len(gt)
    if len(dt) != n or (calibs is not None and len(calibs) != n):
        raise ValueError(f"gt, dt and calibs must have one entry per frame, got {n}, "
                         f"{len(dt)} and {None if calibs is None else len(calibs)}")
    if n == 0:
        raise ValueError("bootstrap needs at least one frame")
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1, got {reps!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    rng = np.random.default_rng(seed)
    draws = {(c, d, m): [] for c in classes for d in DIFFICULTIES for m in ("ap11", "ap40")}
    for _ in tqdm(range(int(reps)), disable=not progress, desc="bootstrap", unit="redraw"):
        idx = rng.integers(0, n, n)
        res = evaluate([gt[i] for i in idx], [dt[i] for i in idx],
                       None if calibs is None else [calibs[i] for i in idx], classes)
        for (c, d, m), v in draws.items():
            v.append(float(res[c][d][m]))
    q = [100 * (1 - level) / 2, 100 * (1 + level) / 2]
    out: dict = {"reps": int(reps), "level": float(level), "frames": n}
    for c in classes:
        out[c] = {}
        for d in DIFFICULTIES:
            out[c][d] = {m: [float(x) for x in np.percentile(draws[(c, d, m)], q)]
                         for m in ("ap11", "ap40")}
            out[c][d]["ap40_sd"] = float(np.std(draws[(c, d, "ap40")]))
    return out

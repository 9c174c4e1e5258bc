"""The one rule that pairs detections with ground-truth objects.

Calibration, the evaluation report and the closed-loop harness all decide with
:func:`match_detections` which detection belongs to which true object, so the rates
they report (coverage of matched detections, misses, false positives) add up.

The rule
--------
Detections are taken greedily in order of descending score (ties: lower index first).
Each takes the *nearest* still-unmatched ground-truth object of the *same class* whose
centre lies within the class's radius of the detection's centre (Euclidean distance
in the ground plane, sensor frame): 2 m for cars, 1 m for pedestrians and cyclists.
A detection with no such object stays unmatched (a false positive); so does a true
object that no detection takes (a miss). Ties in distance go to the lower
ground-truth index.

Why centre distance and not IoU
-------------------------------
Calibration has to see the detector's large errors: a box whose heading is off by
40 degrees, or whose length is half the truth, is exactly the case whose variance
must be large. Such boxes overlap their object poorly, and an IoU threshold (0.5 or
0.7 in KITTI's AP) would discard them as false positives, leaving calibration with
the easy cases only and the fitted variances too small. The centre radius keeps every
detection that is plausibly *of* the object, whatever its extent and heading errors,
while it is still small against typical gaps between objects of one class.

The radius still truncates: a detection whose centre is off by more than it becomes a
false positive *and* a miss, and position residuals of matched pairs never exceed it.
Position variances fitted on matched pairs are therefore biased low where the
position std approaches half the radius; the evaluation reports both unmatched rates
next to the coverage of matched detections, so such detectors show.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from uncertain_objects._validate import check_finite
from uncertain_objects.boxes import UncertainBoxes
from uncertain_objects.classes import CLASSES

DEFAULT_RADIUS: Mapping[str, float] = dict(zip(CLASSES, (2.0, 1.0, 1.0)))
"""Matching radius per class [m] between detected and true centres."""

__all__ = ["DEFAULT_RADIUS", "MatchResult", "match_boxes", "match_detections"]


class MatchResult(NamedTuple):
    """The outcome of :func:`match_detections`.

    Attributes
    ----------
    pairs : ndarray (K, 2) int64, rows ``(detection index, ground-truth index)`` in the
        order the greedy rule made them (descending detection score).
    unmatched_det : ndarray (N - K,) int64, detections with no object (ascending).
    unmatched_gt : ndarray (M - K,) int64, objects no detection took (ascending).
    """

    pairs: np.ndarray
    unmatched_det: np.ndarray
    unmatched_gt: np.ndarray


def _centres(name: str, value) -> np.ndarray:
    arr = check_finite(name, np.asarray(value, dtype=np.float64))
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got shape {arr.shape}")
    return arr


def _labels(name: str, value, n: int) -> np.ndarray:
    if isinstance(value, str):
        raise ValueError(f"{name} must be a sequence of {n} class names, got {value!r}")
    labels = list(value)
    if len(labels) != n:
        raise ValueError(f"{name} must have {n} entries (one per centre), got {len(labels)}")
    for i, lab in enumerate(labels):
        if not isinstance(lab, str):
            raise ValueError(f"{name}[{i}] must be a str class name, got {lab!r}")
    return np.array(labels, dtype=object)


def _radii(radius: Mapping[str, float] | float, labels: np.ndarray) -> np.ndarray:
    """Matching radius [m] for each detection label."""
    if isinstance(radius, Mapping):
        table = dict(radius)
    else:
        try:
            r = float(radius)
        except (TypeError, ValueError):
            raise ValueError(f"radius must be a mapping class -> metres or a number, "
                             f"got {radius!r}") from None
        table = {lab: r for lab in set(labels)}
    for lab, r in table.items():
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"radius[{lab!r}] must be a positive finite distance [m], got {r!r}")
    missing = sorted(set(labels) - set(table))
    if missing:
        raise ValueError(f"radius has no entry for class {missing[0]!r}; known classes: "
                         f"{sorted(table)}")
    return np.array([float(table[lab]) for lab in labels], dtype=np.float64)


def match_detections(det_centres, det_labels: Sequence[str], det_scores, gt_centres,
                     gt_labels: Sequence[str],
                     radius: Mapping[str, float] | float = DEFAULT_RADIUS) -> MatchResult:
    """Pair detections with ground-truth objects by the project's matching rule.

    Greedily by descending detection score, each detection takes the nearest unmatched
    object of its class whose centre lies within the class radius (see the module
    docstring for the rule and why it is not IoU-based).

    Parameters
    ----------
    det_centres : array_like (N, 2), detected box centres [m], sensor frame.
    det_labels : sequence of N str, detected classes.
    det_scores : array_like (N,), detection scores (any monotone confidence).
    gt_centres : array_like (M, 2), true centres [m], same frame.
    gt_labels : sequence of M str, true classes.
    radius : mapping class -> radius [m] (default :data:`DEFAULT_RADIUS`), or one number
        for all classes. Every detected class must have an entry.

    Returns
    -------
    MatchResult
        ``(pairs (K, 2), unmatched_det, unmatched_gt)``, int64 indices.

    Raises
    ------
    ValueError
        On wrong shapes, non-finite values, a label that is not a str, a class with no
        radius, or a non-positive radius.

    Examples
    --------
    >>> m = match_detections([[0.0, 0.0], [0.5, 0.0]], ["Car", "Car"], [0.6, 0.9],
    ...                      [[0.4, 0.0]], ["Car"])
    >>> m.pairs.tolist(), m.unmatched_det.tolist(), m.unmatched_gt.tolist()
    ([[1, 0]], [0], [])
    """
    det = _centres("det_centres", det_centres)
    gt = _centres("gt_centres", gt_centres)
    n, m = det.shape[0], gt.shape[0]
    dl = _labels("det_labels", det_labels, n)
    gl = _labels("gt_labels", gt_labels, m)
    scores = check_finite("det_scores", np.asarray(det_scores, dtype=np.float64))
    if scores.shape != (n,):
        raise ValueError(f"det_scores must have shape ({n},), got shape {scores.shape}")
    radii = _radii(radius, dl)

    # Squared distances, with pairs that may never match (other class, too far) at inf.
    d2 = np.sum((det[:, None, :] - gt[None, :, :]) ** 2, axis=-1)
    allowed = (dl[:, None] == gl[None, :]) & (d2 <= radii[:, None] ** 2)
    d2 = np.where(allowed, d2, np.inf)

    order = np.argsort(-scores, kind="stable")
    taken = np.zeros(m, dtype=bool)
    pairs = []
    for i in order:
        if m == 0:
            break
        row = np.where(taken, np.inf, d2[i])
        j = int(np.argmin(row))  # first index among equal distances
        if np.isfinite(row[j]):
            taken[j] = True
            pairs.append((int(i), j))
    pairs_arr = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    matched_det = np.zeros(n, dtype=bool)
    matched_det[pairs_arr[:, 0]] = True
    return MatchResult(pairs_arr, np.flatnonzero(~matched_det).astype(np.int64),
                       np.flatnonzero(~taken).astype(np.int64))


def match_boxes(detections, gt_corners, gt_labels: Sequence[str],
                radius: Mapping[str, float] | float = DEFAULT_RADIUS) -> MatchResult:
    """:func:`match_detections` for detector output against true footprints.

    Parameters
    ----------
    detections : UncertainBoxes (N), their mean centres, labels and scores are used.
    gt_corners : array_like (M, 4, 2), true footprint corners [m], same frame.
    gt_labels : sequence of M str.
    radius : as in :func:`match_detections`.

    Returns
    -------
    MatchResult; ``detections[pairs[:, 0]]`` and ``gt_corners[pairs[:, 1]]`` are the
    matched rows that :meth:`uncertain_objects.calibration.Calibrator.fit` takes.
    """
    if not isinstance(detections, UncertainBoxes):
        raise ValueError(f"detections must be UncertainBoxes, got {type(detections).__name__}")
    gt = check_finite("gt_corners", np.asarray(gt_corners, dtype=np.float64))
    if gt.ndim == 1 and gt.size == 0:
        gt = gt.reshape(0, 4, 2)
    if gt.ndim != 3 or gt.shape[1:] != (4, 2):
        raise ValueError(f"gt_corners must have shape (M, 4, 2), got shape {gt.shape}")
    return match_detections(detections.mean[:, :2], detections.labels, detections.scores,
                            gt.mean(axis=1), gt_labels, radius)

"""Mirror test-time augmentation: the grid map mirrored across the sensor's x axis.

The detector trains on scans mirrored ``y -> -y`` half of the time
(:func:`detector.train.augment`), and its backbone is not mirror-equivariant, so the
mirrored grid is a second, different look at the same scene. For the classes asked
(``InferenceSettings.flip_classes``) the detections of both looks are matched per class
by BEV IoU and their scores averaged; a detection that the other look does not confirm
keeps half its score (the other look's probability of the class is taken as 0). Boxes
and covariances stay those of the unmirrored look where it has the detection, so its
uncertainty calibration still applies; only the ranking changes. A mirrored look of one
pass (``flip_single_pass``) only re-scores: it adds no detection of its own. Other
classes come from the unmirrored look alone.
"""

from __future__ import annotations

import numpy as np

from detector.detections import Detections

__all__ = ["MIRROR", "mirror_detections", "fuse_mirrored"]

#: The parameter map of the mirror ``y -> -y`` on ``[x, y, log l, log w, sin 2phi,
#: cos 2phi]``: ``phi -> -phi`` flips ``sin 2phi`` and keeps ``cos 2phi``.
MIRROR = np.diag([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])


def mirror_detections(det: Detections) -> Detections:
    """Detections of the mirrored grid in the sensor frame of the unmirrored one."""
    return Detections(det.mean @ MIRROR, MIRROR @ det.cov_epistemic @ MIRROR,
                      MIRROR @ det.cov_aleatoric @ MIRROR, det.scores.copy(),
                      det.labels.copy(), det.class_probs.copy())


def _halved(det: Detections) -> Detections:
    """Scores and class probabilities averaged with a look that saw background."""
    probs = 0.5 * det.class_probs
    probs[:, -1] += 0.5
    return Detections(det.mean, det.cov_epistemic, det.cov_aleatoric, 0.5 * det.scores,
                      det.labels, probs)


def _match(a: np.ndarray, b: np.ndarray, iou_threshold: float) -> list[tuple[int, int]]:
    """Greedy one-to-one matches (i, j) of boxes (N, 5) and (M, 5), highest IoU first."""
    from detector.bev_iou import bev_iou

    if not len(a) or not len(b):
        return []
    iou = bev_iou(a, b)
    ii, jj = np.nonzero(iou >= iou_threshold)
    order = np.argsort(-iou[ii, jj], kind="stable")
    used_a, used_b, out = set(), set(), []
    for k in order:
        i, j = int(ii[k]), int(jj[k])
        if i not in used_a and j not in used_b:
            used_a.add(i), used_b.add(j), out.append((i, j))
    return out


def fuse_mirrored(det: Detections, mirrored: Detections, classes, iou_threshold: float,
                  score_threshold: float, add_unconfirmed: bool = True) -> Detections:
    """One frame's detections from the unmirrored look ``det`` and the mirrored look
    (already mapped back by :func:`mirror_detections`).

    For each class index in ``classes``: matched pairs (BEV IoU >= ``iou_threshold``)
    keep ``det``'s box and covariance with both looks' scores and class probabilities
    averaged; unmatched detections of ``det``, and with ``add_unconfirmed`` those of the
    mirrored look, keep their own box at half their score; results under
    ``score_threshold`` are dropped. Every other class is ``det``'s. Ordered by score,
    highest first. A mirrored look of one pass without dropout should add nothing
    (``add_unconfirmed=False``): its boxes carry no epistemic spread, so the
    calibration of the MC look does not hold for them.
    """
    classes = sorted({int(c) for c in classes})
    keep = ~np.isin(det.labels, classes)
    parts = [det.select(np.flatnonzero(keep))]
    for c in classes:
        ia, ib = np.flatnonzero(det.labels == c), np.flatnonzero(mirrored.labels == c)
        pairs = _match(det.boxes[ia], mirrored.boxes[ib], iou_threshold)
        ma = np.array([ia[i] for i, _ in pairs], dtype=np.int64)
        mb = np.array([ib[j] for _, j in pairs], dtype=np.int64)
        if ma.size:
            both = det.select(ma)
            both.scores = 0.5 * (both.scores + mirrored.scores[mb])
            both.class_probs = 0.5 * (both.class_probs + mirrored.class_probs[mb])
            parts.append(both)
        parts.append(_halved(det.select(np.setdiff1d(ia, ma))))
        if add_unconfirmed:
            parts.append(_halved(mirrored.select(np.setdiff1d(ib, mb))))
    out = Detections(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                       ("mean", "cov_epistemic", "cov_aleatoric", "scores", "labels",
                        "class_probs")))
    order = np.argsort(-out.scores, kind="stable")
    order = order[out.scores[order] >= score_threshold]
    return out.select(order)

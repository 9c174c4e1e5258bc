"""KITTI bird's-eye-view average precision, following the benchmark's protocol.

The protocol is that of the benchmark's development kit and of its widely used Python
port (kitti-object-eval-python, as shipped with SECOND and OpenPCDet), metric "bev":

1. Overlap is the rotated IoU of the footprints on the ground plane of the rectified
   camera frame, from each object's location (x, z), length and width, and rotation_y.
2. Per class and difficulty, labels and detections are flagged counted, ignored or
   excluded (:mod:`detector.evaluation.difficulty`). DontCare regions only suppress
   false positives in the benchmark's 2-D image metric; for BEV they change nothing.
3. A first matching pass, labels in file order, gives each label the highest-scoring
   free detection with IoU above the class threshold (0.7 car, 0.5 pedestrian and
   cyclist); the scores of the true positives choose up to 41 score thresholds, one per
   recall step of 1/40 (``recall_thresholds``).
4. At each score threshold a second pass gives each label the free detection of highest
   IoU among those scoring at least the threshold (a counted detection before an ignored
   one), and counts true positives, false positives and misses over all frames.
5. Precision at each threshold is replaced by its maximum at that and all later
   (higher-recall) thresholds; AP11 averages samples 0, 4, ..., 40 of the 41, AP40 the
   samples 1, ..., 40. Thresholds beyond those found count as precision 0, which is why
   a set of fewer than 41 labels cannot reach 100.

One deviation, where the benchmark's code divides 0 by 0: a threshold at which no
detection counts has precision 0 here, not NaN.

On top of the benchmark, objects are evaluated in the camera's field of view only, the
same rule for labels and predictions (:func:`detector.kitti.in_camera_fov`), when
calibrations are given.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detector.bev_iou import bev_iou_paired
from detector.evaluation.difficulty import (
    COUNTED,
    DIFFICULTIES,
    EXCLUDED,
    IGNORED,
    MIN_OVERLAP,
    detection_flags,
    label_flags,
)
from detector.kitti import (
    Calib,
    Object3D,
    frame_path,
    in_camera_fov,
    objects_to_velo_boxes,
    read_calib,
    read_imageset,
    read_labels,
)

__all__ = ["N_SAMPLE_PTS", "evaluate", "evaluate_folder", "read_folder", "format_table",
           "camera_bev_boxes", "recall_thresholds", "interpolated_ap"]

log = logging.getLogger(__name__)

N_SAMPLE_PTS = 41
"""Recall samples of the benchmark: 0, 1/40, ..., 1."""
_MAX_WORK = 1 << 21  # elements of one (frames, thresholds, detections) work array
_PAIR_CHUNK = 1 << 20  # (label, detection) pairs whose IoU is computed at once


def camera_bev_boxes(objects: Sequence[Object3D]) -> np.ndarray:
    """Footprints of KITTI objects as BEV boxes, as the benchmark measures them.

    The benchmark takes (x, z) of the rectified camera frame, length, width and
    rotation_y. Here they become the right-handed ground-plane frame ``u = z``
    (forward), ``v = -x`` (left): ``[z, -x, l, w, -rotation_y - pi/2]``, the velodyne
    convention without the calibration's small tilt. IoU is the benchmark's, since the
    map is a rigid motion of the camera's (x, z) plane (a reflection composed with the
    heading flip the camera's downward y implies).

    Parameters
    ----------
    objects : labels or predictions, rectified camera frame.

    Returns
    -------
    (N, 5) array ``[u, v, l, w, yaw]`` [m, m, m, m, rad].
    """
    if not objects:
        return np.zeros((0, 5))
    loc = np.array([o.location for o in objects])
    dims = np.array([o.dimensions for o in objects])  # h, w, l
    ry = np.array([o.rotation_y for o in objects])
    return np.column_stack([loc[:, 2], -loc[:, 0], dims[:, 2], dims[:, 1], -ry - np.pi / 2])


def recall_thresholds(scores, num_gt: int, num_sample_pts: int = N_SAMPLE_PTS) -> np.ndarray:
    """Score thresholds at the benchmark's recall steps (its ``get_thresholds``).

    Walking the true-positive scores from the highest, a score becomes a threshold when
    its recall ``(i + 1) / num_gt`` is at least as close to the next recall step as the
    following score's recall would be; the lowest score always does.

    Parameters
    ----------
    scores : scores of the true positives of the first matching pass.
    num_gt : number of counted labels (> 0 when there are scores).

    Returns
    -------
    Thresholds, decreasing; at most ``num_sample_pts`` of them for a valid input.
    """
    s = np.sort(np.asarray(scores, dtype=np.float64))[::-1]
    if s.size and num_gt <= 0:
        raise ValueError(f"num_gt must be positive when there are scores, got {num_gt}")
    step = 1.0 / (num_sample_pts - 1.0)
    current = 0.0
    out = []
    last = len(s) - 1
    for i, score in enumerate(s):
        left = (i + 1) / num_gt
        right = (i + 2) / num_gt if i < last else left
        if (right - current) < (current - left) and i < last:
            continue
        out.append(score)
        current += step
    return np.asarray(out[:num_sample_pts])


def interpolated_ap(precision) -> tuple[float, float]:
    """AP11 and AP40 [%] from precisions at the score thresholds, in threshold order.

    Missing samples (fewer than 41 thresholds) are precision 0; each sample becomes
    the maximum precision at that and all higher recalls.
    """
    p = np.zeros(N_SAMPLE_PTS)
    prec = np.asarray(precision, dtype=np.float64)[:N_SAMPLE_PTS]
    p[:len(prec)] = prec
    p = np.maximum.accumulate(p[::-1])[::-1]
    return float(p[0::4].sum() / 11 * 100), float(p[1:].sum() / 40 * 100)


@dataclass(frozen=True)
class _Objects:
    """The objects of all frames, flattened; ``frame`` is sorted."""

    frame: np.ndarray      # (K,) frame index
    types: np.ndarray      # (K,) str
    height: np.ndarray     # (K,) 2-D box height [px]
    occluded: np.ndarray   # (K,)
    truncated: np.ndarray  # (K,)
    score: np.ndarray      # (K,) (zeros for labels)
    boxes: np.ndarray      # (K, 5) BEV boxes

    @property
    def local(self) -> np.ndarray:
        """Index of each object within its frame."""
        starts = np.searchsorted(self.frame, self.frame, side="left")
        return np.arange(len(self.frame)) - starts


def _flatten(frames: Sequence[Sequence[Object3D]], calibs, kind: str) -> _Objects:
    rows: list[tuple[int, Object3D]] = []
    for f, objs in enumerate(frames):
        # DontCare takes no part in the BEV metric; its fields are placeholders.
        keep = [o for o in objs if o.type != "DontCare"]
        if calibs is not None and keep:
            inside = in_camera_fov(objects_to_velo_boxes(keep, calibs[f]), calibs[f])
            keep = [o for o, ok in zip(keep, inside) if ok]
        for i, o in enumerate(keep):
            if kind == "detections" and o.score is None:
                raise ValueError(f"detections[{f}][{i}] ({o.type}) has no score; "
                                 f"predictions need the 16th field")
        rows.extend((f, o) for o in keep)
    objs = [o for _, o in rows]
    return _Objects(
        frame=np.array([f for f, _ in rows], dtype=np.int64),
        types=np.array([o.type for o in objs], dtype=str),
        height=np.array([o.bbox[3] - o.bbox[1] for o in objs], dtype=np.float64),
        occluded=np.array([o.occluded for o in objs], dtype=np.int64),
        truncated=np.array([o.truncated for o in objs], dtype=np.float64),
        score=np.array([o.score if o.score is not None else 0.0 for o in objs]),
        boxes=camera_bev_boxes(objs),
    )


def _pad(frame: np.ndarray, sel: np.ndarray, order: np.ndarray) -> np.ndarray:
    """(F, K) global indices of the selected objects per frame (frames in ``order``),
    -1 padded, file order kept within a frame."""
    n_frames = len(order)
    f = frame[sel]
    counts = np.bincount(f, minlength=n_frames)
    width = int(counts.max()) if sel.size else 0
    out = np.full((n_frames, width), -1, dtype=np.int64)
    if sel.size:
        slot = np.arange(sel.size) - np.searchsorted(f, f, side="left")
        rank = np.empty(n_frames, dtype=np.int64)
        rank[order] = np.arange(n_frames)
        out[rank[f], slot] = sel
    return out


def _match(ov, gt_flag, dt_flag, score, min_overlap, thresholds):
    """The benchmark's greedy matching for a block of frames, all thresholds at once.

    ``ov`` (F, G, D) IoU; ``gt_flag`` (F, G) and ``dt_flag`` (F, D) flags, EXCLUDED in
    padding; rows sorted by decreasing number of labels, so the frames holding label
    slot g are a prefix. ``thresholds`` None runs the first pass (highest score wins,
    all detections) and returns the true-positive scores; otherwise (T,) thresholds
    run the second pass and give (tp, fp, fn) per threshold.
    """
    first = thresholds is None
    thr = np.zeros(1) if first else np.asarray(thresholds)
    active = (dt_flag != EXCLUDED)[:, None, :]
    if not first:
        active = active & (score[:, None, :] >= thr[None, :, None])
    active = np.broadcast_to(active, (len(ov), len(thr), ov.shape[2]))
    assigned = np.zeros(active.shape, dtype=bool)
    tp = np.zeros(len(thr), dtype=np.int64)
    fn = np.zeros(len(thr), dtype=np.int64)
    tp_scores = []
    n_labels = (gt_flag != EXCLUDED).sum(axis=1)
    if ov.shape[2] == 0:  # no detections: every counted label is missed
        if first:
            return np.zeros(0)
        fn[:] = (gt_flag == COUNTED).sum()
        return tp, np.zeros(len(thr), dtype=np.int64), fn
    for g in range(ov.shape[1]):
        n = int((n_labels > g).sum())
        cand = active[:n] & ~assigned[:n] & (ov[:n, None, g, :] > min_overlap)
        if first:
            key = np.where(cand, score[:n, None, :], -np.inf)
            j = np.argmax(key, axis=2)
            matched = cand.any(axis=2)
        else:
            counted = cand & (dt_flag[:n, None, :] == COUNTED)
            ignored = cand & (dt_flag[:n, None, :] == IGNORED)
            has_counted = counted.any(axis=2)
            j_counted = np.argmax(np.where(counted, ov[:n, None, g, :], -np.inf), axis=2)
            j = np.where(has_counted, j_counted, np.argmax(ignored, axis=2))
            matched = has_counted | ignored.any(axis=2)
        label_counted = (gt_flag[:n, g] == COUNTED)[:, None]
        det_counted = np.take_along_axis(dt_flag[:n], j, axis=1) == COUNTED
        fn += (~matched & label_counted).sum(axis=0)
        hit = matched & label_counted & det_counted
        tp += hit.sum(axis=0)
        if first:
            tp_scores.append(np.take_along_axis(score[:n], j, axis=1)[hit])
        rows, ts = np.nonzero(matched)
        assigned[rows, ts, j[rows, ts]] = True
    if first:
        return np.concatenate(tp_scores) if tp_scores else np.zeros(0)
    fp = (active & ~assigned & (dt_flag == COUNTED)[:, None, :]).sum(axis=(0, 2))
    return tp, fp, fn


class _PairTable:
    """BEV IoU of every label with every detection of the same frame, computed once."""

    def __init__(self, gt: _Objects, dt: _Objects, n_frames: int):
        self.gt_count = np.bincount(gt.frame, minlength=n_frames)
        self.dt_count = np.bincount(dt.frame, minlength=n_frames)
        per_frame = self.gt_count * self.dt_count
        self.offset = np.concatenate([[0], np.cumsum(per_frame)])
        self.gt_local, self.dt_local = gt.local, dt.local
        gt_start = np.concatenate([[0], np.cumsum(self.gt_count)])
        dt_start = np.concatenate([[0], np.cumsum(self.dt_count)])
        self.iou = np.zeros(int(self.offset[-1]))
        # Frame blocks of about _PAIR_CHUNK pairs; within a frame, label-major.
        f0 = 0
        while f0 < n_frames:
            f1 = int(np.searchsorted(self.offset, self.offset[f0] + _PAIR_CHUNK, "right"))
            f1 = min(max(f1 - 1, f0 + 1), n_frames)
            labels = np.arange(gt_start[f0], gt_start[f1])
            reps = self.dt_count[gt.frame[labels]]
            gi = np.repeat(labels, reps)
            if gi.size:
                block_start = np.repeat(np.cumsum(reps) - reps, reps)
                di = dt_start[gt.frame[gi]] + np.arange(gi.size) - block_start
                lo = int(self.offset[f0])
                self.iou[lo:lo + gi.size] = bev_iou_paired(gt.boxes[gi], dt.boxes[di])
            f0 = f1

    def gather(self, g_pad: np.ndarray, d_pad: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(F, G, D) IoU for padded label and detection index arrays of ``frames``."""
        ok = (g_pad[:, :, None] >= 0) & (d_pad[:, None, :] >= 0)
        idx = (self.offset[frames][:, None, None]
               + self.gt_local[np.maximum(g_pad, 0)][:, :, None]
               * self.dt_count[frames][:, None, None]
               + self.dt_local[np.maximum(d_pad, 0)][:, None, :])
        out = np.zeros(ok.shape)
        out[ok] = self.iou[idx[ok]]
        return out


def _evaluate_one(gt: _Objects, dt: _Objects, pairs: _PairTable, n_frames: int, cls: str,
                  difficulty: str) -> dict[str, float]:
    min_overlap = MIN_OVERLAP[cls.lower()]
    gflag = label_flags(gt.types, gt.height, gt.occluded, gt.truncated, cls, difficulty)
    dflag = detection_flags(dt.types, dt.height, cls, difficulty)
    num_valid = int((gflag == COUNTED).sum())
    g_sel = np.flatnonzero(gflag != EXCLUDED)
    d_sel = np.flatnonzero(dflag != EXCLUDED)
    order = np.argsort(-np.bincount(gt.frame[g_sel], minlength=n_frames), kind="stable")
    g_pad = _pad(gt.frame, g_sel, order)
    d_pad = _pad(dt.frame, d_sel, order)
    blocks = []
    width = max(d_pad.shape[1], 1) * N_SAMPLE_PTS
    step = max(1, _MAX_WORK // width)
    for start in range(0, n_frames, step):
        sl = slice(start, start + step)
        frames = order[sl]
        gp, dp = g_pad[sl], d_pad[sl]
        # Trim the padding this block does not use.
        gp = gp[:, : int((gp >= 0).sum(axis=1).max(initial=0))]
        dp = dp[:, : int((dp >= 0).sum(axis=1).max(initial=0))]
        ov = pairs.gather(gp, dp, frames)
        gf = np.where(gp >= 0, gflag[np.maximum(gp, 0)], EXCLUDED)
        df = np.where(dp >= 0, dflag[np.maximum(dp, 0)], EXCLUDED)
        sc = np.where(dp >= 0, dt.score[np.maximum(dp, 0)], -np.inf)
        blocks.append((ov, gf, df, sc))
    scores = np.concatenate([np.zeros(0)] + [_match(*b, min_overlap, None) for b in blocks])
    thresholds = recall_thresholds(scores, num_valid)
    if thresholds.size == 0:
        return {"ap11": 0.0, "ap40": 0.0}
    tp = np.zeros(len(thresholds), dtype=np.int64)
    fp = np.zeros_like(tp)
    for b in blocks:
        t, f, _ = _match(*b, min_overlap, thresholds)
        tp += t
        fp += f
    denom = tp + fp
    precision = np.where(denom > 0, tp / np.maximum(denom, 1), 0.0)
    ap11, ap40 = interpolated_ap(precision)
    return {"ap11": ap11, "ap40": ap40}


def evaluate(gt: Sequence[Sequence[Object3D]], dt: Sequence[Sequence[Object3D]],
             calibs: Sequence[Calib] | None = None,
             classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist")) -> dict:
    """KITTI BEV AP of detections against labels, frame by frame.

    Parameters
    ----------
    gt : per frame, the labels (rectified camera frame; DontCare allowed).
    dt : per frame, the detections, same format with a score each.
    calibs : per frame, the calibration; when given, labels and detections outside the
        camera's field of view (:func:`detector.kitti.in_camera_fov`) are dropped.
    classes : classes to evaluate: Car, Pedestrian, Cyclist, Van, Person_sitting, Truck.

    Returns
    -------
    ``{cls: {"easy"|"moderate"|"hard": {"ap11": float, "ap40": float}}}``, AP [%].

    Examples
    --------
    >>> from detector.kitti import Object3D
    >>> car = Object3D("Car", 0.0, 0, 0.0, [0, 0, 50, 50], [1.5, 1.6, 3.9], [2, 1.7, 20],
    ...                0.0, score=0.9)
    >>> evaluate([[car]], [[car]], classes=("Car",))["Car"]["easy"]["ap40"]  # 1 of 41
    0.0
    """
    if len(gt) != len(dt):
        raise ValueError(f"gt and dt must have one entry per frame, got {len(gt)} and "
                         f"{len(dt)}")
    if calibs is not None and len(calibs) != len(gt):
        raise ValueError(f"calibs must have one entry per frame, got {len(calibs)} for "
                         f"{len(gt)} frames")
    for c in classes:
        if c.lower() not in MIN_OVERLAP:
            raise ValueError(f"classes: unknown class {c!r}; choose from "
                             f"{sorted(MIN_OVERLAP)}")
    n_frames = len(gt)
    g = _flatten(gt, calibs, "labels")
    d = _flatten(dt, calibs, "detections")
    pairs = _PairTable(g, d, n_frames)
    return {c: {diff: _evaluate_one(g, d, pairs, n_frames, c, diff) for diff in DIFFICULTIES}
            for c in classes}


def evaluate_folder(data_root, pred_dir, split: str = "val",
                    classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist")) -> dict:
    """:func:`evaluate` on a KITTI folder and a folder of prediction files.

    Parameters
    ----------
    data_root : ROOT with ``ImageSets/SPLIT.txt`` and ``training/{label_2,calib}``.
    pred_dir : folder of ``ID.txt`` prediction files (label format, 16th field the
        score). A missing file means no detections in that frame (logged).
    split : image set to evaluate.
    """
    gt, dt, calibs = read_folder(data_root, pred_dir, split, classes)
    return evaluate(gt, dt, calibs, classes)


def read_folder(data_root, pred_dir, split: str = "val",
                classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist")
                ) -> tuple[list, list, list]:
    """The labels, predictions and calibrations per frame of :func:`evaluate_folder`
    (its warnings included), for :func:`evaluate` or a bootstrap over frames."""
    root, pred = Path(data_root), Path(pred_dir)
    if not pred.is_dir():
        raise FileNotFoundError(f"prediction folder not found: {pred}")
    ids = read_imageset(root, split)
    gt, dt, calibs, missing = [], [], [], []
    for fid in ids:
        gt.append(read_labels(frame_path(root, "label", fid)))
        calibs.append(read_calib(frame_path(root, "calib", fid)))
        path = pred / f"{fid}.txt"
        if path.is_file():
            dt.append(read_labels(path))
        else:
            missing.append(fid)
            dt.append([])
    if missing:
        log.warning("%d of %d frames have no prediction file in %s (counted as no "
                    "detections), e.g. %s", len(missing), len(ids), pred, missing[0])
    for text in few_label_warnings(gt, calibs, classes):
        log.warning("%s", text)
    return gt, dt, calibs


def few_label_warnings(gt: Sequence[Sequence[Object3D]], calibs=None,
                       classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist")) -> list[str]:
    """A sentence for every class whose AP at some difficulty rests on fewer than
    ``N_SAMPLE_PTS`` (41) counted labels: with n labels recall moves in steps of 1/n,
    so one label moves AP40 by whole points, and with none it is undefined (shown 0)."""
    g = _flatten(gt, calibs, "labels")
    out = []
    for c in classes:
        few = []
        for diff in DIFFICULTIES:
            n = int((label_flags(g.types, g.height, g.occluded, g.truncated, c, diff)
                     == COUNTED).sum())
            if n < N_SAMPLE_PTS:
                few.append(f"{diff} {n}")
        if few:
            out.append(f"{c}: only {', '.join(few)} counted labels, fewer than the "
                       f"{N_SAMPLE_PTS} recall points of AP40: its AP there is coarse (0 "
                       f"labels: undefined, shown as 0); evaluate more frames before "
                       f"reading it")
    return out


def format_table(result: dict) -> str:
    """A text table of :func:`evaluate`'s result: one row per class, AP11 and AP40 [%]
    for easy, moderate, hard."""
    short = {"easy": "easy", "moderate": "mod", "hard": "hard"}
    head = (f"{'BEV AP [%]':<16}"
            + "".join(f"{'AP11 ' + short[d]:>10}" for d in DIFFICULTIES)
            + "".join(f"{'AP40 ' + short[d]:>10}" for d in DIFFICULTIES))
    lines = [head, "-" * len(head)]
    for cls, per in result.items():
        lines.append(f"{cls:<16}" + "".join(f"{per[d]['ap11']:>10.2f}" for d in DIFFICULTIES)
                     + "".join(f"{per[d]['ap40']:>10.2f}" for d in DIFFICULTIES))
    return "\n".join(lines)

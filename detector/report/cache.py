"""Run a detector over a split once; keep what the report needs on disk.

A cache folder holds, for one model on one split::

    meta.json   format "uncertain-objects-report-cache", version 1: model, configuration,
                MC mode, T, data root, split, frame ids, detector grid range, per-frame
                inference times (T passes and one deterministic pass), BEV AP, the
                convergence study (std over repeated runs against T)
    det.npz     detections of all frames, struct-of-arrays: frame (N,), mean (N, 6),
                cov (N, 6, 6), var_epistemic (N, 6), var_aleatoric (N, 6), scores (N,),
                labels (N,) int (0 car, 1 pedestrian, 2 cyclist), class_probs (N, C)
    gt.npz      labelled objects whose centre lies in the detector's grid range:
                frame (G,), boxes (G, 5) [x, y, l, w, yaw], labels (G,) int,
                occluded (G,) (KITTI occlusion level; 3 = no return reached it)
    scenes.npz  lidar points of a few frames for the qualitative figure (subsampled)

All coordinates are the sensor (velodyne) frame [m]; covariances are the detector's
own, uncalibrated. Figures and tables are recomputed from these files (``--redraw``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from detector.flip_cli import flip_record
from uncertain_objects import UncertainBoxes
from uncertain_objects.classes import CLASSES

__all__ = ["CACHE_FORMAT", "CACHE_VERSION", "CLASSES", "ModelCache", "collect",
           "convergence_study", "frame_truth", "save_cache", "load_cache", "boxes_to_objects"]

CACHE_FORMAT = "uncertain-objects-report-cache"
CACHE_VERSION = 1
CLASS_HEIGHTS = (1.56, 1.73, 1.73)  # box heights [m] for the KITTI files (BEV only matters)
_DET_KEYS = ("frame", "mean", "cov", "var_epistemic", "var_aleatoric", "scores", "labels",
             "class_probs")
_GT_KEYS = ("frame", "boxes", "labels", "occluded")


def _empty_det(n_classes: int = 4) -> dict:
    return {"frame": np.zeros(0, np.int64), "mean": np.zeros((0, 6)),
            "cov": np.zeros((0, 6, 6)), "var_epistemic": np.zeros((0, 6)),
            "var_aleatoric": np.zeros((0, 6)), "scores": np.zeros(0),
            "labels": np.zeros(0, np.int64), "class_probs": np.zeros((0, n_classes))}


def _label_index(name: str) -> int:
    if name not in CLASSES:
        raise ValueError(f"label must be one of {list(CLASSES)}, got {name!r}")
    return CLASSES.index(name)


@dataclass(frozen=True, eq=False)
class ModelCache:
    """Detections and ground truth of one model on one split (see the module docstring).

    Attributes
    ----------
    meta : dict, JSON-serialisable (model, T, frame_ids, timing_ms, ap, convergence, ...).
    det : dict of arrays, keys ``frame, mean, cov, var_epistemic, var_aleatoric, scores,
        labels, class_probs``.
    gt : dict of arrays, keys ``frame, boxes, labels, occluded``.
    scenes : dict ``frame index -> (P, 4) float32 points`` for the qualitative figure.
    """

    meta: dict
    det: dict
    gt: dict
    scenes: dict = field(default_factory=dict)

    @classmethod
    def from_frames(cls, meta: dict, detections, truths, scenes: dict | None = None
                    ) -> ModelCache:
        """Stack per-frame results.

        Parameters
        ----------
        meta : dict; ``frame_ids`` is filled in (0, 1, ...) when missing.
        detections : sequence of UncertainBoxes, one per frame (labels in
            :data:`CLASSES`; missing variance parts count as zero).
        truths : sequence of ``(boxes (G, 5) [x, y, l, w, yaw], labels (G,) str,
            occluded (G,) int or None)``, one per frame.
        scenes : optional ``frame index -> points``.
        """
        if len(detections) != len(truths):
            raise ValueError(f"detections and truths must have one entry per frame, got "
                             f"{len(detections)} and {len(truths)}")
        det = {k: [] for k in _DET_KEYS}
        gt = {k: [] for k in _GT_KEYS}
        n_cls = 4
        for i, (b, (boxes, labels, occ)) in enumerate(zip(detections, truths)):
            if not isinstance(b, UncertainBoxes):
                raise ValueError(f"detections[{i}] must be UncertainBoxes, got "
                                 f"{type(b).__name__}")
            n = len(b)
            cp = b.class_probs
            if cp is not None and n:
                n_cls = cp.shape[1]
            det["frame"].append(np.full(n, i, np.int64))
            det["mean"].append(b.mean)
            det["cov"].append(b.cov)
            det["var_epistemic"].append(np.zeros((n, 6)) if b.var_epistemic is None
                                        else b.var_epistemic)
            det["var_aleatoric"].append(np.zeros((n, 6)) if b.var_aleatoric is None
                                        else b.var_aleatoric)
            det["scores"].append(b.scores)
            det["labels"].append(np.array([_label_index(s) for s in b.labels], np.int64))
            det["class_probs"].append(cp if cp is not None else None)
            boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
            g = len(boxes)
            if len(labels) != g:
                raise ValueError(f"truths[{i}]: {g} boxes but {len(labels)} labels")
            gt["frame"].append(np.full(g, i, np.int64))
            gt["boxes"].append(boxes)
            gt["labels"].append(np.array([_label_index(s) for s in labels], np.int64))
            gt["occluded"].append(np.zeros(g, np.int64) if occ is None
                                  else np.asarray(occ, np.int64).reshape(g))
        cps = det.pop("class_probs")
        cps = [np.zeros((len(s), n_cls)) if c is None or len(c) == 0 else c
               for c, s in zip(cps, det["scores"])]
        out_det = _empty_det(n_cls)
        for k, v in det.items():
            if v:
                out_det[k] = np.concatenate(v)
        if cps:
            out_det["class_probs"] = np.concatenate(cps).reshape(-1, n_cls)
        out_gt = {"frame": np.zeros(0, np.int64), "boxes": np.zeros((0, 5)),
                  "labels": np.zeros(0, np.int64), "occluded": np.zeros(0, np.int64)}
        for k, v in gt.items():
            if v:
                out_gt[k] = np.concatenate(v)
        meta = dict(meta)
        meta.setdefault("frame_ids", [f"{i:06d}" for i in range(len(truths))])
        return cls(meta, out_det, out_gt, dict(scenes or {}))

    @property
    def n_frames(self) -> int:
        return len(self.meta["frame_ids"])

    def detections(self, index=None) -> UncertainBoxes:
        """The detections (all, or ``index``: mask or indices) as UncertainBoxes."""
        d = self.det
        idx = np.arange(len(d["scores"])) if index is None else np.arange(
            len(d["scores"]))[index]
        return UncertainBoxes(d["mean"][idx], cov=d["cov"][idx],
                              labels=[CLASSES[int(i)] for i in d["labels"][idx]],
                              scores=d["scores"][idx], class_probs=d["class_probs"][idx],
                              var_epistemic=d["var_epistemic"][idx],
                              var_aleatoric=d["var_aleatoric"][idx])


def boxes_to_objects(boxes: UncertainBoxes, calib, ground_z: float = -1.73) -> list:
    """KITTI :class:`~detector.kitti.Object3D` predictions of detections (camera frame)."""
    from detector.kitti import velo_boxes_to_objects

    if len(boxes) == 0:
        return []
    lab = np.array([_label_index(s) for s in boxes.labels])
    h = np.asarray(CLASS_HEIGHTS)[lab]
    velo = np.column_stack([boxes.mean[:, 0], boxes.mean[:, 1], ground_z + h / 2,
                            boxes.length, boxes.width, h, boxes.yaw])
    return velo_boxes_to_objects(velo, calib, list(boxes.labels), boxes.scores)


def frame_truth(frame, spec=None):
    """Labelled car, pedestrian and cyclist boxes of a frame whose centre lies in the
    grid range of ``spec`` (all when None): ``(boxes (G, 5) [x, y, l, w, yaw] velodyne
    frame, labels, occluded (G,))``."""
    from detector.kitti import objects_to_velo_boxes

    objs = [o for o in frame.objects if o.type in CLASSES]
    boxes7 = objects_to_velo_boxes(objs, frame.calib).reshape(-1, 7) if objs else np.zeros((0, 7))
    boxes = np.asarray(boxes7, dtype=np.float64)[:, [0, 1, 3, 4, 6]]
    keep = np.ones(len(objs), dtype=bool)
    if spec is not None:
        keep = ((boxes[:, 0] >= spec.x_range[0]) & (boxes[:, 0] < spec.x_range[1])
                & (boxes[:, 1] >= spec.y_range[0]) & (boxes[:, 1] < spec.y_range[1]))
    return (boxes[keep], [o.type for o, k in zip(objs, keep) if k],
            np.array([o.occluded for o, k in zip(objs, keep) if k], np.int64))


def convergence_study(det, scans, Ts=(1, 2, 3, 5, 7, 10, 15, 20), repeats: int = 5,
                      mode: str | None = None, seed: int = 0, progress: bool = False) -> dict:
    """How the MC estimates settle with the number of passes T.

    For each scan, the detections of one run with ``max(Ts)`` passes are the reference
    objects. For each T, the scan is detected ``repeats`` times (torch seeded per run);
    each run's detections are matched to the reference objects by the project's
    matching rule; per object, the std over the runs of its score and of its total
    variance is taken (objects found in every run), then averaged over objects. The
    std falls as T grows; where it flattens is the T worth paying for (the paper saw
    about ten).

    Returns
    -------
    dict with ``T`` (list), ``score_std``, ``tv_std`` (mean over objects of the std over
    runs), ``score_mean``, ``tv_mean`` (the estimates themselves), ``n_objects`` (per T),
    ``repeats``.
    """
    import torch

    from uncertain_objects import match_detections

    Ts = sorted({int(t) for t in Ts})
    rec = {t: {"score": [], "tv": []} for t in Ts}
    for si, pts in enumerate(scans):
        torch.manual_seed(seed + 7919 * si)
        ref = det.detect(pts, T=max(Ts), mode=mode)
        if len(ref) == 0:
            continue
        for t in Ts:
            sc = np.full((repeats, len(ref)), np.nan)
            tv = np.full((repeats, len(ref)), np.nan)
            for r in range(repeats):
                torch.manual_seed(seed + 1_000_003 * (r + 1) + 7919 * si + 31 * t)
                d = det.detect(pts, T=t, mode=mode)
                if len(d) == 0:
                    continue
                m = match_detections(d.mean[:, :2], d.labels, d.scores, ref.mean[:, :2],
                                     ref.labels)
                di, ri = m.pairs[:, 0], m.pairs[:, 1]
                sc[r, ri] = d.scores[di]
                tv[r, ri] = d.var[di].sum(axis=1)
            full = np.isfinite(sc).all(axis=0)
            rec[t]["score"].append(sc[:, full])
            rec[t]["tv"].append(tv[:, full])
    out = {"T": Ts, "repeats": int(repeats), "score_std": [], "tv_std": [], "score_mean": [],
           "tv_mean": [], "n_objects": []}
    for t in Ts:
        sc = np.concatenate(rec[t]["score"], axis=1) if rec[t]["score"] else np.zeros((1, 0))
        tv = np.concatenate(rec[t]["tv"], axis=1) if rec[t]["tv"] else np.zeros((1, 0))
        n = sc.shape[1]
        out["n_objects"].append(int(n))
        for key, a in (("score", sc), ("tv", tv)):
            out[f"{key}_std"].append(float(a.std(axis=0).mean()) if n else None)
            out[f"{key}_mean"].append(float(a.mean()) if n else None)
    return out


def collect(det, ds, *, model: str, T: int = 15, mode: str | None = None, frames: int = 0,
            timing_frames: int = 20, convergence_frames: int = 4,
            convergence_Ts=(1, 2, 3, 5, 7, 10, 15, 20), convergence_repeats: int = 5,
            scene_frames: int = 4, scene_points: int = 30000, progress: bool = True,
            seed: int = 0) -> ModelCache:
    """Run ``det`` over (the first ``frames`` of) ``ds`` and gather a :class:`ModelCache`.

    Parameters
    ----------
    det : a :class:`detector.api.Detector` (or anything with ``detect(points, T, mode)``
        returning UncertainBoxes, and optionally ``spec`` and ``config``).
    ds : a :class:`detector.dataset.KittiDataset` with labels.
    model : the name the report shows (registry key or checkpoint path).
    T, mode : MC passes and scheme (None: the configuration's default).
    frames : 0 for all frames, else the first ``frames``.
    timing_frames : frames also run with one deterministic pass for the timing table.
    convergence_frames : frames of the convergence study (0: none; skipped for
        configurations without dropout, where T is ignored).
    scene_frames, scene_points : frames (with the most labelled objects among the
        first 50) whose points are kept, subsampled, for the qualitative figure.
    seed : torch is seeded per frame (``seed + frame index``), so runs repeat.
    """
    import torch
    from tqdm import tqdm

    from detector.evaluation.kitti_ap import evaluate

    if isinstance(T, bool) or not isinstance(T, (int, np.integer)) or T < 1:
        raise ValueError(f"T must be an integer >= 1, got {T!r}")
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 0:
        raise ValueError(f"frames must be a non-negative integer, got {frames!r}")
    n = len(ds) if frames == 0 else min(int(frames), len(ds))
    if n == 0:
        raise ValueError(f"the split {getattr(ds, 'split', '?')!r} has no frames")
    spec = getattr(det, "spec", None)
    config = getattr(det, "config", None)
    ground_z = float(getattr(spec, "ground_z", -1.73))
    dets, truths, gt_objs, dt_objs, calibs, ids = [], [], [], [], [], []
    t_T, t_1 = [], []
    n_labels = []
    for i in tqdm(range(n), desc=f"detect {model}", disable=not progress):
        frame = ds[i]
        torch.manual_seed(seed + i)
        t0 = time.perf_counter()
        b = det.detect(frame.points, T=int(T), mode=mode)
        t_T.append(1000 * (time.perf_counter() - t0))
        if i < timing_frames:
            t0 = time.perf_counter()
            det.detect(frame.points, T=1, mode="deterministic")
            t_1.append(1000 * (time.perf_counter() - t0))
        truth = frame_truth(frame, spec)
        dets.append(b)
        truths.append(truth)
        n_labels.append(len(truth[0]))
        ids.append(frame.frame_id)
        calibs.append(frame.calib)
        gt_objs.append(frame.objects)
        dt_objs.append(boxes_to_objects(b, frame.calib, ground_z))
    ap = evaluate(gt_objs, dt_objs, calibs, classes=CLASSES)
    order = np.argsort(-np.asarray(n_labels[:50]), kind="stable")[:scene_frames]
    rng = np.random.default_rng(seed)
    scenes = {}
    for i in order:
        pts = ds[int(i)].points
        if len(pts) > scene_points:
            pts = pts[np.sort(rng.choice(len(pts), scene_points, replace=False))]
        scenes[int(i)] = np.asarray(pts, dtype=np.float32)
    conv = None
    if convergence_frames and (config is None or config.has_dropout):
        scans = [ds[i].points for i in range(min(convergence_frames, n))]
        conv = convergence_study(det, scans, convergence_Ts, convergence_repeats, mode, seed)
    meta = {"format": CACHE_FORMAT, "version": CACHE_VERSION, "model": str(model),
            "config": getattr(config, "key", None),
            "display_name": getattr(config, "display_name", str(model)),
            "mode": mode or (config.default_mode.value if config is not None else None),
            "T": int(T) if config is None or config.has_dropout else 1,
            "data": str(getattr(ds, "root", "")), "split": getattr(ds, "split", None),
            "frame_ids": ids,
            "grid_range": None if spec is None else [list(spec.x_range), list(spec.y_range)],
            "timing_ms": {"T": t_T, "deterministic": t_1}, "ap": ap, "convergence": conv,
            **flip_record(det)}
    return ModelCache.from_frames(meta, dets, truths, scenes)


def save_cache(cache: ModelCache, folder) -> Path:
    """Write a cache folder (atomic per file); returns its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, arrays in (("det.npz", cache.det), ("gt.npz", cache.gt),
                         ("scenes.npz", {str(k): v for k, v in cache.scenes.items()})):
        tmp = folder / f".{name}.tmp{os.getpid()}.npz"
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, folder / name)
    tmp = folder / f".meta.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(cache.meta, indent=1))
    os.replace(tmp, folder / "meta.json")
    return folder


def load_cache(folder) -> ModelCache:
    """Read what :func:`save_cache` wrote; FileNotFoundError or ValueError if it cannot."""
    folder = Path(folder)
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"no detection cache in {folder} (missing meta.json); run "
                                f"without --redraw first")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != CACHE_FORMAT or meta.get("version") != CACHE_VERSION:
        raise ValueError(f"cache {folder}: format {meta.get('format')!r} version "
                         f"{meta.get('version')!r}, this code reads {CACHE_FORMAT!r} "
                         f"version {CACHE_VERSION}")
    with np.load(folder / "det.npz") as f:
        det = {k: f[k] for k in f.files}
    with np.load(folder / "gt.npz") as f:
        gt = {k: f[k] for k in f.files}
    scenes = {}
    if (folder / "scenes.npz").is_file():
        with np.load(folder / "scenes.npz") as f:
            scenes = {int(k): f[k] for k in f.files}
    return ModelCache(meta, det, gt, scenes)

"""How the detector's uncertainty behaves on a labelled split (the paper's Sec. V).

For every detection: its best rotated BEV IoU with a labelled object, its distance
from the sensor, the total epistemic and aleatoric variance of the six parameters
(TV, as in the paper) and the class entropy. Summaries bin them by IoU and distance,
and a recall check counts labelled cars within a range whose centre has a detection
within a radius.

Run: ``python -m detector.uncertainty_stats --data ROOT --split val --model NAME|CKPT``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

__all__ = ["collect", "summarise", "car_recall", "nearest_detections"]

IOU_BINS = (0.0, 0.1, 0.5, 0.7, 1.0001)
DIST_BINS = (0.0, 10.0, 20.0, 30.0, 40.0, 60.0)


def collect(det, ds, T: int = 15, mode: str | None = None, frames: int = 0) -> dict:
    """Per-detection arrays over (the first ``frames`` of) a dataset."""
    from detector.bev_iou import bev_iou
    from detector.train import frame_targets

    n = len(ds) if frames <= 0 else min(frames, len(ds))
    rec = {k: [] for k in ("iou", "dist", "tv_epi", "tv_ale", "entropy", "score", "label")}
    for i in range(n):
        frame = ds[i]
        d = det.detect_detections(frame.points, T=T, mode=mode)
        if len(d) == 0:
            continue
        gt, _ = frame_targets(frame)
        iou = bev_iou(d.boxes, gt).max(1) if len(gt) else np.zeros(len(d))
        rec["iou"].append(iou)
        rec["dist"].append(np.hypot(d.mean[:, 0], d.mean[:, 1]))
        rec["tv_epi"].append(np.trace(d.cov_epistemic, axis1=1, axis2=2))
        rec["tv_ale"].append(np.trace(d.cov_aleatoric, axis1=1, axis2=2))
        rec["entropy"].append(d.entropy)
        rec["score"].append(d.scores)
        rec["label"].append(d.labels)
    return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in rec.items()}


def _binned(x, y, bins) -> list[dict]:
    out = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        m = (x >= lo) & (x < hi)
        vals = y[m]
        out.append({"range": [lo, min(hi, 1.0) if bins is IOU_BINS else hi], "n": int(m.sum()),
                    "mean_std": float(np.mean(np.sqrt(vals))) if m.any() else None})
    return out


def summarise(rec: dict, min_score: float = 0.3) -> dict:
    """Mean sqrt(TV) of epistemic / aleatoric parts by IoU and by distance bins
    (detections with score >= min_score)."""
    m = rec["score"] >= min_score
    r = {k: v[m] for k, v in rec.items()}
    hit = r["iou"] >= 0.1
    return {"detections": int(m.sum()),
            "epistemic_by_iou": _binned(r["iou"], r["tv_epi"], IOU_BINS),
            "aleatoric_by_iou": _binned(r["iou"], r["tv_ale"], IOU_BINS),
            "epistemic_by_distance": _binned(r["dist"][hit], r["tv_epi"][hit], DIST_BINS),
            "aleatoric_by_distance": _binned(r["dist"][hit], r["tv_ale"][hit], DIST_BINS)}


def car_recall(det, ds, max_range: float = 40.0, radius: float = 2.0, T: int = 1,
               mode: str | None = "deterministic", min_score: float = 0.3) -> dict:
    """Labelled cars within ``max_range`` [m] whose centre has a car detection (score >=
    min_score) within ``radius`` [m]; plus the count of unmatched car detections."""
    from detector.train import frame_targets

    found = total = false_pos = 0
    for frame in ds:
        gt, lab = frame_targets(frame)
        cars = gt[(lab == 0) & (np.hypot(gt[:, 0], gt[:, 1]) <= max_range)]
        d = det.detect_detections(frame.points, T=T, mode=mode)
        keep = (d.labels == 0) & (d.scores >= min_score)
        centres = d.mean[keep, :2]
        if len(cars) and len(centres):
            dist = np.hypot(cars[:, None, 0] - centres[None, :, 0],
                            cars[:, None, 1] - centres[None, :, 1])
            found += int((dist.min(1) <= radius).sum())
            false_pos += int((dist.min(0) > radius).sum())
        else:
            false_pos += len(centres)
        total += len(cars)
    return {"cars": total, "found": found, "unmatched_car_detections": false_pos,
            "max_range": max_range, "radius": radius}


def nearest_detections(det, ds, min_score: float = 0.3) -> list[dict]:
    """For each labelled Car/Pedestrian/Cyclist: its range and the nearest detection
    (class, score, centre distance [m]) with score >= min_score."""
    from detector.model.anchors import CLASSES
    from detector.train import frame_targets

    rows = []
    for frame in ds:
        gt, lab = frame_targets(frame)
        d = det.detect_detections(frame.points, T=1, mode="deterministic")
        keep = d.scores >= min_score
        centres, labels, scores = d.mean[keep, :2], d.labels[keep], d.scores[keep]
        for box, c in zip(gt, lab):
            row = {"frame": frame.frame_id, "type": CLASSES[int(c)],
                   "range": float(np.hypot(box[0], box[1])), "nearest": None}
            if len(centres):
                dist = np.hypot(centres[:, 0] - box[0], centres[:, 1] - box[1])
                j = int(np.argmin(dist))
                row["nearest"] = {"type": CLASSES[int(labels[j])], "score": float(scores[j]),
                                  "distance": float(dist[j])}
            rows.append(row)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--model", default=None)
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--T", type=int, default=15)
    ap.add_argument("--mode", default=None)
    ap.add_argument("--frames", type=int, default=0)
    ap.add_argument("--recall", action="store_true", help="car recall check instead")
    ap.add_argument("--nearest", action="store_true",
                    help="nearest detection of every labelled object instead")
    args = ap.parse_args(argv)
    import torch

    from detector.api import load_detector
    from detector.dataset import KittiDataset

    torch.set_num_threads(1)
    det = load_detector(args.model, checkpoint=args.checkpoint, device="cpu")
    ds = KittiDataset(args.data, args.split)
    if args.recall:
        print(json.dumps(car_recall(det, ds), indent=1))
    elif args.nearest:
        print(json.dumps(nearest_detections(det, ds), indent=1))
    else:
        rec = collect(det, ds, args.T, args.mode, args.frames)
        print(json.dumps(summarise(rec), indent=1))


if __name__ == "__main__":
    main()

"""Confident false positives per frame on labelled real scans, and whether the labelled
pedestrians and cyclists are still found, for the first post-processing (most probable
class per RoI, class-agnostic NMS), the per-class one, the per-class one with the
minimum count of returns off the ground, and that with the mirror augmentation for
pedestrians (:mod:`detector.flip_tta`), side by side.

Run: python benchmarks/real_false_positives.py [--data ROOT] [--model NAME|CKPT] [--T 15]
Default data: the two KITTI frames of ``tests/data/kitti`` (every frame of
``ROOT/training`` is used). A confident false positive: score >= 0.5, in the camera's
view within 40 m, near no label, not in a DontCare region
(:mod:`detector.evaluation.false_positives`).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / "tests" /
                                          "data" / "kitti"))
    ap.add_argument("--model", default=None)
    ap.add_argument("--T", type=int, default=15)
    ap.add_argument("--min-score", type=float, default=None,
                    help="default: detector.api.DEPLOY_SCORE")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from detector import load_detector
    from detector.api import DEPLOY_SCORE
    from detector.evaluation.false_positives import confident_false_positives, found_labels
    from detector.kitti import read_calib, read_labels, read_velodyne

    if args.min_score is None:
        args.min_score = DEPLOY_SCORE
    root = Path(args.data) / "training"
    ids = sorted(p.stem for p in (root / "velodyne").glob("*.bin"))
    det = load_detector(args.model, device="cpu")
    base = dataclasses.replace(det.settings, flip_classes=())
    variants = {
        "first (argmax class, agnostic NMS)": dataclasses.replace(base, per_class=False,
                                                                  min_points=0),
        "per-class": dataclasses.replace(base, per_class=True, min_points=0),
        f"per-class, >= {base.min_points} points": dataclasses.replace(base, per_class=True),
        f"per-class, >= {base.min_points} points, pedestrians also mirrored":
            dataclasses.replace(base, per_class=True, flip_classes=(1,)),
        f"per-class, >= {base.min_points} points, pedestrians also mirrored (one pass)":
            dataclasses.replace(base, per_class=True, flip_classes=(1,),
                                flip_single_pass=True)}
    print(f"model {det.config.key}, {len(ids)} frames of {args.data}, T={args.T}, "
          f"score >= {args.min_score}")
    for name, st in variants.items():
        det.settings = st
        n_fp, rows = 0, []
        for fid in ids:
            calib = read_calib(root / "calib" / f"{fid}.txt")
            objs = read_labels(root / "label_2" / f"{fid}.txt")
            torch.manual_seed(0)
            d = det.detect_detections(read_velodyne(root / "velodyne" / f"{fid}.bin"), T=args.T)
            fp = confident_false_positives(d.boxes, d.scores, objs, calib, args.min_score)
            n_fp += int(fp.sum())
            for r in found_labels(d.boxes, d.scores, d.label_names, objs, calib, 0.05):
                if r["type"] in ("Pedestrian", "Cyclist"):
                    rows.append((fid, r))
        print(f"\n{name}: {n_fp / max(len(ids), 1):.2f} confident false positives per frame "
              f"({n_fp} in {len(ids)} frames)")
        for fid, r in rows:
            sc = "-" if r["score"] is None else f"{r['score']:.2f}"
            print(f"  {fid} {r['type']:<10} at {r['range_m']:.1f} m: best IoU "
                  f"{r['best_iou']:.2f} (score {sc}, any score >= 0.05)")
    det.settings = base


if __name__ == "__main__":
    main()

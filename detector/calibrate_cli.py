"""``uncertain-objects calibrate``: fit a :class:`uncertain_objects.Calibrator` on a
held-out split.

Runs the detector (its configuration's default MC scheme) over ``--split``, matches
detections to labelled objects by the project's rule
(:func:`uncertain_objects.match_boxes`: greedily by score, nearest same-class centre
within 2 m for cars, 1 m for pedestrians and cyclists), fits both calibration steps on
the matched pairs and writes the calibrator's versioned JSON with an extra
``provenance`` entry (data, split, model, frames, T; readers of the format ignore it,
the report uses it to warn when a calibration is measured on its own data).

Refuses (exit code 2) when the split is the one the checkpoint records as its
training data, and when the matched detections are too few for the highest level.
Write the file next to the weights (:func:`detector.calibration_io.calibration_path_for`)
for the detector and the report to find it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from detector.flip_cli import add_flip_arguments, apply_flip_arguments, flip_record
from uncertain_objects.cli import Command, CommandError
from uncertain_objects.cli_errors import atomic_write_text, input_dir, int_at_least, output_file

__all__ = ["COMMAND", "collect_matches", "training_data_of", "check_not_training_split"]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, type=input_dir, help="KITTI-layout root")
    p.add_argument("--split", default="val", help="image set (default val); never the "
                   "detector's training data")
    p.add_argument("--model", default=None,
                   help="configuration name (bundled weights) or checkpoint path; default "
                        "the bundled l1_dropout")
    p.add_argument("--out", required=True, type=output_file,
                   help="calibration JSON file to write")
    p.add_argument("--T", type=int_at_least(1), default=15, help="MC passes")
    p.add_argument("--frames", type=int_at_least(0), default=0,
                   help="first N frames only (0 = all)")
    p.add_argument("--min-samples", type=int_at_least(1), default=50,
                   help="smallest class given its own fit (others use the pooled fit)")
    p.add_argument("--distance-bins", default="20,40",
                   help="inner edges [m] of the distance bins that get their own conformal "
                        "level (default 20,40; 'none' for one level per class)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="torch device; auto takes cuda when torch sees one")
    add_flip_arguments(p)
    p.add_argument("--threads", type=int_at_least(0), default=0,
                   help="torch CPU threads (0 = torch's default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the MC dropout passes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def training_data_of(checkpoint: dict) -> tuple[str, str] | None:
    """``(data root, split)`` a checkpoint records as its training data, or None.

    Read from ``checkpoint["training_data"] = {"data": ROOT, "split": NAME}`` when
    present, else from the training state that ``uncertain-objects train`` stores in
    its ``last.pt`` (``train.state.settings.data``; training always uses the split
    ``train``).
    """
    td = checkpoint.get("training_data")
    if isinstance(td, dict) and td.get("data"):
        return str(td["data"]), str(td.get("split", "train"))
    try:
        root = checkpoint["train"]["state"]["settings"]["data"]
    except (KeyError, TypeError):
        return None
    return (str(root), "train") if root else None


def check_not_training_split(checkpoint: dict, data, split: str) -> bool:
    """Raise CommandError when (data, split) is the checkpoint's training data; return
    whether the checkpoint recorded its training data at all."""
    rec = training_data_of(checkpoint)
    if rec is None:
        return False
    root, tsplit = rec
    if Path(root).resolve() == Path(data).resolve() and tsplit == split:
        raise CommandError(f"--split {split} of {data} is the data this detector was trained "
                           f"on (recorded in its checkpoint); calibrate on held-out data, "
                           f"e.g. --split val")
    return True


def collect_matches(det, ds, T: int = 15, frames: int = 0, progress: bool = True,
                    seed: int = 0) -> dict:
    """Detect every frame and match detections to labelled objects.

    Parameters
    ----------
    det : anything with ``detect(points, T=..)`` -> UncertainBoxes (and optionally a
        ``spec`` whose grid range limits the labelled objects counted).
    ds : KittiDataset with labels.

    Returns
    -------
    dict with ``boxes`` (UncertainBoxes of the matched detections), ``corners``
    (K, 4, 2) true footprints, ``counts`` per class (``gt``, ``det``, ``matched``) and
    ``frames``.
    """
    import torch
    from tqdm import tqdm

    from detector.bev_iou import bev_corners
    from detector.report.cache import CLASSES, frame_truth
    from uncertain_objects import UncertainBoxes, match_boxes

    n = len(ds) if frames <= 0 else min(frames, len(ds))
    spec = getattr(det, "spec", None)
    matched, corners = [], []
    counts = {c: {"gt": 0, "det": 0, "matched": 0} for c in CLASSES}
    for i in tqdm(range(n), desc="calibrate", unit="frame", disable=not progress):
        frame = ds[i]
        torch.manual_seed(seed + i)
        boxes = det.detect(frame.points, T=T)
        gt, labels, _ = frame_truth(frame, spec)
        gc = bev_corners(gt) if len(gt) else np.zeros((0, 4, 2))
        res = match_boxes(boxes, gc, labels)
        for lab in labels:
            counts[lab]["gt"] += 1
        for lab in boxes.labels:
            counts[lab]["det"] += 1
        for d in res.pairs[:, 0]:
            counts[boxes.labels[d]]["matched"] += 1
        if len(res.pairs):
            matched.append(boxes[res.pairs[:, 0]])
            corners.append(gc[res.pairs[:, 1]])
    if matched:
        allb = UncertainBoxes(np.concatenate([b.mean for b in matched]),
                              cov=np.concatenate([b.cov for b in matched]),
                              labels=[s for b in matched for s in b.labels],
                              scores=np.concatenate([b.scores for b in matched]))
        allc = np.concatenate(corners)
    else:
        allb, allc = UncertainBoxes(np.zeros((0, 6))), np.zeros((0, 4, 2))
    return {"boxes": allb, "corners": allc, "counts": counts, "frames": n}


def parse_bins(text: str) -> tuple[float, ...]:
    """``'20,40'`` -> (20.0, 40.0); ``'none'`` or ``''`` -> (); CommandError otherwise."""
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise CommandError(f"--distance-bins must be comma-separated metres or 'none', "
                           f"got {text!r}") from None


def fit_and_summarise(data: dict, min_samples: int = 50, distance_bins=()):
    """Fit a Calibrator on :func:`collect_matches` output; CommandError when n is too
    small or the bins are bad. Returns ``(calibrator, summary dict)``."""
    from uncertain_objects import Calibrator
    from uncertain_objects.calibration import DEFAULT_P_LEVELS, min_calibration_size

    k = len(data["boxes"])
    need = min_calibration_size(max(DEFAULT_P_LEVELS))
    per_class = ", ".join(f"{c} {v['matched']}" for c, v in data["counts"].items())
    if k < need:
        raise CommandError(f"only n={k} matched detections ({per_class}) in "
                           f"{data['frames']} frames: calibration for p={max(DEFAULT_P_LEVELS)} "
                           f"needs n >= {need}; use more frames (--frames) or a larger split")
    try:
        cal = Calibrator.fit(data["boxes"], data["corners"], min_samples=min_samples,
                             distance_bins=distance_bins)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    summary = cal.summary()
    rates = {}
    for c, v in data["counts"].items():
        rates[c] = {**v, "miss_rate": 1 - v["matched"] / v["gt"] if v["gt"] else None,
                    "false_positive_rate": 1 - v["matched"] / v["det"] if v["det"] else None}
    summary["rates"] = rates
    return cal, summary


def _levels_text(levels: dict) -> str:
    return ", ".join(f"{p}->{'-' if q is None else f'{q:.4g}'}" for p, q in levels.items())


def _print_summary(summary: dict, out: Path) -> None:
    print(f"calibrate: {summary['pooled']['n']} matched detections -> {out}")
    for name, e in [("pooled", summary["pooled"]), *summary["classes"].items()]:
        sc = ", ".join(f"{g} {v:.3g}" for g, v in e["scales"].items())
        print(f"  {name:<10} n={e['n']:<5} ({e['source']}) scales: {sc}; "
              f"levels: {_levels_text(e['levels'])}")
        for rng, lev in e.get("distance_levels", {}).items():
            txt = lev if isinstance(lev, str) else _levels_text(lev)
            print(f"  {'':<10} {rng:<12} {txt}")
    for c, r in summary["rates"].items():
        mr = "-" if r["miss_rate"] is None else f"{100 * r['miss_rate']:.1f} %"
        fr = "-" if r["false_positive_rate"] is None else f"{100 * r['false_positive_rate']:.1f} %"
        print(f"  {c:<10} labelled {r['gt']}, detected {r['det']}, matched {r['matched']}; "
              f"missed {mr}, no object {fr}")


def _run(args: argparse.Namespace) -> int:
    import logging

    import torch

    from detector.api import load_detector
    from detector.checkpoint import read_checkpoint
    from detector.dataset import KittiDataset
    from detector.frame_checks import check_frames
    from detector.report.cli import weights_path

    if args.threads:
        torch.set_num_threads(args.threads)
    model = args.model or "l1_dropout"
    wpath = weights_path(model)
    bins = parse_bins(args.distance_bins)
    check_frames(KittiDataset(args.data, args.split), args.frames, labels=True)
    det = load_detector(model, device=args.device)
    apply_flip_arguments(det, args)
    recorded = check_not_training_split(read_checkpoint(wpath), args.data, args.split)
    if not recorded and args.split == "train":
        logging.getLogger(__name__).warning(
            "the checkpoint does not record its training data; make sure split 'train' "
            "of %s is not what it was trained on", args.data)
    ds = KittiDataset(args.data, args.split)
    data = collect_matches(det, ds, T=args.T, frames=args.frames,
                           progress=not args.no_progress, seed=args.seed)
    cal, summary = fit_and_summarise(data, args.min_samples, bins)
    doc = json.loads(cal.to_json())
    doc["provenance"] = {"data": str(Path(args.data).resolve()), "split": args.split,
                         "model": str(model), "weights": str(wpath), "frames": data["frames"],
                         "T": int(args.T), "counts": data["counts"], **flip_record(det)}
    out = Path(args.out)
    atomic_write_text(out, json.dumps(doc))
    _print_summary(summary, out)
    return 0


COMMAND = Command(name="calibrate", help="fit variance scales and conformal levels on a "
                  "held-out split; write the calibration JSON", add_arguments=_add_arguments,
                  run=_run, extra="detector",
                  examples=("uncertain-objects calibrate --data data/synth_val --split val "
                            "--model l1_dropout --out calib.json",
                            "uncertain-objects calibrate --data KITTI --split val --model "
                            "runs/l1_dropout/best.pt --distance-bins none --out calib.json"))

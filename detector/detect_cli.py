"""``uncertain-objects detect``: KITTI-format predictions plus uncertainty sidecars.

For each frame of ``--split`` writes ``OUT/ID.txt`` (KITTI label format, the score in
the 16th field) and ``OUT/ID.json`` (see :mod:`detector.predictions`).
"""

from __future__ import annotations

import argparse

from detector.flip_cli import add_flip_arguments, apply_flip_arguments
from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import (
    input_dir,
    int_at_least,
    output_dir,
    staged_dir,
)

__all__ = ["COMMAND"]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, type=input_dir, help="KITTI-layout root")
    p.add_argument("--split", default="val", help="image set (default val)")
    p.add_argument("--model", default=None,
                   help="configuration name (bundled weights) or checkpoint path; "
                        "default the bundled l1_dropout")
    p.add_argument("--checkpoint", default=None, help="with a configuration name: weights")
    p.add_argument("--out", required=True, type=output_dir,
                   help="prediction folder (ID.txt and ID.json per frame; written when "
                   "every frame is done)")
    p.add_argument("--T", type=int_at_least(1), default=15, help="MC passes")
    p.add_argument("--mode", default=None,
                   choices=("deterministic", "full_passes", "batched_head", "anchorwise"),
                   help="MC scheme (default: the configuration's own)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="torch device; auto takes cuda when torch sees one")
    p.add_argument("--threads", type=int_at_least(0), default=0,
                   help="torch CPU threads (0 = torch's default)")
    add_flip_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch
    from tqdm import tqdm

    from detector.api import load_detector
    from detector.dataset import KittiDataset
    from detector.frame_checks import check_frames
    from detector.kitti import write_labels
    from detector.predictions import detections_to_objects, sidecar_dict, write_sidecar

    if args.threads:
        torch.set_num_threads(args.threads)
    ds = KittiDataset(args.data, args.split)
    check_frames(ds)  # every frame's files, before the detector runs on any
    det = load_detector(args.model, checkpoint=args.checkpoint, device=args.device)
    apply_flip_arguments(det, args)
    mode = args.mode or det.config.default_mode.value
    out = Path(args.out)
    n_obj = 0
    with staged_dir(out) as stage:  # a failed run leaves no partial prediction folder
        for frame in tqdm(ds, total=len(ds), disable=args.no_progress, desc="detect",
                          unit="frame"):
            d = det.detect_detections(frame.points, T=args.T, mode=mode)
            write_labels(stage / f"{frame.frame_id}.txt",
                         detections_to_objects(d, frame.calib, det.spec.ground_z))
            write_sidecar(stage / f"{frame.frame_id}.json",
                          sidecar_dict(d, frame.frame_id, det.config.key, mode, args.T))
            n_obj += len(d)
    print(f"detect: {len(ds)} frames, {n_obj} objects -> {out}")
    return 0


COMMAND = Command(name="detect", help="run a detector on a KITTI split; KITTI predictions "
                  "and uncertainty sidecars", add_arguments=_add_arguments, run=_run,
                  extra="detector",
                  examples=("uncertain-objects detect --data data/synth_test --split test "
                            "--out preds/",
                            "uncertain-objects detect --data KITTI --split val --model "
                            "baseline --T 1 --device cuda --out preds_baseline/"))

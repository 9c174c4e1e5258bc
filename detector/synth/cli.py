"""``uncertain-objects synth``: write a synthetic KITTI-format lidar dataset."""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import int_at_least, output_dir


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=output_dir,
                   help="dataset root to write (training/{velodyne,label_2,calib}, ImageSets)")
    p.add_argument("--frames", type=int_at_least(1), required=True, help="number of frames")
    p.add_argument("--seed", type=int, default=0, help="base seed (frame i uses (seed, i))")
    p.add_argument("--profile", choices=("urban", "highway", "mixed"), default="urban",
                   help="scene profile; mixed draws 60%% urban, 40%% highway frames")
    p.add_argument("--clutter", choices=("first", "dense"), default="first",
                   help="clutter style: first (the bundled datasets') or dense (more and "
                        "brighter background, nearer real scans)")
    p.add_argument("--fast", action="store_true",
                   help="coarser sensor (32 beams, 0.35 deg) instead of the HDL-64E default")
    p.add_argument("--workers", type=int_at_least(1), default=1, help="parallel processes")
    p.add_argument("--split", type=float, nargs=3, default=(0.7, 0.15, 0.15),
                   metavar=("TRAIN", "VAL", "TEST"), help="ImageSets shares")
    p.add_argument("--resume", action="store_true", help="skip frames already written")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run(args: argparse.Namespace) -> int:
    from detector.synth.writer import generate_dataset

    root = generate_dataset(args.out, frames=args.frames, seed=args.seed,
                            profile=args.profile, fast=args.fast,
                            split_fractions=tuple(args.split),
                            progress=not args.no_progress, workers=args.workers,
                            resume=args.resume, clutter=args.clutter)
    print(f"wrote {args.frames} frames to {root}")
    return 0


COMMAND = Command(name="synth", help="generate a synthetic KITTI-format lidar dataset",
                  add_arguments=_add_arguments, run=_run, extra="detector",
                  examples=("uncertain-objects synth --out data/synth_train --frames 3000 "
                            "--seed 1 --profile mixed",
                            "uncertain-objects synth --out data/synth_test --frames 300 "
                            "--seed 11 --profile mixed --split 0 0 1",
                            "uncertain-objects synth --out data/tiny --frames 4 --fast",
                            "uncertain-objects synth --out data/dense --frames 300 --seed 21 "
                            "--profile mixed --clutter dense"),
                  on_interrupt="rerun with --resume to keep the frames already written")

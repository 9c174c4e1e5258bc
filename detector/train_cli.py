"""``uncertain-objects train``: train one detector configuration on a KITTI-layout root."""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import (
    float_in,
    input_dir,
    input_file,
    int_at_least,
    output_dir,
)

__all__ = ["COMMAND"]

_KEYS = ("baseline", "dropout_head", "conv_dropout", "dropout_fully", "anch_dropout",
         "aleatoric_l1", "aleatoric_l2", "l1_dropout", "aleatoric_cls", "aleatoric_cls_rpn")


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, type=input_dir,
                   help="KITTI-layout root (ImageSets/train, val)")
    p.add_argument("--config", required=True, choices=_KEYS, help="detector configuration")
    p.add_argument("--out", required=True, type=output_dir,
                   help="run folder (checkpoints, log.json, curves)")
    p.add_argument("--init", default=None, type=input_file,
                   help="checkpoint to fine-tune from (the baseline)")
    p.add_argument("--epochs", type=int_at_least(1), default=20,
                   help="passes over the train split")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--batch-size", type=int_at_least(1), default=2, help="frames per step")
    p.add_argument("--lr", type=float_in(0.0, 1.0, lo_open=True), default=5e-4,
                   help="initial learning rate")
    p.add_argument("--lr-min", type=float_in(0.0, 1.0), default=1e-6,
                   help="final learning rate of the cosine schedule")
    p.add_argument("--crop", type=int_at_least(0), default=192,
                   help="training crop [cells], 0 = none")
    p.add_argument("--val-every", type=int_at_least(1), default=500,
                   help="steps between validations")
    p.add_argument("--val-frames", type=int_at_least(0), default=300,
                   help="val frames used (0 = all)")
    p.add_argument("--patience", type=int_at_least(1), default=6,
                   help="validations without gain before stopping")
    p.add_argument("--checkpoint-every", type=float_in(0.0, 1e9, lo_open=True), default=180.0,
                   help="seconds between checkpoints to OUT/last.pt")
    p.add_argument("--max-minutes", type=float_in(0.0, 1e9), default=0.0,
                   help="stop after this many minutes (0 = never)")
    p.add_argument("--seed", type=int, default=0, help="seed of the data order and dropout")
    p.add_argument("--threads", type=int_at_least(1), default=1, help="torch CPU threads")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="torch device; auto takes cuda when torch sees one")
    p.add_argument("--recipe", choices=("small_objects", "small_objects_nested", "first"),
                   default="small_objects",
                   help="training recipe: small_objects (default), small_objects_nested "
                        "(nested RoIs labelled, crops on clutter) or first (the first "
                        "bundled weights')")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run(args: argparse.Namespace) -> int:
    from detector.train import TrainSettings, train

    st = TrainSettings(data=str(args.data), out=str(args.out), config=args.config,
                       epochs=args.epochs,
                       batch_size=args.batch_size, lr=args.lr, lr_min=args.lr_min,
                       crop=args.crop, val_every=args.val_every, val_frames=args.val_frames,
                       patience=args.patience, checkpoint_every=args.checkpoint_every,
                       max_minutes=args.max_minutes,
                       init=None if args.init is None else str(args.init), seed=args.seed,
                       device=args.device, threads=args.threads,
                       progress=not args.no_progress, recipe=args.recipe)
    summary = train(st, resume=args.resume)
    print(f"train {args.config}: {summary['step']} steps, best val mAP "
          f"{summary['best_mAP']:.1f}, {summary['stopped']}; checkpoints in {args.out}")
    return 0


COMMAND = Command(name="train", help="train a detector configuration (checkpoints, resume)",
                  add_arguments=_add_arguments, run=_run, extra="detector",
                  examples=("uncertain-objects train --data data/synth_train --config "
                            "baseline --out runs/baseline --epochs 8",
                            "uncertain-objects train --data data/synth_train --config "
                            "l1_dropout --out runs/l1_dropout --init runs/baseline/best.pt "
                            "--epochs 2",
                            "uncertain-objects train ... --out runs/baseline --resume"),
                  on_interrupt="rerun with --resume to continue from OUT/last.pt (the last "
                               "checkpoint)")

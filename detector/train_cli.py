"""``uncertain-objects train``: train one detector configuration on a KITTI-layout root."""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command

__all__ = ["COMMAND"]

_KEYS = ("baseline", "dropout_head", "conv_dropout", "dropout_fully", "anch_dropout",
         "aleatoric_l1", "aleatoric_l2", "l1_dropout", "aleatoric_cls", "aleatoric_cls_rpn")


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="KITTI-layout root (ImageSets/train, val)")
    p.add_argument("--config", required=True, choices=_KEYS, help="detector configuration")
    p.add_argument("--out", required=True, help="run folder (checkpoints, log.json, curves)")
    p.add_argument("--init", default=None, help="checkpoint to fine-tune from (the baseline)")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--batch-size", type=int, default=2)
    p.add_argument("--lr", type=float, default=5e-4, help="initial learning rate")
    p.add_argument("--lr-min", type=float, default=1e-6, help="final learning rate")
    p.add_argument("--crop", type=int, default=192, help="training crop [cells], 0 = none")
    p.add_argument("--val-every", type=int, default=500, help="steps between validations")
    p.add_argument("--val-frames", type=int, default=100, help="val frames used (0 = all)")
    p.add_argument("--patience", type=int, default=6, help="validations without gain")
    p.add_argument("--checkpoint-every", type=float, default=180.0, help="seconds")
    p.add_argument("--max-minutes", type=float, default=0.0, help="stop after (0 = never)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    p.add_argument("--no-progress", action="store_true")


def _run(args: argparse.Namespace) -> int:
    from detector.train import TrainSettings, train

    st = TrainSettings(data=args.data, out=args.out, config=args.config, epochs=args.epochs,
                       batch_size=args.batch_size, lr=args.lr, lr_min=args.lr_min,
                       crop=args.crop, val_every=args.val_every, val_frames=args.val_frames,
                       patience=args.patience, checkpoint_every=args.checkpoint_every,
                       max_minutes=args.max_minutes, init=args.init, seed=args.seed,
                       device=args.device, threads=args.threads,
                       progress=not args.no_progress)
    summary = train(st, resume=args.resume)
    print(f"train {args.config}: {summary['step']} steps, best val mAP "
          f"{summary['best_mAP']:.1f}, {summary['stopped']}; checkpoints in {args.out}")
    return 0


COMMAND = Command(name="train", help="train a detector configuration (checkpoints, resume)",
                  add_arguments=_add_arguments, run=_run, extra="detector")

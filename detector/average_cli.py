"""``uncertain-objects average-weights``: the mean of the weights of one run's checkpoints.

Writes a checkpoint whose weights are the mean of the given ones
(:func:`detector.checkpoint.average_checkpoints`), e.g. a run's ``best.pt`` and
``last.pt``; run ``evaluate-ap`` on the validation split to choose between it and them.
"""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command, CommandError
from uncertain_objects.cli_errors import input_file, output_file

__all__ = ["COMMAND"]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoints", nargs="+", type=input_file,
                   help="two or more checkpoints of one run (same configuration and data)")
    p.add_argument("--out", required=True, type=output_file, help="checkpoint file to write")


def _run(args: argparse.Namespace) -> int:
    from detector.checkpoint import average_checkpoints

    if args.out.resolve() in {p.resolve() for p in args.checkpoints}:
        raise CommandError(f"--out {args.out} is one of the checkpoints to average: "
                           f"write the mean to a new file")
    try:
        out = average_checkpoints(args.checkpoints, args.out)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    print(f"wrote {out}: the mean of {len(args.checkpoints)} checkpoints")
    return 0


COMMAND = Command(name="average-weights", help="write the mean of the weights of one run's "
                  "checkpoints (e.g. best.pt and last.pt)", add_arguments=_add_arguments,
                  run=_run, extra="detector",
                  examples=("uncertain-objects average-weights runs/l1_dropout/best.pt "
                            "runs/l1_dropout/last.pt --out runs/l1_dropout/mean.pt",))

"""``uncertain-objects evaluate-ap``: KITTI BEV average precision of a prediction folder.

Prints a table of AP11 and AP40 [%] per class and difficulty and, with ``--json``,
writes ``{"Car": {"easy": {"ap11": .., "ap40": ..}, "moderate": {..}, "hard": {..}},
"Pedestrian": {..}, "Cyclist": {..}}``. Several ``--data`` folders with as many
``--pred`` folders are evaluated as one set (their frames pooled); ``--bootstrap N``
adds 95 % frame-bootstrap intervals (:mod:`detector.evaluation.ap_bootstrap`), printed
for moderate AP40 and written under ``"bootstrap"``.
"""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import (
    CommandError,
    atomic_write_text,
    input_dir,
    int_at_least,
    output_file,
)


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=input_dir, metavar="DIR", nargs="+",
                        help="KITTI root with ImageSets/ and training/{label_2,calib}/ "
                             "(several: their frames are pooled, one --pred each)")
    parser.add_argument("--pred", required=True, type=input_dir, metavar="PRED_DIR",
                        nargs="+",
                        help="folder of ID.txt predictions (label format, 16th field score); "
                             "a missing file counts as no detections")
    parser.add_argument("--split", default="val", help="image set to evaluate (default: val)")
    parser.add_argument("--classes", nargs="+", default=["Car", "Pedestrian", "Cyclist"],
                        help="classes to evaluate (default: Car Pedestrian Cyclist)")
    parser.add_argument("--json", type=output_file, metavar="OUT",
                        help="write the result as JSON to this file")
    parser.add_argument("--bootstrap", type=int_at_least(1), default=None, metavar="N",
                        help="95 %% intervals from N redraws of the frames with replacement")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap redraws")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar for the bootstrap")


def _run(args: argparse.Namespace) -> int:
    import json

    from detector.evaluation.ap_bootstrap import bootstrap_ap
    from detector.evaluation.kitti_ap import evaluate, format_table, read_folder

    if len(args.data) != len(args.pred):
        raise CommandError(f"--data and --pred must name as many folders each, got "
                           f"{len(args.data)} and {len(args.pred)}")
    classes = tuple(args.classes)
    gt, dt, calibs = [], [], []
    for root, pred in zip(args.data, args.pred):
        g, d, c = read_folder(root, pred, split=args.split, classes=classes)
        gt += g
        dt += d
        calibs += c
    result = evaluate(gt, dt, calibs, classes)
    print(format_table(result))
    if args.bootstrap:
        boot = bootstrap_ap(gt, dt, calibs, args.bootstrap, seed=args.seed, classes=classes,
                            progress=not args.no_progress)
        print(f"moderate AP40, 95 % interval over {args.bootstrap} frame redraws "
              f"({boot['frames']} frames):")
        for c in classes:
            lo, hi = boot[c]["moderate"]["ap40"]
            print(f"  {c:<12} {result[c]['moderate']['ap40']:6.2f}  [{lo:6.2f}, {hi:6.2f}]")
        result = {**result, "bootstrap": boot}
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


COMMAND = Command(
    name="evaluate-ap",
    help="KITTI bird's-eye-view AP (11- and 40-point) of a folder of predictions",
    add_arguments=_add_arguments,
    run=_run,
    examples=("uncertain-objects evaluate-ap --data data/synth_test --pred preds/ --split test",
              "uncertain-objects evaluate-ap --data KITTI --pred preds/ --split val "
              "--classes Car --json ap.json",
              "uncertain-objects evaluate-ap --data data/synth_test data/synth_test3 --pred "
              "preds/ preds3/ --split test --bootstrap 200"),
)

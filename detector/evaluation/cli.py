"""``uncertain-objects evaluate-ap``: KITTI BEV average precision of a prediction folder.

Prints a table of AP11 and AP40 [%] per class and difficulty and, with ``--json``,
writes ``{"Car": {"easy": {"ap11": .., "ap40": ..}, "moderate": {..}, "hard": {..}},
"Pedestrian": {..}, "Cyclist": {..}}``.
"""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command
from uncertain_objects.cli_errors import atomic_write_text, input_dir, output_file


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=input_dir, metavar="DIR",
                        help="KITTI root with ImageSets/ and training/{label_2,calib}/")
    parser.add_argument("--pred", required=True, type=input_dir, metavar="PRED_DIR",
                        help="folder of ID.txt predictions (label format, 16th field score); "
                             "a missing file counts as no detections")
    parser.add_argument("--split", default="val", help="image set to evaluate (default: val)")
    parser.add_argument("--classes", nargs="+", default=["Car", "Pedestrian", "Cyclist"],
                        help="classes to evaluate (default: Car Pedestrian Cyclist)")
    parser.add_argument("--json", type=output_file, metavar="OUT",
                        help="write the result as JSON to this file")


def _run(args: argparse.Namespace) -> int:
    import json

    from detector.evaluation.kitti_ap import evaluate_folder, format_table

    result = evaluate_folder(args.data, args.pred, split=args.split,
                             classes=tuple(args.classes))
    print(format_table(result))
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
              "--classes Car --json ap.json"),
)

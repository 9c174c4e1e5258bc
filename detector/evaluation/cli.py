"""``uncertain-objects evaluate-ap``: KITTI BEV average precision of a prediction folder.

Prints a table of AP11 and AP40 [%] per class and difficulty and, with ``--json``,
writes ``{"Car": {"easy": {"ap11": .., "ap40": ..}, "moderate": {..}, "hard": {..}},
"Pedestrian": {..}, "Cyclist": {..}}``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uncertain_objects.cli import Command


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=Path, metavar="DIR",
                        help="KITTI root with ImageSets/ and training/{label_2,calib}/")
    parser.add_argument("--pred", required=True, type=Path, metavar="PRED_DIR",
                        help="folder of ID.txt predictions (label format, 16th field score); "
                             "a missing file counts as no detections")
    parser.add_argument("--split", default="val", help="image set to evaluate (default: val)")
    parser.add_argument("--classes", nargs="+", default=["Car", "Pedestrian", "Cyclist"],
                        help="classes to evaluate (default: Car Pedestrian Cyclist)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the result as JSON")


def _run(args: argparse.Namespace) -> int:
    import json

    from detector.evaluation.kitti_ap import evaluate_folder, format_table

    result = evaluate_folder(args.data, args.pred, split=args.split,
                             classes=tuple(args.classes))
    print(format_table(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


COMMAND = Command(
    name="evaluate-ap",
    help="KITTI bird's-eye-view AP (11- and 40-point) of a folder of predictions",
    add_arguments=_add_arguments,
    run=_run,
)

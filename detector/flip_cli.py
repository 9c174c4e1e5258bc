"""The mirror augmentation's command-line options, shared by ``detect``, ``calibrate`` and
``evaluate`` (:mod:`detector.flip_tta`)."""

from __future__ import annotations

import argparse
from dataclasses import replace

from uncertain_objects.cli_errors import CommandError

__all__ = ["add_flip_arguments", "apply_flip_arguments", "expected_flip", "flip_record",
           "requested_flip"]


def add_flip_arguments(p: argparse.ArgumentParser) -> None:
    """``--flip-tta CLASSES|none`` and ``--flip-single-pass``."""
    p.add_argument("--flip-tta", default=None, metavar="CLASSES",
                   help="comma-separated classes (e.g. Pedestrian) also detected in the "
                        "grid map mirrored across the sensor's x axis, scores averaged "
                        "over both looks; 'none' for no mirrored look (default: what the "
                        "weights are deployed with: Pedestrian for the bundled l1_dropout, "
                        "none for the others and for checkpoint files)")
    p.add_argument("--flip-single-pass", action="store_true",
                   help="with --flip-tta, the mirrored look as one pass without dropout "
                        "(one more network pass per frame instead of T)")


def requested_flip(args: argparse.Namespace) -> dict | None:
    """The augmentation the options ask for, in :func:`flip_record`'s form, or None
    without ``--flip-tta`` (the detector's own); unknown class names are a
    :class:`CommandError` naming the choices."""
    from detector.model.anchors import CLASSES

    if args.flip_tta is None:
        if args.flip_single_pass:
            raise CommandError("--flip-single-pass needs --flip-tta CLASSES")
        return None
    text = args.flip_tta.strip()
    names = [] if text.lower() == "none" else [c.strip() for c in text.split(",") if c.strip()]
    if not names and text.lower() != "none":
        raise CommandError(f"--flip-tta: give classes ({', '.join(CLASSES)}) or none")
    if not names and args.flip_single_pass:
        raise CommandError("--flip-single-pass needs --flip-tta CLASSES, not none")
    unknown = [c for c in names if c not in CLASSES]
    if unknown:
        raise CommandError(f"--flip-tta: unknown classes {unknown}; choose from "
                           f"{', '.join(CLASSES)}")
    return {"flip_classes": names, "flip_single_pass": bool(args.flip_single_pass)}


def expected_flip(args: argparse.Namespace, model=None, checkpoint=None) -> dict:
    """The augmentation a detector loaded for ``model`` (and ``checkpoint``) runs with
    once the options are applied: :func:`requested_flip`, else the weights' deployed one
    (:func:`detector.api.deployed_flip`)."""
    from detector.api import deployed_flip

    want = requested_flip(args)
    if want is not None:
        return want
    return {"flip_classes": list(deployed_flip(model, checkpoint)), "flip_single_pass": False}


def apply_flip_arguments(det, args: argparse.Namespace) -> None:
    """Set the detector's ``settings.flip_classes`` and ``flip_single_pass`` from the
    options (:func:`requested_flip`); without ``--flip-tta`` they stay as they are."""
    from detector.model.anchors import CLASSES

    want = requested_flip(args)
    if want is not None:
        det.settings = replace(det.settings, flip_single_pass=want["flip_single_pass"],
                               flip_classes=tuple(CLASSES.index(c)
                                                  for c in want["flip_classes"]))


def flip_record(det) -> dict:
    """The augmentation a detector runs with, for provenance records."""
    from detector.model.anchors import CLASSES

    st = getattr(det, "settings", None)
    if st is None:  # a stand-in detector without inference settings
        return {"flip_classes": [], "flip_single_pass": False}
    return {"flip_classes": [CLASSES[c] for c in st.flip_classes],
            "flip_single_pass": bool(st.flip_single_pass) if st.flip_classes else False}

"""The mirror augmentation's command-line options, shared by ``detect``, ``calibrate`` and
``evaluate`` (:mod:`detector.flip_tta`)."""

from __future__ import annotations

import argparse
from dataclasses import replace

from uncertain_objects.cli_errors import CommandError

__all__ = ["add_flip_arguments", "apply_flip_arguments", "flip_record", "requested_flip"]


def add_flip_arguments(p: argparse.ArgumentParser) -> None:
    """``--flip-tta CLASSES`` and ``--flip-single-pass``."""
    p.add_argument("--flip-tta", default="", metavar="CLASSES",
                   help="comma-separated classes (e.g. Pedestrian) also detected in the "
                        "grid map mirrored across the sensor's x axis, scores averaged "
                        "over both looks (default: none)")
    p.add_argument("--flip-single-pass", action="store_true",
                   help="with --flip-tta, the mirrored look as one pass without dropout "
                        "(one more network pass per frame instead of T)")


def requested_flip(args: argparse.Namespace) -> dict:
    """The augmentation the options ask for, in :func:`flip_record`'s form; unknown class
    names are a :class:`CommandError` naming the choices."""
    from detector.model.anchors import CLASSES

    names = [c.strip() for c in (args.flip_tta or "").split(",") if c.strip()]
    if not names and args.flip_single_pass:
        raise CommandError("--flip-single-pass needs --flip-tta CLASSES")
    unknown = [c for c in names if c not in CLASSES]
    if unknown:
        raise CommandError(f"--flip-tta: unknown classes {unknown}; choose from "
                           f"{', '.join(CLASSES)}")
    return {"flip_classes": names, "flip_single_pass": bool(args.flip_single_pass)}


def apply_flip_arguments(det, args: argparse.Namespace) -> None:
    """Set the detector's ``settings.flip_classes`` and ``flip_single_pass`` from the
    options (:func:`requested_flip`); without ``--flip-tta`` they stay as they are."""
    from detector.model.anchors import CLASSES

    want = requested_flip(args)
    if want["flip_classes"]:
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

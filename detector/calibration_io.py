"""Calibration files next to detector weights.

A calibration fitted for a checkpoint ``DIR/NAME.pt`` lives beside it as
``DIR/NAME.calib.json`` (the versioned JSON of
:meth:`uncertain_objects.Calibrator.save`). ``uncertain-objects calibrate --out`` writes
any path; copy or write the file to :func:`calibration_path_for` of the weights so that
the detector finds it. This module imports neither torch nor the model.

Examples
--------
>>> calibration_path_for("weights/l1_dropout.pt").name
'l1_dropout.calib.json'
"""

from __future__ import annotations

from pathlib import Path

from uncertain_objects import Calibrator

__all__ = ["CALIBRATION_SUFFIX", "calibration_path_for", "load_calibration_for",
           "save_calibration_for"]

CALIBRATION_SUFFIX = ".calib.json"


def calibration_path_for(weights_path: str | Path) -> Path:
    """The calibration file that belongs to a weights or checkpoint file.

    Parameters
    ----------
    weights_path : path of a checkpoint, e.g. ``detector/weights/l1_dropout.pt``.

    Returns
    -------
    Path : the same folder, the file's stem plus :data:`CALIBRATION_SUFFIX`
    (``l1_dropout.calib.json``).
    """
    if not isinstance(weights_path, (str, Path)) or str(weights_path) == "":
        raise ValueError(f"weights_path must be a non-empty path, got {weights_path!r}")
    p = Path(weights_path)
    return p.with_name(p.stem + CALIBRATION_SUFFIX)


def load_calibration_for(weights_path: str | Path) -> Calibrator | None:
    """The calibration next to ``weights_path``, or None when there is none.

    Raises
    ------
    ValueError : the file exists but is not a readable calibration (wrong format or
        version, malformed); the message names the file.
    """
    path = calibration_path_for(weights_path)
    if not path.is_file():
        return None
    try:
        return Calibrator.load(path)
    except ValueError as exc:
        raise ValueError(f"calibration file {path}: {exc}") from None


def save_calibration_for(weights_path: str | Path, calibrator: Calibrator) -> Path:
    """Write ``calibrator`` to :func:`calibration_path_for` of ``weights_path``; returns
    the path."""
    if not isinstance(calibrator, Calibrator):
        raise ValueError(f"calibrator must be a Calibrator, got {type(calibrator).__name__}")
    path = calibration_path_for(weights_path)
    calibrator.save(path)
    return path

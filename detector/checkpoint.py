"""Detector checkpoints: atomic save, validated load.

A checkpoint is a ``torch.save`` dict::

    {"format": "uncertain-objects-detector", "version": 1,
     "config": registry key, "hparams": TwoStageDetector.hparams(),
     "gridspec": GridSpec.to_dict(), "model": state_dict,
     "train": optional training state (optimizer, scheduler, epoch, step, rng, log)}

Saving writes a temporary file in the same folder and renames it over the target, so
an interrupted save never leaves a half-written checkpoint.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from detector.model.configs import get_config
from detector.model.detector import TwoStageDetector

__all__ = ["FORMAT", "VERSION", "save_checkpoint", "read_checkpoint", "model_from_checkpoint"]

FORMAT = "uncertain-objects-detector"
VERSION = 1


def save_checkpoint(path, model: TwoStageDetector, gridspec: dict, train: dict | None = None,
                    training_data: dict | None = None) -> Path:
    """Write a checkpoint atomically; returns its path.

    ``training_data`` ({"data": ROOT, "split": NAME}) records what the weights were
    trained on, so that ``calibrate`` can refuse to fit on the same frames.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "version": VERSION, "config": model.config.key,
            "hparams": model.hparams(), "gridspec": dict(gridspec),
            "model": {k: v.detach().cpu() for k, v in model.state_dict().items()}}
    if train is not None:
        data["train"] = train
    if training_data is not None:
        data["training_data"] = dict(training_data)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    torch.save(data, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path) -> dict:
    """Load and check a checkpoint dict.

    Raises
    ------
    FileNotFoundError : no such file.
    ValueError : the file is not a readable detector checkpoint (corrupt, another
        format, unknown configuration).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a corrupt file
        raise ValueError(f"checkpoint {path} is not a readable detector checkpoint "
                         f"({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"checkpoint {path} is not a detector checkpoint (format "
                         f"{data.get('format') if isinstance(data, dict) else type(data)!r})")
    if data.get("version") != VERSION:
        raise ValueError(f"checkpoint {path} has version {data.get('version')!r}, "
                         f"this code reads {VERSION}")
    for key in ("config", "hparams", "gridspec", "model"):
        if key not in data:
            raise ValueError(f"checkpoint {path} lacks field {key!r}")
    get_config(data["config"])
    return data


def model_from_checkpoint(data: dict, config: str | None = None) -> TwoStageDetector:
    """Build the network of a checkpoint dict (from :func:`read_checkpoint`).

    ``config`` may name another configuration with the same architecture (e.g.
    ``anch_dropout`` on ``dropout_head`` weights); an incompatible one is a ValueError.
    """
    saved = get_config(data["config"])
    cfg = get_config(config) if config is not None else saved
    if cfg.architecture() != saved.architecture():
        raise ValueError(f"checkpoint holds configuration {saved.key!r}, which does not fit "
                         f"configuration {cfg.key!r}")
    model = TwoStageDetector(cfg, **data["hparams"])
    try:
        model.load_state_dict(data["model"])
    except RuntimeError as exc:
        raise ValueError(f"checkpoint weights do not fit configuration {cfg.key!r}: "
                         f"{str(exc).splitlines()[0]}") from None
    return model

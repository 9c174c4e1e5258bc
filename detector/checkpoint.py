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

__all__ = ["FORMAT", "VERSION", "save_checkpoint", "read_checkpoint", "model_from_checkpoint",
           "average_checkpoints"]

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
    return _atomic_save(data, path)


def _atomic_save(data: dict, path: Path) -> Path:
    """``torch.save`` to a temporary file beside ``path``, then rename it over ``path``."""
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


def average_checkpoints(paths, out) -> Path:
    """Write the mean of the weights of checkpoints of one network to ``out``.

    The checkpoints must share configuration, hyper-parameters, grid and training data
    (snapshots of one run, e.g. its best and last): floating-point tensors (weights,
    batch-norm statistics) are averaged, integer ones (batch counts) taken from the
    last. Training state (optimizer, schedule) is not carried over: the average is a
    set of weights to run or fine-tune, not a run to resume. Weight averaging of nearby
    snapshots (Izmailov et al. 2018, "Averaging weights leads to wider optima") often
    generalises better than either; pick by validation, as any checkpoint.

    Raises ValueError for fewer than two paths or checkpoints of different networks.
    """
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise ValueError(f"averaging needs at least two checkpoints, got {len(paths)}")
    cks = [read_checkpoint(p) for p in paths]
    first = cks[0]
    for p, c in zip(paths[1:], cks[1:]):
        for key in ("config", "hparams", "gridspec", "training_data"):
            if c.get(key) != first.get(key):
                raise ValueError(f"{p} differs from {paths[0]} in {key!r}: average only "
                                 f"checkpoints of one network and one run")
        if set(c["model"]) != set(first["model"]):
            raise ValueError(f"{p} holds other tensors than {paths[0]}")
    state = {}
    for k, v in first["model"].items():
        if torch.is_floating_point(v):
            state[k] = sum(c["model"][k].double() for c in cks).div(len(cks)).to(v.dtype)
        else:
            state[k] = cks[-1]["model"][k].clone()
    data = {key: first[key] for key in ("format", "version", "config", "hparams",
                                        "gridspec")}
    data["model"] = state
    data["averaged_from"] = [str(p) for p in paths]
    if first.get("training_data") is not None:
        data["training_data"] = dict(first["training_data"])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return _atomic_save(data, out)

"""Training: Adam, cosine learning rate 5e-4 -> 1e-6, validation BEV AP with early
stopping, atomic checkpoints (GridSpec and configuration inside) and resume.

Data: a KITTI-layout root (``ImageSets/train.txt``, ``ImageSets/val.txt``). Grid maps
are built on the fly from the points after augmentation (a random rotation about the
sensor's z axis and a random mirror y -> -y; with the ``small_objects`` recipe also
pasted pedestrians and cyclists and a global scaling, see :mod:`detector.recipe`),
then a random crop of the map is used (the network is fully convolutional; crops cut
the cost per step). Classes: Car, Pedestrian, Cyclist; other labels are left out
(or, by the recipe, ignored).

Outputs in ``OUT``: ``last.pt`` (every few minutes and at each validation, with the
optimizer, schedule and RNG state for ``--resume``), ``best.pt`` (best validation
mAP), ``log.json`` (every logged step and validation), ``curves.png``.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from detector.checkpoint import read_checkpoint, save_checkpoint
from detector.model.anchors import CLASSES
from detector.model.configs import get_config
from detector.model.detector import GridBatch, GridGeometry, TwoStageDetector
from detector.model.objective import compute_losses
from detector.recipe import get_recipe

__all__ = ["TrainSettings", "train", "augment", "frame_targets", "validate"]


@dataclass
class TrainSettings:
    """Training settings (all stored in the log).

    data, out : dataset root and run folder. config : registry key.
    epochs : passes over the train split; batch_size : frames per step.
    lr, lr_min : cosine schedule from lr to lr_min over all steps.
    crop : crop side [cells] (multiple of 8; 0 = whole map).
    rotation : augmentation rotation range +-rotation [rad]; flip : mirror probability.
    val_every : steps between validations; val_frames : val frames used (0 = all).
    patience : validations without improvement before stopping.
    checkpoint_every : seconds between checkpoints.
    max_minutes : training-time budget over all resumes [min] (0 = no limit): the run
        stops (checkpointed) when it is spent, and the cosine schedule follows whichever
        of steps or time is further along, so the rate reaches lr_min in budget.
    init : checkpoint to start from (fine-tuning from the baseline).
    repeat : times per epoch a frame is used when it holds a car / pedestrian / cyclist
        (the largest applies; rare classes are seen more often).
    focus, class_weights : share of crops centred near an object, and the weights by
        which that object is drawn (car, pedestrian, cyclist).
    recipe : training recipe (:mod:`detector.recipe`): ``small_objects`` (default) or
        ``first`` (the first bundled weights').
    """

    data: str
    out: str
    config: str = "baseline"
    epochs: int = 20
    batch_size: int = 2
    lr: float = 5e-4
    lr_min: float = 1e-6
    crop: int = 192
    rotation: float = math.pi / 4
    flip: float = 0.5
    val_every: int = 500
    val_frames: int = 300
    patience: int = 6
    checkpoint_every: float = 180.0
    max_minutes: float = 0.0
    init: str | None = None
    repeat: tuple[int, int, int] = (1, 2, 4)
    focus: float = 0.7
    class_weights: tuple[float, float, float] = (1.0, 4.0, 8.0)
    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    width: int = 64
    log_every: int = 20
    progress: bool = True
    recipe: str = "small_objects"

    def __post_init__(self):
        get_config(self.config)
        get_recipe(self.recipe)
        for name in ("epochs", "batch_size", "val_every", "log_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.crop < 0 or self.crop % 8:
            raise ValueError(f"crop must be 0 or a positive multiple of 8, got {self.crop!r}")
        if not 0 < self.lr_min <= self.lr:
            raise ValueError(f"need 0 < lr_min <= lr, got lr={self.lr}, lr_min={self.lr_min}")


def augment(points: np.ndarray, boxes: np.ndarray, angle: float, flip: bool
            ) -> tuple[np.ndarray, np.ndarray]:
    """Rotate points (N, 4) and boxes (G, 5) ``[x, y, l, w, yaw]`` by ``angle`` [rad]
    about the sensor's z axis, after mirroring y -> -y when ``flip``."""
    p, b = points.copy(), boxes.copy()
    if flip:
        p[:, 1] = -p[:, 1]
        b[:, 1], b[:, 4] = -b[:, 1], -b[:, 4]
    c, s = math.cos(angle), math.sin(angle)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    p[:, 0], p[:, 1] = c * x - s * y, s * x + c * y
    bx, by = b[:, 0].copy(), b[:, 1].copy()
    b[:, 0], b[:, 1] = c * bx - s * by, s * bx + c * by
    b[:, 4] = b[:, 4] + angle
    return p, b


def frame_targets(frame) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (G, 5) ``[x, y, l, w, yaw]`` (velodyne frame) and class indices (G,)."""
    boxes7, types = frame.velo_boxes(types=CLASSES)
    labels = np.array([CLASSES.index(t) for t in types], dtype=np.int64)
    return np.asarray(boxes7, dtype=np.float64).reshape(-1, 7)[:, [0, 1, 3, 4, 6]], labels


def _in_window(boxes: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return (boxes[:, 0] >= x0) & (boxes[:, 0] < x1) & (boxes[:, 1] >= y0) & (boxes[:, 1] < y1)


def _crop_origin(boxes: np.ndarray, labels: np.ndarray, spec, st: TrainSettings,
                 rng: np.random.Generator, clutter: np.ndarray | None = None
                 ) -> tuple[int, int]:
    """Crop corner (row, column) [cells], multiples of 8. With probability
    ``st.focus`` the crop holds an object drawn with weights ``st.class_weights`` (so
    rare classes are seen), else it is uniform over the map; ``clutter`` (K, 2), when
    given, holds centres of hard negatives one of which the crop holds instead."""
    h, w = spec.shape
    n_r, n_c = (h - st.crop) // 8, (w - st.crop) // 8
    cell = spec.cell_size
    inside = _in_window(boxes, spec.x_range[0] + 1, spec.x_range[1] - 1,
                        spec.y_range[0] + 1, spec.y_range[1] - 1)
    centre = None
    if clutter is not None and len(clutter):
        centre = clutter[int(rng.integers(len(clutter)))]
    elif inside.any() and rng.random() < st.focus:
        wts = np.asarray(st.class_weights, dtype=np.float64)[labels] * inside
        k = int(rng.choice(len(boxes), p=wts / wts.sum()))
        centre = boxes[k, :2]
    if centre is not None:
        i = (centre[0] - spec.x_range[0]) / cell  # the object's cell
        j = (centre[1] - spec.y_range[0]) / cell
        margin = 16  # cells kept between the object centre and the crop edge
        lo_r, hi_r = max(0, (i - st.crop + margin) / 8), min(n_r, (i - margin) / 8)
        lo_c, hi_c = max(0, (j - st.crop + margin) / 8), min(n_c, (j - margin) / 8)
        if lo_r <= hi_r and lo_c <= hi_c:
            return (8 * int(rng.integers(math.ceil(lo_r), math.floor(hi_r) + 1)),
                    8 * int(rng.integers(math.ceil(lo_c), math.floor(hi_c) + 1)))
    return 8 * int(rng.integers(0, n_r + 1)), 8 * int(rng.integers(0, n_c + 1))


def _recipe_targets(frame, recipe, bank, rng: np.random.Generator):
    """A frame's points and labels under a recipe: points (N, 4), boxes (G, 7), labels
    (G,) with -1 for ignored labels (too few points, or an ignored type), after pasting
    objects from ``bank`` (which first collects this frame's)."""
    from detector.paste import box_point_counts, paste_objects

    boxes7, types = frame.velo_boxes(types=CLASSES + tuple(recipe.ignore_types))
    boxes7 = np.asarray(boxes7, dtype=np.float64).reshape(-1, 7)
    labels = np.array([CLASSES.index(t) if t in CLASSES else -1 for t in types],
                      dtype=np.int64)
    pts = frame.points
    if recipe.min_points or recipe.paste:
        counts = box_point_counts(pts, boxes7)
        if recipe.paste and bank is not None:
            bank.add_frame(pts, boxes7, labels, counts)
            n = len(boxes7)
            pts, boxes7, labels = paste_objects(pts, boxes7, labels, bank,
                                                int(rng.integers(0, recipe.paste + 1)), rng)
            counts = np.concatenate([counts, np.full(len(boxes7) - n, bank.min_points)])
        labels = np.where(counts < recipe.min_points, -1, labels)
    return pts, boxes7, labels


def _sample(ds, index: int, spec, st: TrainSettings, rng: np.random.Generator, bank=None):
    from detector.gridmap import build_gridmap

    frame = ds[index]
    recipe = get_recipe(st.recipe)
    pts, boxes7, labels = _recipe_targets(frame, recipe, bank, rng)
    boxes = boxes7[:, [0, 1, 3, 4, 6]]
    pts, boxes = augment(pts, boxes, rng.uniform(-st.rotation, st.rotation),
                         bool(rng.random() < st.flip))
    if recipe.scale:
        f = rng.uniform(1 - recipe.scale, 1 + recipe.scale)
        pts[:, :2] *= f
        boxes[:, :4] *= f
    ignored = boxes[labels < 0]
    clutter = None
    if recipe.clutter_crops and rng.random() < recipe.clutter_crops:
        from detector.hard_negatives import compact_obstacles

        clutter = compact_obstacles(pts, boxes, spec)
    boxes, labels = boxes[labels >= 0], labels[labels >= 0]
    grid = build_gridmap(pts, spec)
    h, w = spec.shape
    r0 = c0 = 0
    if st.crop and st.crop < min(h, w):
        r0, c0 = _crop_origin(boxes, labels, spec, st, rng, clutter)
        grid = grid[:, r0:r0 + st.crop, c0:c0 + st.crop]
    hh, ww = grid.shape[1:]
    cell = spec.cell_size
    x0, y0 = spec.x_range[0] + r0 * cell, spec.y_range[0] + c0 * cell
    shift = np.array([r0 * cell, c0 * cell, 0, 0, 0])
    keep = _in_window(boxes, x0, x0 + hh * cell, y0, y0 + ww * cell)
    # ignored labels just outside the crop still cover anchors at its edge
    near = _in_window(ignored, x0 - 2, x0 + hh * cell + 2, y0 - 2, y0 + ww * cell + 2)
    return grid, boxes[keep] - shift, labels[keep], ignored[near] - shift


def _batch(ds, indices, spec, st: TrainSettings, rngs, device, bank=None) -> GridBatch:
    items = [_sample(ds, int(i), spec, st, r, bank) for i, r in zip(indices, rngs)]
    grid = torch.from_numpy(np.stack([it[0] for it in items])).to(device)
    boxes = [torch.as_tensor(it[1], dtype=torch.float32, device=device) for it in items]
    labels = [torch.as_tensor(it[2], dtype=torch.long, device=device) for it in items]
    ignored = [torch.as_tensor(it[3], dtype=torch.float32, device=device) for it in items]
    return GridBatch(grid, boxes, labels,
                     GridGeometry(spec.x_range[0], spec.y_range[0], spec.cell_size), ignored)


def validate(model: TwoStageDetector, ds, spec, frames: int = 0) -> dict:
    """Deterministic pass over (the first ``frames`` of) a split -> BEV AP dict with
    ``"mAP"`` (mean moderate AP40 over Car, Pedestrian, Cyclist) and per-class AP40."""
    from detector.evaluation.kitti_ap import evaluate
    from detector.gridmap import build_gridmap
    from detector.inference import run_inference
    from detector.predictions import detections_to_objects

    n = len(ds) if frames <= 0 else min(frames, len(ds))
    geo = GridGeometry(spec.x_range[0], spec.y_range[0], spec.cell_size)
    gt, dt, calibs = [], [], []
    device = next(model.parameters()).device
    for i in range(n):
        frame = ds[i]
        grid = torch.from_numpy(build_gridmap(frame.points, spec))[None].to(device)
        det = run_inference(model, grid, geo, 1, "deterministic")
        gt.append(frame.objects)
        dt.append(detections_to_objects(det, frame.calib, spec.ground_z))
        calibs.append(frame.calib)
    res = evaluate(gt, dt, calibs)
    out = {f"{c}_moderate_ap40": float(res[c]["moderate"]["ap40"]) for c in CLASSES}
    out["mAP"] = float(np.mean(list(out.values())))
    model.train()
    return out


def _embed(own: torch.Tensor, theirs: torch.Tensor) -> torch.Tensor | None:
    """A checkpoint tensor fitted into a larger own one, where the recipe grew a layer:
    an fc1 weight (out, D) gets zero columns for the new inputs (the fine branch), so
    the network starts as the checkpoint's; a shared regression (6k, ...) is repeated
    for each class. None where neither fits."""
    if own.ndim != theirs.ndim:
        return None
    if own.ndim == 2 and own.shape[0] == theirs.shape[0] and own.shape[1] > theirs.shape[1]:
        out = torch.zeros_like(own)
        out[:, :theirs.shape[1]] = theirs
        return out
    if own.shape[1:] == theirs.shape[1:] and own.shape[0] % theirs.shape[0] == 0:
        return theirs.repeat(own.shape[0] // theirs.shape[0], *([1] * (own.ndim - 1)))
    return None


def _load_init(model: TwoStageDetector, path) -> list[str]:
    """Copy every tensor of a checkpoint whose name and shape fit (or that
    :func:`_embed` fits in); returns the names of the model's tensors left at their
    initial values."""
    state = read_checkpoint(path)["model"]
    own = model.state_dict()
    fit = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    for k, v in state.items():
        if k in own and k not in fit and (e := _embed(own[k], v)) is not None:
            fit[k] = e
    model.load_state_dict(fit, strict=False)
    return sorted(set(own) - set(fit))


def repeated_indices(ds, repeat) -> np.ndarray:
    """Frame indices of one epoch, each frame repeated by its rarest class's factor."""
    from detector.kitti import read_labels

    out = []
    for i in range(len(ds)):
        path = ds.path("label", i)
        types = {o.type for o in read_labels(path)} if path.is_file() else set()
        r = max([1] + [repeat[k] for k, c in enumerate(CLASSES) if c in types])
        out.extend([i] * int(r))
    return np.asarray(out, dtype=np.int64)


def _lr_at(step: int, total: int, st: TrainSettings, seconds: float = 0.0) -> float:
    f = step / max(total, 1)
    if st.max_minutes:
        f = max(f, seconds / (60.0 * st.max_minutes))
    f = min(f, 1.0)
    return st.lr_min + 0.5 * (st.lr - st.lr_min) * (1 + math.cos(math.pi * f))


def _write_json(path: Path, data) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def _plot(path: Path, log: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r for r in log if r.get("kind") == "train"]
    vals = [r for r in log if r.get("kind") == "val"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    if steps:
        ax[0].plot([r["step"] for r in steps], [r["loss"] for r in steps], label="loss")
        ax[0].set_xlabel("step")
        ax[0].set_ylabel("training loss")
    for key in ("mAP", "Car_moderate_ap40", "Pedestrian_moderate_ap40",
                "Cyclist_moderate_ap40"):
        if vals:
            ax[1].plot([r["step"] for r in vals], [r[key] for r in vals], marker="o", label=key)
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("validation BEV AP40 [%]")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(f".tmp{os.getpid()}.{path.name}")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def train(st: TrainSettings, resume: bool = False) -> dict:
    """Train (or resume) a run; returns the final summary (also in ``log.json``)."""
    from tqdm import tqdm

    from detector.api import resolve_device
    from detector.dataset import KittiDataset
    from detector.gridmap import GridSpec
    from detector.paste import ObjectBank

    torch.set_num_threads(max(1, int(st.threads)))
    device = resolve_device(st.device)
    out = Path(st.out)
    out.mkdir(parents=True, exist_ok=True)
    recipe = get_recipe(st.recipe)
    spec = GridSpec(ground=recipe.ground)
    # filled as frames are read (empty again after a resume)
    bank = ObjectBank() if recipe.paste else None
    train_ds = KittiDataset(st.data, "train")
    val_ds = KittiDataset(st.data, "val")
    if len(train_ds) == 0:
        raise ValueError(f"data: the train split of {st.data} is empty")
    model = TwoStageDetector(st.config, len(spec.channels), width=st.width,
                             **recipe.model_kwargs()).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=st.lr)
    epoch_items = repeated_indices(train_ds, st.repeat)
    steps_per_epoch = math.ceil(len(epoch_items) / st.batch_size)
    total = steps_per_epoch * st.epochs
    state = {"step": 0, "best": -1.0, "bad": 0, "log": [], "stopped": None, "seconds": 0.0}
    last = out / "last.pt"
    if resume and last.is_file():
        ck = read_checkpoint(last)
        if ck["config"] != model.config.key:
            raise ValueError(f"resume: {last} holds configuration {ck['config']!r}, "
                             f"not {model.config.key!r}")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["train"]["optimizer"])
        torch.set_rng_state(ck["train"]["torch_rng"])
        state = ck["train"]["state"]
        state["log"].append({"kind": "resume", "step": state["step"], "time": time.time()})
    elif st.init:
        left = _load_init(model, st.init)
        state["log"].append({"kind": "init", "from": str(st.init), "not_loaded": left})
    state["settings"] = asdict(st)

    trained_on = {"data": str(Path(st.data).resolve()), "split": "train"}

    def checkpoint(path=last):
        state["seconds"] = seconds()
        save_checkpoint(path, model, spec.to_dict(),
                        {"optimizer": opt.state_dict(), "torch_rng": torch.get_rng_state(),
                         "state": state}, training_data=trained_on)
        _write_json(out / "log.json", state)

    model.train()
    t_start = time.time()
    seconds0 = state.get("seconds", 0.0)

    def seconds() -> float:
        return seconds0 + time.time() - t_start
    t_ckpt = t_start
    gen = torch.Generator().manual_seed(st.seed)
    bar = tqdm(total=total, initial=state["step"], disable=not st.progress, mininterval=10,
               desc=f"train {st.config}")
    stop = None
    run_loss = []
    while state["step"] < total and stop is None:
        step = state["step"]
        epoch, pos = divmod(step, steps_per_epoch)
        order = epoch_items[np.random.default_rng([st.seed, epoch]).permutation(
            len(epoch_items))]
        sel = slice(pos * st.batch_size, (pos + 1) * st.batch_size)
        idx = order[sel]
        rngs = [np.random.default_rng([st.seed, epoch, k])
                for k in range(sel.start, sel.start + len(idx))]
        batch = _batch(train_ds, idx, spec, st, rngs, device, bank)
        lr = _lr_at(step, total, st, seconds())
        for g in opt.param_groups:
            g["lr"] = lr
        terms = compute_losses(model, batch, generator=gen, rule=recipe.rule,
                               jitter=recipe.jitter)
        opt.zero_grad(set_to_none=True)
        terms.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        state["step"] = step + 1
        run_loss.append(terms.as_floats())
        bar.update(1)
        if state["step"] % st.log_every == 0:
            rec = {k: float(np.mean([r[k] for r in run_loss])) for k in run_loss[0]}
            rec.update(kind="train", step=state["step"], epoch=epoch, lr=lr,
                       elapsed=seconds())
            state["log"].append(rec)
            bar.set_postfix(loss=f"{rec['loss']:.3f}")
            run_loss = []
        if state["step"] % st.val_every == 0 or state["step"] == total:
            if len(val_ds):
                metrics = validate(model, val_ds, spec, st.val_frames)
                metrics.update(kind="val", step=state["step"], elapsed=seconds())
                state["log"].append(metrics)
                tqdm.write(f"step {state['step']}: validation {json.dumps(metrics)}")
                if metrics["mAP"] > state["best"]:
                    state["best"], state["bad"] = metrics["mAP"], 0
                    save_checkpoint(out / "best.pt", model, spec.to_dict(),
                                    training_data=trained_on)
                else:
                    state["bad"] += 1
                    if state["bad"] >= st.patience:
                        stop = "early stopping"
            checkpoint()
            _plot(out / "curves.png", state["log"])
            t_ckpt = time.time()
        elif time.time() - t_ckpt > st.checkpoint_every:
            checkpoint()
            t_ckpt = time.time()
        if st.max_minutes and seconds() > 60 * st.max_minutes:
            stop = "time limit"
    bar.close()
    state["stopped"] = stop or "finished"
    if not (out / "best.pt").is_file():
        save_checkpoint(out / "best.pt", model, spec.to_dict(), training_data=trained_on)
    checkpoint()
    _plot(out / "curves.png", state["log"])
    return {"step": state["step"], "best_mAP": state["best"], "stopped": state["stopped"]}

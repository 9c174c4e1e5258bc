"""Writing synthetic scans as a complete KITTI-format dataset.

Layout (the benchmark's own): ``ROOT/training/{velodyne,label_2,calib}/ID.{bin,txt}``
and ``ROOT/ImageSets/{train,val,test}.txt`` (disjoint), plus ``ROOT/synth.json``
recording how the data was made. Frame ``i`` draws everything from
``numpy.random.SeedSequence([seed, i])``, so each frame is reproducible on its own and
generation can run in parallel or resume.
"""

from __future__ import annotations

import json
import logging
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from detector.synth.labels import LABEL_RANGE, scene_labels
from detector.synth.lidar import LidarConfig, LidarSimulator
from detector.synth.scenes import get_clutter_style, random_scene

log = logging.getLogger(__name__)

DATASET_PROFILES = ("urban", "highway", "mixed")
MIXED_URBAN_SHARE = 0.6
"""Share of urban frames in the 'mixed' profile (the rest are highway)."""


def frame_id(i: int) -> str:
    return f"{int(i):06d}"


def frame_rng(seed: int, i: int) -> np.random.Generator:
    """The generator frame ``i`` of a dataset with ``seed`` draws from."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(i)]))


def _check(frames, seed, profile, split_fractions):
    if not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be a positive integer, got {frames!r}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if profile not in DATASET_PROFILES:
        raise ValueError(f"profile must be one of {DATASET_PROFILES}, got {profile!r}")
    f = np.asarray(split_fractions, dtype=np.float64)
    if f.shape != (3,) or np.any(f < 0) or abs(f.sum() - 1) > 1e-6:
        raise ValueError(f"split_fractions must be three non-negative shares summing to 1, "
                         f"got {split_fractions!r}")
    return f


def frame_scene(seed: int, i: int, profile: str = "urban", clutter: str = "first"):
    """The scene of frame ``i`` (what it holds, clutter included, before the scan) and
    the generator, positioned for the scan: the scene a dataset's frame was cast from."""
    rng = frame_rng(seed, i)
    if profile == "mixed":
        profile = "urban" if rng.random() < MIXED_URBAN_SHARE else "highway"
    return random_scene(rng, profile, clutter), rng


def simulate_frame(seed: int, i: int, profile: str = "urban", fast: bool = False,
                   clutter: str = "first"):
    """Scene, scan result, KITTI objects and labelled indices of frame ``i``
    (``clutter``: the scene's clutter style, :data:`detector.synth.scenes.CLUTTER_STYLES`)."""
    from detector.kitti import Calib

    scene, rng = frame_scene(seed, i, profile, clutter)
    sim = LidarSimulator(LidarConfig.fast() if fast else LidarConfig())
    result = sim.cast(scene, rng)
    objects, index = scene_labels(scene, result, Calib.kitti_default(), LABEL_RANGE)
    return scene, result, objects, index


def write_frame(root, seed: int, i: int, profile: str = "urban", fast: bool = False,
                clutter: str = "first") -> dict:
    """Simulate frame ``i`` and write its velodyne, label_2 and calib files under
    ``root``; returns counts for the log."""
    from detector.kitti import Calib, frame_path, write_calib, write_labels, write_velodyne

    scene, result, objects, _ = simulate_frame(seed, i, profile, fast, clutter)
    fid = frame_id(i)
    paths = {k: frame_path(root, k, fid) for k in ("velodyne", "label", "calib")}
    for p in paths.values():
        p.parent.mkdir(parents=True, exist_ok=True)
    write_velodyne(paths["velodyne"], result.points)
    write_calib(paths["calib"], Calib.kitti_default())
    write_labels(paths["label"], objects)
    return {"points": len(result.points), "objects": len(objects), "profile": scene.profile}


def _frame_done(root, i) -> bool:
    from detector.kitti import frame_path

    fid = frame_id(i)
    return all(frame_path(root, k, fid).is_file() for k in ("velodyne", "label", "calib"))


def _work(args):
    root, seed, chunk, profile, fast, clutter = args
    return [write_frame(root, seed, i, profile, fast, clutter) for i in chunk]


def split_ids(frames: int, seed: int, split_fractions=(0.7, 0.15, 0.15)) -> dict:
    """Disjoint train/val/test id lists covering all frames (a seeded permutation)."""
    f = _check(frames, seed, "urban", split_fractions)
    perm = np.random.default_rng(np.random.SeedSequence([int(seed), 2**31])).permutation(
        frames)
    n_train = int(round(f[0] * frames))
    n_val = min(int(round(f[1] * frames)), frames - n_train)
    parts = {"train": perm[:n_train], "val": perm[n_train:n_train + n_val],
             "test": perm[n_train + n_val:]}
    return {k: [frame_id(i) for i in np.sort(v)] for k, v in parts.items()}


def generate_dataset(out, frames: int, seed: int, profile: str = "urban", fast: bool = False,
                     split_fractions=(0.7, 0.15, 0.15), progress: bool = True,
                     workers: int = 1, resume: bool = False, clutter: str = "first") -> Path:
    """Generate ``frames`` synthetic scans with labels as a KITTI dataset under ``out``.

    Parameters
    ----------
    out : dataset root (created).
    frames : number of frames; ids 000000 ... frames-1.
    seed : base seed; frame i uses ``SeedSequence([seed, i])``.
    profile : 'urban', 'highway' or 'mixed' (60 % urban frames, chosen per frame).
    fast : the coarser :meth:`LidarConfig.fast` sensor instead of the HDL-64E default.
    split_fractions : shares of train, val and test (disjoint ImageSets).
    progress : show a tqdm progress bar.
    workers : processes (1 = in this process).
    resume : skip frames whose three files exist already.
    clutter : clutter style of the scenes, 'first' (default, as every bundled dataset)
        or 'dense' (more and brighter background, nearer the real scans';
        :data:`detector.synth.scenes.CLUTTER_STYLES`).

    Returns
    -------
    Path of the dataset root.

    Examples
    --------
    >>> import tempfile
    >>> root = generate_dataset(tempfile.mkdtemp(), frames=2, seed=0, fast=True,
    ...                         progress=False)
    >>> sorted(p.name for p in (root / "ImageSets").iterdir())
    ['test.txt', 'train.txt', 'val.txt']
    """
    from tqdm import tqdm

    from detector.kitti import write_imageset

    _check(frames, seed, profile, split_fractions)
    get_clutter_style(clutter)
    if not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    todo = [i for i in range(frames) if not (resume and _frame_done(root, i))]
    n_obj = n_pts = 0
    with tqdm(total=frames, initial=frames - len(todo), disable=not progress,
              desc="synth", unit="frame") as bar:
        if workers == 1:
            for i in todo:
                s = write_frame(root, seed, i, profile, fast, clutter)
                n_obj += s["objects"]
                n_pts += s["points"]
                bar.update(1)
        else:
            size = max(1, min(16, len(todo) // (4 * workers) or 1))
            chunks = [todo[k:k + size] for k in range(0, len(todo), size)]
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as ex:
                for stats in ex.map(_work, [(str(root), seed, c, profile, fast, clutter)
                                            for c in chunks]):
                    for s in stats:
                        n_obj += s["objects"]
                        n_pts += s["points"]
                    bar.update(len(stats))
    for name, ids in split_ids(frames, seed, split_fractions).items():
        write_imageset(root, name, ids)
    meta = {"generator": "detector.synth", "frames": int(frames), "seed": int(seed),
            "profile": profile, "clutter": clutter, "fast": bool(fast),
            "split_fractions": list(split_fractions),
            "label_range_m": LABEL_RANGE,
            "lidar": "LidarConfig.fast()" if fast else "LidarConfig()"}
    (root / "synth.json").write_text(json.dumps(meta, indent=2) + "\n")
    if todo:
        log.info("wrote %d frames to %s: %.1f objects and %.0f points a frame", len(todo),
                 root, n_obj / len(todo), n_pts / len(todo))
    return root

"""Detector speed on the default 320 x 320 grid map: one deterministic pass and the
three MC schemes at T=15, as ratios measured in one run, plus peak memory; with
``--flip-tta`` each also with the mirror augmentation for pedestrians, as ratios over
the augmented one pass.

Run: python benchmarks/bench_detector.py [--threads N] [--repeats R] [--model NAME|CKPT]
Uses bundled weights when present, else a randomly initialised network (same network
cost; post-processing then sees many more low-score boxes than a trained one).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch


def _scan(n: int = 60000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(0, 51, n), rng.uniform(-25, 25, n),
                              rng.normal(-1.73, 0.03, n), rng.uniform(0, 1, n)])
    objs = []
    for _ in range(15):  # box-like clusters of returns
        cx, cy = rng.uniform(5, 48), rng.uniform(-20, 20)
        m = 400
        objs.append(np.column_stack([cx + rng.uniform(-2, 2, m), cy + rng.uniform(-0.8, 0.8, m),
                                     rng.uniform(-1.7, -0.2, m), rng.uniform(0, 1, m)]))
    return np.concatenate([ground, *objs]).astype(np.float32)


def _time(fn, repeats: int, warm: bool = True) -> float:
    if warm:
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.min(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--T", type=int, default=15)
    ap.add_argument("--model", default=None)
    ap.add_argument("--scan", default=None, help="a KITTI velodyne .bin (default: a "
                    "generated box-cluster scan)")
    ap.add_argument("--flip-tta", action="store_true",
                    help="also every scheme with the mirror augmentation for pedestrians "
                         "(the mirrored look under the same scheme, and as one pass), "
                         "ratios over the augmented one pass")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from detector.api import Detector, load_detector
    from detector.gridmap import GridSpec, build_gridmap
    from detector.inference import run_inference
    from detector.model import GridGeometry, TwoStageDetector

    spec = GridSpec()
    try:
        det = load_detector(args.model or "dropout_head", device="cpu")
        source = "trained weights"
        spec = det.spec  # e.g. a fitted ground plane: its cost belongs to the grid build
    except (FileNotFoundError, ValueError):
        torch.manual_seed(0)
        det = Detector(TwoStageDetector("dropout_head", len(spec.channels)), spec, "cpu")
        source = "random weights"
    pts = (np.fromfile(args.scan, np.float32).reshape(-1, 4) if args.scan else _scan())
    t_grid = _time(lambda: build_gridmap(pts, spec), args.repeats)
    grid = torch.from_numpy(build_gridmap(pts, spec))[None]
    geo = GridGeometry(spec.x_range[0], spec.y_range[0], spec.cell_size)
    model = det.model

    from dataclasses import replace

    plain = replace(det.settings, flip_classes=())
    mirrored = replace(det.settings, flip_classes=(1,))
    mirrored_1 = replace(mirrored, flip_single_pass=True)

    def run(mode, T, st):
        return lambda: run_inference(model, grid, geo, T, mode, st)

    schemes = [("deterministic (1 pass)", "deterministic", 1), ("anchorwise", "anchorwise", args.T),
               ("batched_head", "batched_head", args.T), ("full_passes", "full_passes", args.T)]
    looks = [("", plain)] + ([(" + mirror", mirrored), (" + mirror 1 pass", mirrored_1)]
                                    if args.flip_tta else [])
    runs = [(name + tag, mode, T, st) for tag, st in looks for name, mode, T in schemes]
    best = {name: float("inf") for name, _, _, _ in runs}
    with torch.no_grad():
        for _, mode, T, st in runs:  # warm-up
            run(mode, T, st)()
        # interleaved rounds, minimum per scheme: robust to other load on a shared machine
        for _ in range(args.repeats):
            for name, mode, T, st in runs:
                best[name] = min(best[name], _time(run(mode, T, st), 1, warm=False))
        n_rois = model(grid, geo)[0][0].shape[0]
        n_det = len(run_inference(model, grid, geo, 1, "deterministic", det.settings))
    rows = [(name + tag, T, best[name + tag], best[schemes[0][0] + tag])
            for tag, _ in looks for name, _, T in schemes]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"detector benchmark: {source}, grid {tuple(grid.shape)}, {n_rois} RoIs, "
          f"{n_det} detections, {args.threads} threads, best of {args.repeats} "
          f"interleaved rounds")
    print(f"grid map build (numpy, {len(pts)} points): {1000 * t_grid:.1f} ms")
    print(f"{'scheme':<40}{'T':>4}{'ms':>10}{'x one pass':>12}")
    for name, T, t, base in rows:
        print(f"{name:<40}{T:>4}{1000 * t:>10.1f}{t / base:>12.2f}")
    print(f"peak resident memory of the process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()

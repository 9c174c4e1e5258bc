"""Time the rotated BEV IoU matrix (500 x 500) against shapely, in one run.

Run: ``python benchmarks/bench_bev_iou.py``. Prints wall times and ratios against a
shapely loop over pairs and against shapely's vectorised intersection, for a sparse
scene (boxes spread over a 50 m x 50 m area, as in a KITTI frame) and a dense one
(every pair close enough to be clipped).
"""

from __future__ import annotations

import time

import numpy as np
import shapely

from detector.bev_iou import bev_corners, bev_iou


def _boxes(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    return np.column_stack([
        rng.uniform(0, spread, n), rng.uniform(-spread / 2, spread / 2, n),
        rng.uniform(3.5, 5.0, n), rng.uniform(1.5, 2.0, n), rng.uniform(-np.pi, np.pi, n)])


def _shapely_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    pa = [shapely.Polygon(c) for c in bev_corners(a)]
    pb = [shapely.Polygon(c) for c in bev_corners(b)]
    out = np.zeros((len(a), len(b)))
    for i, p in enumerate(pa):
        for j, q in enumerate(pb):
            inter = p.intersection(q).area
            out[i, j] = inter / (p.area + q.area - inter)
    return out


def _shapely_vectorised(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    pa = shapely.polygons(bev_corners(a))[:, None]
    pb = shapely.polygons(bev_corners(b))[None, :]
    inter = shapely.area(shapely.intersection(pa, pb))
    return inter / (shapely.area(pa) + shapely.area(pb) - inter)


def _best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    n = 500
    print(f"{'scene':<8} {'pairs':>8} {'clipped':>8} {'numpy [s]':>10} {'loop [s]':>9} "
          f"{'ratio':>6} {'vec [s]':>8} {'ratio':>6} {'max |diff|':>11}")
    for name, spread in (("sparse", 50.0), ("dense", 3.0)):
        a, b = _boxes(rng, n, spread), _boxes(rng, n, spread)
        ours = bev_iou(a, b)
        ref = _shapely_matrix(a, b)
        t_np = _best_of(lambda a=a, b=b: bev_iou(a, b), 3)
        t_sh = _best_of(lambda a=a, b=b: _shapely_matrix(a, b), 1)
        t_vec = _best_of(lambda a=a, b=b: _shapely_vectorised(a, b), 1)
        clipped = int((ref > 0).sum())
        print(f"{name:<8} {n * n:>8} {clipped:>8} {t_np:>10.3f} {t_sh:>9.3f} "
              f"{t_sh / t_np:>6.1f} {t_vec:>8.3f} {t_vec / t_np:>6.1f} "
              f"{np.abs(ours - ref).max():>11.1e}")


if __name__ == "__main__":
    main()

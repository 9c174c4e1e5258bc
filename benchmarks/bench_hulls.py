"""Hull benchmark: real coverage and area per method on the test catalogue, and speed.

Run: python benchmarks/bench_hulls.py [--p 0.95] [--n-fresh 20000]
Prints plain tables; speeds are measured in this run (best of repeats, the joint figures
alternated with each other), so ratios compare. Times are this process's CPU time
(``time.process_time``): the hull code runs on one thread, so on an idle machine this
is its wall time, and on a shared one other processes' load shows less in it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from catalogue import CATALOGUE  # noqa: E402

from uncertain_objects import UncertainBoxes, confidence_hulls, sample_footprints  # noqa: E402
from uncertain_objects.hull import METHOD_OPTIONS, HullMethod  # noqa: E402
from uncertain_objects.hull_joint import hull_directions, joint_support  # noqa: E402
from uncertain_objects.hull_sampled import required_count, sample_count  # noqa: E402
from uncertain_objects.hulls_batch import Hulls  # noqa: E402
from uncertain_objects.support import polygon_from_support  # noqa: E402

METHODS = ("paper", "joint", "sampled")


def coverage_table(p: float, n_fresh: int) -> None:
    print(f"\nReal coverage (fraction of {n_fresh} fresh sampled footprints inside) and area "
          f"[m^2] at p = {p}")
    head = f"{'object':28s}" + "".join(f" {m + ' cov':>12s} {m + ' area':>12s}" for m in METHODS)
    print(head)
    print("-" * len(head))
    sums = {m: [] for m in METHODS}
    for k, (name, box) in enumerate(CATALOGUE.items()):
        fresh = sample_footprints(box, n_fresh, rng=10_000 + k)
        row = f"{name:28s}"
        for m in METHODS:
            opts = {} if m == "joint" else {"rng": k}
            h = confidence_hulls([box], p, method=m, **opts)[0]
            cov = float(h.contains(fresh).mean())
            sums[m].append(cov)
            row += f" {cov:12.4f} {h.area:12.2f}"
        print(row)
    se = np.sqrt(p * (1 - p) / n_fresh)
    print(f"{'mean coverage':28s}" + "".join(f" {np.mean(sums[m]):12.4f} {'':12s}"
                                             for m in METHODS))
    # the sampled hull's expectation: the member holding the k-th of n footprints covers
    # Beta(k, n - k + 1), mean k / (n + 1), for a continuous footprint distribution (a
    # zero-variance object's coverage is 1 at every level: left out of this mean)
    n = sample_count(p, METHOD_OPTIONS[HullMethod.SAMPLED]["delta"])
    k = required_count(n, p, METHOD_OPTIONS[HullMethod.SAMPLED]["delta"])
    cont = [c for name, c in zip(CATALOGUE, sums["sampled"]) if name != "zero_variance"]
    se_draw = np.sqrt((k / (n + 1)) * (1 - k / (n + 1)) * (1 / n + 1 / n_fresh) / len(cont))
    print(f"sampled, mean over the {len(cont)} objects with a continuous footprint "
          f"distribution: {np.mean(cont):.4f} (expected k/(n+1) = {k}/{n + 1} = "
          f"{k / (n + 1):.4f}, one draw's SE {se_draw:.4f})")
    print(f"(one standard error of a coverage at p: {se:.4f}; paper below p - 3 SE on "
          f"{sum(c < p - 3 * se for c in sums['paper'])} of {len(CATALOGUE)} objects)")


def random_boxes(n: int, seed: int = 0) -> UncertainBoxes:
    """Detector-like objects: uncorrelated groups, from_pose-style heading moments."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi, n)
    s = 2 * rng.uniform(0.01, 0.3, n)
    a = -np.expm1(-s ** 2)
    r = np.exp(-0.5 * s ** 2)
    mu = 2 * yaw
    mean = np.column_stack([rng.uniform(-50, 50, (n, 2)), np.log(rng.uniform(3, 5, n)),
                            np.log(rng.uniform(1.5, 2, n)), r * np.sin(mu), r * np.cos(mu)])
    cov = np.zeros((n, 6, 6))
    cov[:, 0, 0], cov[:, 1, 1] = rng.uniform(0.01, 1, (2, n))
    cov[:, 2, 2], cov[:, 3, 3] = rng.uniform(0.001, 0.01, (2, n))
    cov[:, 4, 4] = a * (np.cos(mu) ** 2 - 0.5 * a * np.cos(2 * mu))
    cov[:, 5, 5] = a * (np.sin(mu) ** 2 + 0.5 * a * np.cos(2 * mu))
    cov[:, 4, 5] = cov[:, 5, 4] = -0.5 * a * (1 - a) * np.sin(2 * mu)
    return UncertainBoxes(mean, cov=cov)


def correlated(boxes: UncertainBoxes) -> UncertainBoxes:
    cov = boxes.cov.copy()
    c = 0.3 * np.sqrt(cov[:, 0, 0] * cov[:, 2, 2])
    cov[:, 0, 2] = cov[:, 2, 0] = c
    return UncertainBoxes(boxes.mean, cov=cov)


def rate(fn, n: int, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return n / best


def rates_alternating(fns: dict, n: int, repeats: int = 15) -> dict:
    """Best-of-repeats rates [1/s] of several callables, run in turn so that load on the
    machine affects them alike: their ratios compare, single figures are noisy."""
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeats):
        for key, fn in fns.items():
            t = time.process_time()
            fn()
            best[key] = min(best[key], time.process_time() - t)
    return {key: n / b for key, b in best.items()}


def per_direction_hulls(boxes: UncertainBoxes, p: float):
    """The joint hulls through the general support path (cos and sin per direction, as
    coverage_level and the sampled method use it): the reference for the grid path."""
    psi = hull_directions(boxes.mean)
    verts = polygon_from_support(psi, joint_support(boxes.mean, boxes.cov,
                                                    np.full(len(boxes), p), psi))
    return Hulls.from_rings(verts, p, "joint", [p] * len(boxes), boxes)


def speed_table() -> None:
    print("\nSpeed (hulls per second of CPU time, best of repeats, this machine, one process)")
    boxes = random_boxes(1000)
    corr = correlated(boxes)
    few = boxes[:50]
    det = boxes[:200]
    r = rates_alternating({
        "joint": lambda: confidence_hulls(boxes, 0.95),
        "joint_corr": lambda: confidence_hulls(corr, 0.95),
        "reference": lambda: per_direction_hulls(boxes, 0.95),
    }, 1000)
    joint, joint_corr = r["joint"], r["joint_corr"]
    # sampled and joint on the same 200 detections, alternated
    r200 = rates_alternating({
        "sampled": lambda: confidence_hulls(det, 0.95, method="sampled"),
        "sampled_4000": lambda: confidence_hulls(det, 0.95, method="sampled", n_samples=4000),
        "joint": lambda: confidence_hulls(det, 0.95),
    }, len(det), repeats=3)
    paper = rate(lambda: confidence_hulls(few, 0.95, method="paper"), len(few))
    print(f"{'method':48s} {'hulls/s':>12s}")
    print(f"{'joint, 1000 objects, uncorrelated groups':48s} {joint:12.0f}")
    print(f"{'joint, 1000 objects, x-log l correlated':48s} {joint_corr:12.0f}")
    print(f"{'joint via per-direction support (reference)':48s} {r['reference']:12.0f}")
    print(f"{'paper, 50 objects, n_samples=10000':48s} {paper:12.1f}")
    print(f"{'joint, 200 detections (with sampled, alternated)':48s} {r200['joint']:12.0f}")
    n_default = sample_count(0.95, METHOD_OPTIONS[HullMethod.SAMPLED]["delta"])
    print(f"{f'sampled, 200 detections, default n = {n_default}':48s} "
          f"{r200['sampled']:12.1f}")
    print(f"{'sampled, 200 detections, n_samples=4000':48s} {r200['sampled_4000']:12.1f}")
    print(f"joint / 20000 target: {joint / 20_000:.1f}x (uncorrelated), "
          f"{joint_corr / 20_000:.1f}x (correlated); / 100000 goal: {joint / 100_000:.2f}x")
    print(f"joint grid path / per-direction reference: {joint / r['reference']:.2f}x")
    print(f"joint / paper speed ratio: {joint / paper:.0f}x (uncorrelated), "
          f"{joint_corr / paper:.0f}x (correlated)")
    print(f"sampled / 500 target: {r200['sampled'] / 500:.2f}x (goal 2000: "
          f"{r200['sampled'] / 2000:.2f}x); joint / sampled on the same 200: "
          f"{r200['joint'] / r200['sampled']:.0f}x; default n / n = 4000: "
          f"{r200['sampled'] / r200['sampled_4000']:.2f}x")
    print("targets: joint >= 20000 hulls/s (goal 100000), >= 50x paper; sampled >= 500 "
          "hulls/s on 200 detections (goal 2000)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--p", type=float, default=0.95)
    parser.add_argument("--n-fresh", type=int, default=20_000)
    parser.add_argument("--speed-only", action="store_true", help="skip the coverage table")
    args = parser.parse_args()
    if not args.speed_only:
        coverage_table(args.p, args.n_fresh)
    speed_table()


if __name__ == "__main__":
    main()

"""Planning-step collision checks and the tightness of the collision-probability bound.

A planning step: 30 objects predicted over 25 time steps (joint 95% hulls of
constant-velocity predictions, one ``Hulls`` batch per step), checked against 9
candidate ego trajectories. The same query runs through CollisionChecker (its default,
and each broadphase and narrowphase), a per-pair shapely loop and shapely's STRtree on
the same polygons; all must agree. Figures are medians of repeated runs in one
process and are printed as ratios.

Then the bound: over the placements of tests/test_probability.py (true collision
probability between 1e-3 and 0.5), the ratio of collision_probability_bound to the
Monte Carlo estimate.

Run: python benchmarks/bench_planning.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import shapely

from uncertain_objects import (
    CollisionChecker,
    UncertainBoxes,
    collision_probability_bound,
    confidence_hulls,
    predict,
    risk_bound,
)
from uncertain_objects.boxes import box_corners

N_OBJECTS, N_STEPS, DT = 30, 25, 0.2
ROUNDS = 25  # interleaved timing rounds of the planning table
LANES = np.array([-3.5, 0.0, 3.5])


def predictions(seed: int = 0) -> list[UncertainBoxes]:
    """Highway traffic on three lanes, predicted over the horizon (list over T)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-40.0, 120.0, N_OBJECTS)
    y = rng.choice(LANES, N_OBJECTS) + rng.normal(0.0, 0.2, N_OBJECTS)
    yaw = rng.normal(0.0, 0.03, N_OBJECTS)
    mean = np.column_stack([x, y, np.full(N_OBJECTS, np.log(4.5)),
                            np.full(N_OBJECTS, np.log(1.9)), np.sin(2 * yaw), np.cos(2 * yaw)])
    var = np.tile([0.09, 0.04, 0.004, 0.002, 0.003, 0.0005], (N_OBJECTS, 1))
    boxes = UncertainBoxes(mean, var=var)
    state_cov = np.tile(np.diag([0.09, 0.04, 0.5, 0.2]), (N_OBJECTS, 1, 1))
    velocity = np.column_stack([rng.uniform(18.0, 30.0, N_OBJECTS), np.zeros(N_OBJECTS)])
    return [predict(boxes, state_cov, t * DT, 0.5, velocity=velocity) for t in range(N_STEPS)]


def scene(seed: int = 0):
    """Hulls per step (list over T of 30 Hulls), ego footprints (9, T, 4, 2), predictions."""
    preds = predictions(seed)
    hulls = [confidence_hulls(pred, 0.95) for pred in preds]
    times = np.arange(N_STEPS) * DT
    egos = []
    for lane in LANES:
        for speed in (20.0, 25.0, 30.0):
            ys = lane * np.minimum(times / 2.0, 1.0)  # lane change over 2 s from lane 0
            egos.append(box_corners(speed * times, ys, 0.0, 4.5, 1.9))
    return hulls, np.array(egos), preds


def with_checker(hulls, egos, narrowphase="sat", broadphase="fcl"):
    checker = CollisionChecker(hulls, narrowphase=narrowphase, broadphase=broadphase)
    return checker.query_trajectories(egos).by_step


def with_shapely_loop(hulls, egos):
    polys = [[shapely.Polygon(h.vertices) for h in step] for step in hulls]
    out = np.zeros(egos.shape[:2], dtype=bool)
    for i in range(egos.shape[0]):
        for t in range(egos.shape[1]):
            e = shapely.Polygon(egos[i, t])
            out[i, t] = any(e.intersects(h) for h in polys[t])
    return out


def with_strtree(hulls, egos):
    out = np.zeros(egos.shape[:2], dtype=bool)
    for t, step in enumerate(hulls):
        tree = shapely.STRtree(shapely.polygons([h.vertices for h in step]))
        ego_t = shapely.polygons(egos[:, t])
        pairs = tree.query(ego_t, predicate="intersects")
        out[np.unique(pairs[0]), t] = True
    return out


def timed(fn, *args, repeat: int = 7) -> tuple[float, object]:
    runs = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn(*args)
        runs.append(time.perf_counter() - t0)
    return float(np.median(runs)), result


def interleaved(methods: dict, repeat: int = 9) -> tuple[dict, dict]:
    """Median time of each method, the methods run in turn in every round (so a change
    in machine load hits them alike), and each method's last result."""
    runs = {k: [] for k in methods}
    results = {}
    for _ in range(repeat):
        for name, fn in methods.items():
            t0 = time.perf_counter()
            results[name] = fn()
            runs[name].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in runs.items()}, results


def planning_table() -> None:
    hulls, egos, preds = scene()
    n_vertices = np.mean([len(h.vertices) for step in hulls for h in step])
    checker = CollisionChecker(hulls, broadphase="fcl")
    fcl_checker = CollisionChecker(hulls, narrowphase="fcl", broadphase="fcl")
    fcl_checker.query_trajectories(egos)
    methods = {
        "CollisionChecker on Hulls (default: sat, auto broadphase)":
            lambda: with_checker(hulls, egos, "sat", "auto"),
        "CollisionChecker (sat narrowphase, FCL tree): build + query":
            lambda: with_checker(hulls, egos, "sat", "fcl"),
        "  build only (hull proxies in the FCL tree)":
            lambda: CollisionChecker(hulls, broadphase="fcl"),
        "  query again (same checker)": lambda: checker.query_trajectories(egos).by_step,
        "CollisionChecker (fcl narrowphase, FCL tree): build + query":
            lambda: with_checker(hulls, egos, "fcl", "fcl"),
        "  query again (prisms cached)": lambda: fcl_checker.query_trajectories(egos).by_step,
        "CollisionChecker (sat narrowphase, numpy broadphase)":
            lambda: with_checker(hulls, egos, "sat", "numpy"),
        "CollisionChecker on a list of Hull per step (no Hulls batch)":
            lambda: with_checker([list(h) for h in hulls], egos),
        "shapely per-pair loop": lambda: with_shapely_loop(hulls, egos),
        "shapely STRtree per step": lambda: with_strtree(hulls, egos),
    }
    times, results = interleaved(methods, repeat=ROUNDS)
    default = "CollisionChecker on Hulls (default: sat, auto broadphase)"
    ref_checker = results[default]
    for name, res in results.items():
        if isinstance(res, np.ndarray) and not np.array_equal(ref_checker, res):
            raise SystemExit(f"{name} disagrees")
    layers = np.tile(np.arange(N_STEPS), len(egos))
    numpy_checker = CollisionChecker(hulls, broadphase="numpy")
    pairs = len(numpy_checker._aabb_pairs(egos.reshape(-1, 4, 2), layers)[0])
    print(f"planning step: {N_OBJECTS} objects x {N_STEPS} steps (joint 95% hulls, "
          f"{n_vertices:.0f} vertices on average) vs {egos.shape[0]} ego trajectories; "
          f"{pairs} broadphase candidate pairs; {int(ref_checker.sum())} of "
          f"{ref_checker.size} (trajectory, step) pairs blocked")
    t_ref = times[default]
    t_tree = times["shapely STRtree per step"]
    t_loop = times["shapely per-pair loop"]
    print(f"{f'method (median of {ROUNDS} interleaved rounds)':64s} {'ms':>8s} {'x default':>10s} "
          f"{'x STRtree':>10s}")
    for name, t in times.items():
        print(f"{name:64s} {t * 1e3:8.2f} {t / t_ref:10.2f} {t / t_tree:10.2f}")
    print(f"default CollisionChecker on a Hulls batch (build + query) takes "
          f"{t_ref / t_tree:.2f} of STRtree's time ({t_tree / t_ref:.2f}x as fast) and is "
          f"{t_loop / t_ref:.2f}x as fast as the per-pair loop")
    for i in (int(np.argmin(ref_checker.sum(axis=1))), int(np.argmax(ref_checker.sum(axis=1)))):
        t_risk, risk = timed(risk_bound, egos[i], preds, repeat=3)
        print(f"risk_bound of trajectory {i} ({int(ref_checker[i].sum())} blocked steps; "
              f"25 steps x 30 objects, swept): {t_risk * 1e3:.1f} ms, bound {risk:.3g}")


def tightness_table() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_probability import _bound_cases

    from uncertain_objects.probability import collision_probability_bounds

    cases = _bound_cases()
    egos = [c[0] for c in cases]
    objs = [c[1] for c in cases]
    est = np.array([c[2] / c[3] for c in cases])
    t0 = time.perf_counter()
    bounds = collision_probability_bounds(egos, objs)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    for e, o in zip(egos[:20], objs[:20]):
        collision_probability_bound(e, o)
    t_single = (time.perf_counter() - t0) / 20
    ratio = bounds / est
    print(f"\nbound tightness over {len(cases)} placements (MC estimate in [1e-3, 0.5], "
          f"40,000 samples each)")
    print(f"{'MC estimate range':22s} {'cases':>6s} {'median bound/MC':>16s} {'bound = 1':>10s}")
    for lo, hi in ((1e-3, 1e-2), (1e-2, 1e-1), (1e-1, 0.5), (1e-3, 0.5)):
        sel = (est >= lo) & (est <= hi)
        print(f"[{lo:g}, {hi:g}]{'':{22 - len(f'[{lo:g}, {hi:g}]')}s} {int(sel.sum()):6d} "
              f"{np.median(ratio[sel]):16.1f} {int((bounds[sel] >= 1.0).sum()):10d}")
    print(f"bound: {t_single * 1e3:.1f} ms per single call, "
          f"{t_batch / len(cases) * 1e3:.2f} ms per pair in one batch of {len(cases)}")


if __name__ == "__main__":
    planning_table()
    tightness_table()

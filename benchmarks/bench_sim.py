"""Closed-loop speed: simulated time over wall time per setting, and where the time goes.

Runs a few full-length episodes (highway-fast-v0, 30 s, 15 vehicles) per setting in one
process on one core and prints a table. The goal: noise mode >= 10x faster than
simulated time over the planner's lattice (``--lattice``). Detector mode (KITTI-sized
traffic, the bundled default detector, T=15, calibrated joint hulls) reports its
real-time factor and a second table splitting its perception into the lidar scan, the
grid map and the detector. Then noise mode with joint hulls on every scenario
(``--scenarios``), over the default candidates and over the lattice, and highway-env
stepping alone with and without its own observation (which the harness no longer
computes).

    python benchmarks/bench_sim.py [--episodes N] [--duration S] [--detector-episodes N]
        [--scenarios cruise,dense,...]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sim_harness.config import default_config, idm_peer, oracle_peer  # noqa: E402
from sim_harness.env_adapter import HighwayAdapter  # noqa: E402
from sim_harness.episode import STAGES, run_episode  # noqa: E402
from sim_harness.scenarios import SCENARIOS, get_scenario  # noqa: E402

DETECTOR_PARTS = ("scan", "gridmap", "detector")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--detector-episodes", type=int, default=1,
                    help="episodes of detector mode (0: skip it)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS),
                    help="scenarios of the per-scenario table (empty: skip it)")
    args = ap.parse_args()
    base = default_config()
    base = replace(base, env=replace(base.env, duration=args.duration))
    settings = [
        ("idm (env only)", idm_peer(base)),
        ("oracle/median", oracle_peer(base)),
        ("noise/median", replace(base, planner=replace(base.planner, hull="median"))),
        ("noise/joint p=0.95", base),
        ("  over the lattice", replace(base, planner=replace(base.planner, lattice=True))),
        ("  risk_bound top 1", replace(base, planner=replace(base.planner, risk_top_k=1))),
        ("  no risk_bound", replace(base, planner=replace(base.planner, risk_top_k=0))),
        ("noise/paper p=0.95", replace(base, planner=replace(base.planner, hull="paper"))),
    ]
    detector = replace(base, perception="detector",
                       env=replace(base.env, vehicle_size="kitti"),
                       planner=replace(base.planner, hull="calibrated"))
    if args.detector_episodes:
        settings.append(("detector/calibrated", detector))
    run_episode(replace(base, env=replace(base.env, duration=1.0)), 0)  # compile the QP
    print(f"{args.episodes} episodes of {args.duration:g} s per setting, one process\n")
    head = f"{'setting':<20} {'sim s':>7} {'wall s':>7} {'x real time':>11}  " + \
        " ".join(f"{s:>10}" for s in STAGES)
    print(head)
    print("-" * len(head))
    parts = {}
    for name, cfg in settings:
        sim = wall = 0.0
        stages = dict.fromkeys(STAGES + DETECTOR_PARTS, 0.0)
        n = args.detector_episodes if cfg.perception == "detector" else args.episodes
        for seed in range(n):
            t = time.perf_counter()
            res = run_episode(cfg, seed)
            wall += time.perf_counter() - t
            sim += (res.row["steps"] - 1) * cfg.env.dt
            for k, v in res.timings.items():
                stages[k] += v
        share = " ".join(f"{100 * stages[k] / wall:>9.0f}%" for k in STAGES)
        print(f"{name:<20} {sim:>7.1f} {wall:>7.2f} {sim / wall:>11.1f}  {share}")
        if cfg.perception == "detector":
            parts = {k: (stages[k], stages[k] / wall, sim) for k in DETECTOR_PARTS}
    print("\nstage columns: share of wall time; 'x real time' = simulated / wall seconds")
    if parts:
        frames = next(iter(parts.values()))[2] / base.env.dt
        print("\ndetector perception per frame (one frame per policy step):")
        for k, (sec, share, _) in parts.items():
            print(f"  {k:<9} {1000 * sec / frames:>7.1f} ms  {100 * share:>4.0f}% of wall time")
    names = [n for n in args.scenarios.split(",") if n]
    if names:
        print(f"\nnoise/joint p=0.95 per scenario ({args.episodes} episodes of "
              f"{args.duration:g} s):\n")
        print(head)
        print("-" * len(head))
        rows = [(name, lattice) for name in names for lattice in (False, True)]
        for name, lattice in rows:
            env = replace(get_scenario(name).env, duration=args.duration)
            cfg = replace(base, scenario=name, env=env,
                          planner=replace(base.planner, lattice=lattice))
            sim = wall = 0.0
            stages = dict.fromkeys(STAGES, 0.0)
            for seed in range(args.episodes):
                t = time.perf_counter()
                res = run_episode(cfg, seed)
                wall += time.perf_counter() - t
                sim += (res.row["steps"] - 1) * cfg.env.dt
                for k in STAGES:
                    stages[k] += res.timings[k]
            share = " ".join(f"{100 * stages[k] / wall:>9.0f}%" for k in STAGES)
            label = f"{name} lattice" if lattice else name
            print(f"{label:<20} {sim:>7.1f} {wall:>7.2f} {sim / wall:>11.1f}  {share}")
    print("\nhighway-env stepping alone (IDM ego), its observation computed or not:")
    walls = {}
    for observe in (True, False):
        adapter = HighwayAdapter(base.env, ego="idm", observe=observe)
        t = time.perf_counter()
        steps = 0
        for seed in range(args.episodes):
            adapter.reset(seed)
            while not adapter.done:
                adapter.step(None)
                steps += 1
        walls[observe] = time.perf_counter() - t
        adapter.close()
        print(f"  observation {'computed' if observe else 'skipped ':<9} {walls[observe]:>7.2f} s"
              f"  {1000 * walls[observe] / max(steps, 1):.2f} ms per policy step")
    print(f"  skipped / computed wall time: {walls[False] / walls[True]:.2f}")


if __name__ == "__main__":
    main()

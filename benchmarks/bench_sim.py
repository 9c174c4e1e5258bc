"""Closed-loop speed: simulated time over wall time per setting, and where the time goes.

Runs a few full-length episodes (highway-fast-v0, 30 s, 15 vehicles) per setting in one
process on one core and prints a table. The issue's goal: noise mode >= 10x faster than
simulated time. Detector mode is not wired into the harness yet, so it is not timed.

    python benchmarks/bench_sim.py [--episodes N] [--duration S]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sim_harness.config import default_config, idm_peer, oracle_peer  # noqa: E402
from sim_harness.episode import STAGES, run_episode  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()
    base = default_config()
    base = replace(base, env=replace(base.env, duration=args.duration))
    settings = [
        ("idm (env only)", idm_peer(base)),
        ("oracle/median", oracle_peer(base)),
        ("noise/median", replace(base, planner=replace(base.planner, hull="median"))),
        ("noise/joint p=0.95", base),
        ("  risk_bound top 1", replace(base, planner=replace(base.planner, risk_top_k=1))),
        ("  no risk_bound", replace(base, planner=replace(base.planner, risk_top_k=0))),
        ("noise/paper p=0.95", replace(base, planner=replace(base.planner, hull="paper"))),
    ]
    run_episode(replace(base, env=replace(base.env, duration=1.0)), 0)  # compile the QP
    print(f"{args.episodes} episodes of {args.duration:g} s per setting, one process\n")
    head = f"{'setting':<20} {'sim s':>7} {'wall s':>7} {'x real time':>11}  " + \
        " ".join(f"{s:>10}" for s in STAGES)
    print(head)
    print("-" * len(head))
    for name, cfg in settings:
        sim = wall = 0.0
        stages = dict.fromkeys(STAGES, 0.0)
        for seed in range(args.episodes):
            t = time.perf_counter()
            res = run_episode(cfg, seed)
            wall += time.perf_counter() - t
            sim += (res.row["steps"] - 1) * cfg.env.dt
            for k, v in res.timings.items():
                stages[k] += v
        share = " ".join(f"{100 * stages[k] / wall:>9.0f}%" for k in STAGES)
        print(f"{name:<20} {sim:>7.1f} {wall:>7.2f} {sim / wall:>11.1f}  {share}")
    print("\nstage columns: share of wall time; 'x real time' = simulated / wall seconds")


if __name__ == "__main__":
    main()

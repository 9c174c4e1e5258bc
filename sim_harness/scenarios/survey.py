"""Survey the scenarios: events per episode, achieved gaps and speeds, severity.

``python -m sim_harness.scenarios.survey --episodes 20`` drives every scenario (or
``--scenario NAME ...``) with one of the simple egos of
:mod:`sim_harness.scenarios.drive` on seeds ``0 .. N-1`` and prints, per scenario and
event kind, the events per episode, the quantiles of the achieved bumper gap and
relative speed, and the events followed by the ego's crash within 5 s. With the
``reference`` ego (oracle, latency-free IDM braking, no lane changes) the crash share
measures how survivable the scripted events are at all (docs/design.md, "scenarios").
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from sim_harness.scenarios import SCENARIOS, get_scenario
from sim_harness.scenarios.drive import EGOS, drive


def survey(names: Sequence[str], seeds: Sequence[int], ego: str = "reference",
           window_s: float = 5.0) -> dict:
    """Per scenario and event kind: counts, gap and relative-speed quantiles, crashes."""
    out = {}
    for name in names:
        cfg = get_scenario(name)
        by_kind: dict[str, list] = defaultdict(list)
        crashes = event_crashes = 0
        t0 = time.perf_counter()
        for seed in seeds:
            res = drive(cfg, int(seed), ego=ego)
            crashes += int(res.crashed)
            event_crashes += res.event_collisions(window_s)
            for e in res.events:
                by_kind[f"{e.kind}{'' if e.scripted else ' (observed)'}"].append(e)
        summary = {"episodes": len(seeds), "crashes": crashes,
                   "scripted_event_crashes": event_crashes,
                   "wall_s": time.perf_counter() - t0, "kinds": {}}
        for kind, events in sorted(by_kind.items()):
            gap = np.array([e.gap for e in events])
            rel = np.array([e.relative_speed for e in events])
            summary["kinds"][kind] = {
                "events": len(events), "per_episode": len(events) / len(seeds),
                "completed": int(sum(e.completed for e in events)),
                "cleared": int(sum(e.cleared for e in events)),
                "gap_q": np.quantile(gap, [0.0, 0.25, 0.5, 0.75, 1.0]).round(2).tolist(),
                "rel_speed_q": np.quantile(rel, [0.0, 0.25, 0.5, 0.75, 1.0]).round(2).tolist(),
            }
        out[name] = summary
    return out


def main(argv: Sequence[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m sim_harness.scenarios.survey",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--ego", default="reference", choices=list(EGOS))
    ap.add_argument("--json", help="also write the survey here")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    result = survey(args.scenario, range(args.episodes), args.ego)
    for name, s in result.items():
        print(f"{name}: {s['episodes']} episodes, ego {args.ego}: {s['crashes']} crashed, "
              f"{s['scripted_event_crashes']} within 5 s of a scripted event "
              f"({s['wall_s']:.0f} s wall)")
        for kind, k in s["kinds"].items():
            print(f"  {kind}: {k['events']} ({k['per_episode']:.2f}/episode, "
                  f"{k['completed']} completed, {k['cleared']} vehicles cleared); gap "
                  f"min/q1/median/q3/max {k['gap_q']} m; relative speed {k['rel_speed_q']} m/s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()

"""How tight the collision-probability bound is, and how large the joint hull.

1. The bound over the placements of tests/test_probability.py (``_bound_cases``: seed
   64, ego boxes placed where the Monte Carlo probability of 40,000 footprints is in
   [1e-3, 0.5]): the median of bound / Monte Carlo overall and per probability band, for
   the equal split (``split="equal"``, the joint hull's own) and for the split chosen
   per pair (``split="best"``, the default; ``uncertain_objects.bound_split``), with
   the time per pair of each (CPU time, one batch).
2. The joint hull's area at p = 0.95 over the footprint's area at the mean parameters
   (``exp(mu_l + mu_w)``), median over the 15 catalogue objects with variance and over
   200 detector-like objects (``bench_hulls.random_boxes``), for the equal split, the
   area split (``split="area"``) and, for comparison, the sampled hull.

Run: python benchmarks/bound_tightness.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_hulls import random_boxes  # noqa: E402
from catalogue import CATALOGUE  # noqa: E402
from test_probability import _bound_cases  # noqa: E402

from uncertain_objects import UncertainBoxes, confidence_hulls  # noqa: E402
from uncertain_objects.probability import collision_probability_bounds  # noqa: E402

BANDS = ((1e-3, 1e-2), (1e-2, 1e-1), (1e-1, 0.5), (1e-3, 0.5))


def tightness() -> None:
    cases = _bound_cases()
    egos = [c[0] for c in cases]
    objs = [c[1] for c in cases]
    est = np.array([c[2] / c[3] for c in cases])
    bounds, times = {}, {}
    for split in ("equal", "best"):
        t = time.process_time()
        bounds[split] = collision_probability_bounds(egos, objs, split=split)
        times[split] = (time.process_time() - t) / len(cases)
    print(f"bound / Monte Carlo over {len(cases)} placements (40,000 samples each)")
    print(f"{'MC estimate range':18s} {'cases':>6s} {'equal split':>12s} {'best split':>12s} "
          f"{'bound = 1 (eq/best)':>20s}")
    for lo, hi in BANDS:
        sel = (est >= lo) & (est <= hi)
        ones = "/".join(str(int((bounds[s][sel] >= 1.0).sum())) for s in ("equal", "best"))
        print(f"{f'[{lo:g}, {hi:g}]':18s} {int(sel.sum()):6d} "
              f"{np.median(bounds['equal'][sel] / est[sel]):12.2f} "
              f"{np.median(bounds['best'][sel] / est[sel]):12.2f} {ones:>20s}")
    print(f"best <= equal on {int((bounds['best'] <= bounds['equal']).sum())} of {len(cases)}; "
          f"CPU time per pair in one batch: equal {times['equal'] * 1e3:.2f} ms, "
          f"best {times['best'] * 1e3:.2f} ms")


def areas() -> None:
    print("\njoint hull area at p = 0.95 over the footprint's area at the mean parameters "
          "(median over the objects)")
    cat = UncertainBoxes.from_list([b for b in CATALOGUE.values() if np.trace(b.cov) > 0])
    sets = {"catalogue (15 with variance)": cat, "detector-like (200)": random_boxes(200)}
    print(f"{'objects':30s} {'joint equal':>12s} {'joint area':>12s} {'sampled':>12s} "
          f"{'area/equal':>11s}")
    for label, boxes in sets.items():
        base = np.exp(boxes.mean[:, 2] + boxes.mean[:, 3])
        got = {}
        for key, method, opts in (("equal", "joint", {}), ("area", "joint", {"split": "area"}),
                                  ("sampled", "sampled", {})):
            got[key] = np.array([h.area for h in confidence_hulls(boxes, 0.95, method,
                                                                  **opts)])
        print(f"{label:30s} {np.median(got['equal'] / base):12.2f} "
              f"{np.median(got['area'] / base):12.2f} {np.median(got['sampled'] / base):12.2f} "
              f"{np.median(got['area'] / got['equal']):11.3f}")


if __name__ == "__main__":
    tightness()
    areas()

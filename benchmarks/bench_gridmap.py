"""Time build_gridmap on the real KITTI fixture scans against the 100 ms target (goal
50 ms) for the default front-view spec, plus the other configurations.

Run: python benchmarks/bench_gridmap.py
"""

from __future__ import annotations

import time
from pathlib import Path

from detector.gridmap import GridSpec, build_gridmap
from detector.kitti import read_velodyne

TRAIN = Path(__file__).resolve().parents[1] / "tests" / "data" / "kitti" / "training"
TARGET_MS = 100.0
GOAL_MS = 50.0


def best_ms(points, spec, repeats=15):
    build_gridmap(points, spec)  # warm the per-spec lookup cache
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        build_gridmap(points, spec)
        times.append(time.perf_counter() - t)
    times.sort()
    return 1000 * times[0], 1000 * times[len(times) // 2]


def main() -> None:
    specs = {
        "default (front view, flat)": GridSpec(),
        "front view, plane fit": GridSpec(ground="plane"),
        "front view, + free space": GridSpec(free_space=True),
        "surround 640x640": GridSpec.surround(),
    }
    print(f"{'scan':8} {'points':>7}  {'spec':28} {'best ms':>8} {'median ms':>9} "
          f"{'/100ms':>7} {'/50ms':>6}")
    for fid in ("000000", "000001"):
        pts = read_velodyne(TRAIN / "velodyne" / f"{fid}.bin")
        for name, spec in specs.items():
            best, med = best_ms(pts, spec)
            print(f"{fid:8} {len(pts):7d}  {name:28} {best:8.1f} {med:9.1f} "
                  f"{med / TARGET_MS:7.2f} {med / GOAL_MS:6.2f}")


if __name__ == "__main__":
    main()

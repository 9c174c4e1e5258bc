"""Speed of the synthetic lidar generator and a comparison of its scans with the real
KITTI fixture scans (tests/data/kitti).

Run: ``python benchmarks/bench_synth.py [--frames N]``. Prints frames/s for the default
(HDL-64E-like) and fast sensors, wall-clock and per CPU second, with the ratio to the
targets (2 and 5 frames/s on one core, full frame: scene, scan, labels, files), then a
table of scan statistics: point count, points per ring, range and reflectance
distributions, zero-reflectance share by range, and height above ground; then the
clutter of the real scans against the simulator's clutter styles (``first``, the
bundled datasets', and ``dense``): the share of occupied grid cells more than 0.3 m
above the ground and the mean reflectance of those returns (:func:`clutter_stats`).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from detector.gridmap import GridSpec, fit_ground_plane  # noqa: E402
from detector.kitti import (  # noqa: E402
    objects_to_velo_boxes,
    points_in_boxes,
    read_calib,
    read_labels,
    read_velodyne,
)
from detector.synth.lidar import LidarConfig, LidarSimulator  # noqa: E402
from detector.synth.scenes import Scene, random_scene  # noqa: E402
from detector.synth.writer import frame_rng, write_frame  # noqa: E402

FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "data" / "kitti" / "training"
TARGETS = {False: 2.0, True: 5.0}


def rings(points: np.ndarray) -> np.ndarray:
    """Ring index of each point of a KITTI-ordered scan (a new ring where the azimuth
    wraps from +pi to -pi)."""
    az = np.arctan2(points[:, 1], points[:, 0])
    jump = np.r_[False, np.diff(az) < -np.pi]
    return np.cumsum(jump)


def stats(points: np.ndarray) -> dict:
    x, y, z, r = points.T.astype(np.float64)
    rng = np.linalg.norm(points[:, :3], axis=1)
    el = np.degrees(np.arctan2(z, np.hypot(x, y)))
    near = (rng > 4) & (rng < 20)
    out = {
        "points": len(points),
        "elev max/min [deg]": f"{el.max():.1f}/{el.min():.1f}",
        "range p10/p50/p90 [m]": "/".join(f"{v:.1f}" for v in np.percentile(rng, [10, 50, 90])),
        "share beyond 40 m": f"{np.mean(rng > 40):.3f}",
        "refl p25/p50/p75": "/".join(f"{v:.2f}" for v in np.percentile(r, [25, 50, 75])),
        "refl=0 share 0-20 m": f"{np.mean(r[rng < 20] == 0):.2f}",
        "refl=0 share 40-80 m": f"{np.mean(r[(rng > 40) & (rng < 80)] == 0):.2f}",
        "refl p50 ground 4-20 m": f"{np.median(r[near & (z < -1.5)]):.2f}",
        "share z > -1.2 m": f"{np.mean(z > -1.2):.2f}",
        "share z > 0.5 m": f"{np.mean(z > 0.5):.3f}",
    }
    return out


def clutter_stats(points: np.ndarray, above: float = 0.3) -> tuple[float, float]:
    """(share, reflectance) of a scan on the detector's front grid (0.16 m cells,
    x 0-51.2 m, |y| < 25.6 m, heights over the fitted ground plane below 3 m): the share
    of occupied cells whose highest return lies more than ``above`` [m] above the
    ground, and the mean reflectance of the returns that do."""
    spec = GridSpec(ground="plane")
    p = np.asarray(points, dtype=np.float64)
    a, b, c = fit_ground_plane(p, spec) or (0.0, 0.0, spec.ground_z)
    h = p[:, 2] - (a * p[:, 0] + b * p[:, 1] + c)
    (x0, x1), (y0, y1) = spec.x_range, spec.y_range
    m = (p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1) & (h < spec.z_max)
    i = ((p[m, 0] - x0) / spec.cell_size).astype(np.int64)
    j = ((p[m, 1] - y0) / spec.cell_size).astype(np.int64)
    cells, inv = np.unique(i * spec.shape[1] + j, return_inverse=True)
    top = np.full(len(cells), -np.inf)
    np.maximum.at(top, inv, h[m])
    return float(np.mean(top > above)), float(np.mean(p[m][h[m] > above, 3]))


def clutter_table(frames: int) -> None:
    """Clutter share and reflectance: each real fixture scan, and the mean (min-max)
    over ``frames`` seeded synthetic scans per profile and clutter style."""
    print()
    print(f"{'scans':26s} {'cells > 0.3 m [%]':>22s} {'their reflectance':>22s}")
    for f in sorted((FIXTURES / "velodyne").glob("*.bin")):
        share, refl = clutter_stats(read_velodyne(f))
        print(f"{'real ' + f.stem:26s} {100 * share:22.1f} {refl:22.3f}")
    sim = LidarSimulator(LidarConfig())
    for profile in ("urban", "highway"):
        for style in ("first", "dense"):
            rows = []
            for i in range(frames):
                rng = frame_rng(7, i)
                rows.append(clutter_stats(sim.cast(random_scene(rng, profile, style),
                                                   rng).points))
            sh, rf = np.asarray(rows).T
            print(f"{'synth ' + profile + ' ' + style:26s} "
                  f"{f'{100 * sh.mean():.1f} ({100 * sh.min():.0f}-{100 * sh.max():.0f})':>22s} "
                  f"{f'{rf.mean():.3f} ({rf.min():.2f}-{rf.max():.2f})':>22s}")


def ring_counts(points, beam=None):
    ring = rings(points) if beam is None else beam
    c = np.bincount(ring)
    return f"{np.median(c):.0f} (p10 {np.percentile(c, 10):.0f}, max {c.max()})"


def speed(frames: int, fast: bool, out: Path) -> tuple[float, float]:
    """Frames per wall-clock second and per CPU second of this process (the second is
    the one-core rate even when other jobs share the machine)."""
    t, c = time.perf_counter(), time.process_time()
    for i in range(frames):
        write_frame(out, 0, i, "mixed", fast)
    return frames / (time.perf_counter() - t), frames / (time.process_time() - c)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--clutter-frames", type=int, default=8,
                    help="synthetic scans per profile and clutter style in the clutter table")
    ap.add_argument("--only-clutter", action="store_true",
                    help="print the clutter table only (no speed or scan statistics)")
    args = ap.parse_args()
    if args.only_clutter:
        clutter_table(args.clutter_frames)
        return
    print(f"{'sensor':10s} {'frames/s':>9s} {'per CPU s':>10s} {'target':>7s} {'ratio':>6s}")
    with tempfile.TemporaryDirectory() as tmp:
        for fast in (False, True):
            fps, cps = speed(args.frames, fast, Path(tmp) / str(fast))
            print(f"{'fast' if fast else 'default':10s} {fps:9.2f} {cps:10.2f} "
                  f"{TARGETS[fast]:7.1f} {cps / TARGETS[fast]:6.2f}")
    print(f"(ratio = frames per CPU second / target; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores)")

    cols = {}
    for f in sorted((FIXTURES / "velodyne").glob("*.bin")):
        pts = read_velodyne(f)
        cols[f"real {f.stem}"] = {**stats(pts), "points per ring": ring_counts(pts)}
    sim = LidarSimulator(LidarConfig())
    for profile in ("urban", "highway"):
        all_stats = []
        for i in range(4):
            rng = frame_rng(7, i)
            res = sim.cast(random_scene(rng, profile), rng)
            all_stats.append({**stats(res.points),
                              "points per ring": ring_counts(res.points, res.beam)})
        cols[f"synth {profile} #0"] = all_stats[0]
        cols[f"synth {profile} #1"] = all_stats[1]
    keys = list(next(iter(cols.values())))
    w = 20
    print()
    print(f"{'statistic':24s}" + "".join(f"{k:>{w}s}" for k in cols))
    for k in keys:
        print(f"{k:24s}" + "".join(f"{str(c[k]):>{w}s}" for c in cols.values()))
    object_points()
    clutter_table(args.clutter_frames)


def object_points() -> None:
    """Points on each unoccluded real fixture object against the same box scanned alone
    by the simulator (default sensor, mean over 5 seeds: shapes, paint, sensor draws)."""
    print()
    print(f"{'frame':7s} {'class':11s} {'range [m]':>9s} {'real pts':>9s} {'synth pts':>10s}"
          f" {'ratio':>6s}")
    sim = LidarSimulator(LidarConfig())
    for f in sorted((FIXTURES / "label_2").glob("*.txt")):
        calib = read_calib(FIXTURES / "calib" / f.name)
        objs = [o for o in read_labels(f) if o.type in ("Car", "Van", "Pedestrian", "Cyclist")
                and o.occluded == 0]
        if not objs:
            continue
        boxes = objects_to_velo_boxes(objs, calib)
        pts = read_velodyne(FIXTURES / "velodyne" / f"{f.stem}.bin")
        real = points_in_boxes(pts, boxes).sum(axis=1)
        for k, o in enumerate(objs):
            counts = []
            for seed in range(5):
                scene = Scene.from_boxes(boxes[k:k + 1], [o.type], rng=seed)
                res = sim.cast(scene, np.random.default_rng(seed))
                counts.append(res.n_points[0])
            syn = float(np.mean(counts))
            print(f"{f.stem:7s} {o.type:11s} {np.hypot(*boxes[k, :2]):9.1f} {real[k]:9d} "
                  f"{syn:10.1f} {syn / max(real[k], 1):6.2f}")


if __name__ == "__main__":
    main()

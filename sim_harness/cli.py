"""``uncertain-objects sim``: closed-loop episodes and sweeps.

``uncertain-objects sim --episodes N --perception noise --hull joint --p 0.95 --out DIR``
runs one setting (plus the oracle and IDM peers); ``uncertain-objects sim sweep
--hull median,paper,joint --p 0.5,0.9,0.95,0.99 --miscalibration 1,2 ...`` runs every
combination on the same seeds. Both write ``episodes.csv``, ``summary.json``,
``timings.csv``, ``report.md`` and ``pareto.png`` to ``--out``. This module imports
only light modules at import time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uncertain_objects.cli import Command, CommandError


def _list(kind):
    def parse(text: str):
        try:
            return [kind(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated list, got {text!r}") from None
    return parse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", nargs="?", choices=("run", "sweep"), default="run",
                   help="run: one setting (default); sweep: every combination of the lists")
    p.add_argument("--episodes", type=int, default=10, help="episodes per setting")
    p.add_argument("--perception", default="noise", choices=("oracle", "noise", "detector"))
    p.add_argument("--hull", type=_list(str), default=["joint"],
                   help="median | paper | joint | sampled | calibrated (sweep: a list)")
    p.add_argument("--p", type=_list(float), default=[0.95], help="hull level(s)")
    p.add_argument("--miscalibration", type=_list(float), default=[1.0],
                   help="real noise std over reported std (sweep: a list)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--out", type=Path, default=Path("sim_out"))
    p.add_argument("--video", action="store_true", help="write a GIF of the first episode")
    p.add_argument("--faults", action="store_true", help="inject perception/tracker faults")
    p.add_argument("--backend", default="process", choices=("process", "ray"))
    p.add_argument("--workers", type=int, default=1, help="processes (or local Ray CPUs)")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--no-peers", action="store_true", help="skip the oracle and IDM peers")
    p.add_argument("--env-id", default="highway-fast-v0", choices=("highway-fast-v0",
                                                                   "highway-v0"))
    p.add_argument("--duration", type=float, default=30.0, help="episode length [s]")
    p.add_argument("--vehicles", type=int, default=15)
    p.add_argument("--lanes", type=int, default=3)
    p.add_argument("--density", type=float, default=1.0)
    p.add_argument("--policy-frequency", type=int, default=5, help="[Hz]")
    p.add_argument("--vehicle-size", default=None, choices=("highway-env", "kitti"),
                   help="other vehicles' sizes: highway-env's 5 x 2 m, or KITTI car sizes "
                   "(default: kitti with detector perception, else highway-env)")
    p.add_argument("--detector-model", default=None,
                   help="detector perception: registry key or checkpoint (default: the "
                   "bundled default with its calibration)")
    p.add_argument("--passes", type=int, default=15, help="detector perception: MC passes T")
    p.add_argument("--min-score", type=float, default=0.5,
                   help="detector perception: detections below this score are dropped")
    p.add_argument("--lidar", default="default", choices=("default", "fast"),
                   help="detector perception: the training sensor or a quicker 32-beam one")
    p.add_argument("--risk-top-k", type=int, default=3,
                   help="safe candidates scored with risk_bound (0: none, 1: report only, "
                   "default 3)")
    p.add_argument("--resume", action="store_true",
                   help="keep the episodes already in OUT/journal.jsonl and run only the "
                   "missing ones (without it the journal starts afresh)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _base_config(args: argparse.Namespace):
    from dataclasses import replace

    from sim_harness.config import DetectorSettings, EnvConfig, FaultConfig, default_config

    base = default_config()
    sim_f = max(args.policy_frequency, 5)
    sim_f += (-sim_f) % args.policy_frequency
    size = args.vehicle_size or ("kitti" if args.perception == "detector" else "highway-env")
    try:
        env = EnvConfig(env_id=args.env_id, lanes=args.lanes, vehicles=args.vehicles,
                        density=args.density, duration=args.duration,
                        policy_frequency=args.policy_frequency, simulation_frequency=sim_f,
                        vehicle_size=size)
        detector = DetectorSettings(model=args.detector_model, passes=args.passes,
                                    min_score=args.min_score, lidar=args.lidar)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    faults = FaultConfig.standard() if args.faults else FaultConfig()
    planner = replace(base.planner, risk_top_k=args.risk_top_k)
    return replace(base, env=env, faults=faults, perception=args.perception, planner=planner,
                   detector=detector)


def run(args: argparse.Namespace) -> int:
    from sim_harness.hulls import HullUnavailable, check_hull_method
    from sim_harness.perception import PerceptionUnavailable, make_perception
    from sim_harness.sweep import build_settings, run_sweep, write_outputs

    if args.action == "run" and (len(args.hull) != 1 or len(args.p) != 1
                                 or len(args.miscalibration) != 1):
        raise CommandError("sim runs one setting: give one --hull, --p and --miscalibration "
                           "(or use 'sim sweep')")
    if args.episodes < 1:
        raise CommandError(f"--episodes must be >= 1, got {args.episodes}")
    base = _base_config(args)
    settings = build_settings(base, args.hull, args.p, args.miscalibration,
                              peers=not args.no_peers)
    try:
        for s in settings:
            check_hull_method(s.planner.hull, s.perception)
        make_perception(base)
    except (HullUnavailable, PerceptionUnavailable) as exc:
        raise CommandError(str(exc)) from None
    seeds = list(range(args.seed, args.seed + args.episodes))
    journal = args.out / "journal.jsonl"
    if not args.resume:
        journal.unlink(missing_ok=True)
    rows, timings = run_sweep(settings, seeds, backend=args.backend, workers=args.workers,
                              progress=not args.no_progress, ray_address=args.ray_address,
                              journal=journal)
    summary = write_outputs(args.out, rows, timings)
    if args.video:
        from sim_harness.video import write_video

        path = write_video(settings[0], seeds[0], args.out / "episode.gif")
        print(f"video: {path}")
    for s in summary["settings"]:
        prog = s["progress_vs_oracle"]
        prog_txt = "-" if prog is None else f"{prog:.3f}"
        print(f"{s['setting']:<40} collisions {s['collisions']}/{s['episodes']}  "
              f"progress vs oracle {prog_txt}")
    print(f"wrote {args.out}/episodes.csv, summary.json, report.md, pareto.png")
    return 0


COMMAND = Command(name="sim", help="closed-loop highway-env episodes and sweeps",
                  add_arguments=add_arguments, run=run, extra="sim")

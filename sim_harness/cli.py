"""``uncertain-objects sim``: closed-loop episodes and sweeps.

``uncertain-objects sim --episodes N --perception noise --hull joint --p 0.95 --out DIR``
runs one setting (plus the oracle and IDM peers); ``uncertain-objects sim sweep
--hull median,paper,joint --p 0.5,0.9,0.95,0.99 --miscalibration 1,2 ...`` runs every
combination on the same seeds, on every ``--scenario`` (default ``cruise``) and
``--latency``. Both write ``episodes.csv``, ``events.csv``, ``summary.json``,
``timings.csv``, ``report.md``, ``pareto.png`` and ``conflicts.png`` to ``--out``. This
module imports only light modules at import time.
"""

from __future__ import annotations

import argparse

from uncertain_objects.cli import Command, CommandError
from uncertain_objects.cli_errors import check_tcp_reachable, float_in, int_at_least, output_dir


def _list(kind):
    def parse(text: str):
        try:
            return [kind(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated list, got {text!r}") from None
    return parse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", nargs="?", choices=("run", "sweep", "horizon"), default="run",
                   help="run: one setting (default); sweep: every combination of the lists; "
                   "horizon: held-out coverage of each --hull's forecast hulls per horizon "
                   "step (the calibrated hull fitted on other held-out episodes), "
                   "--episodes scored")
    p.add_argument("--scenario", type=_list(str), default=["cruise"],
                   help="cruise | dense | cut_in | braking_lead | aggressive (a list: every "
                   "setting runs on each; the scene options below default to the "
                   "scenario's own)")
    p.add_argument("--episodes", type=int_at_least(1), default=10,
                   help="episodes per setting (the peers run as many)")
    p.add_argument("--fit-episodes", type=int_at_least(1), default=None,
                   help="sim horizon: held-out episodes the calibrated hull is fitted on "
                   "(default: 3 in noise mode, 32 with the detector)")
    p.add_argument("--perception", default="noise", choices=("oracle", "noise", "detector"),
                   help="oracle: true boxes; noise: Gaussian noise, misses, false positives; "
                   "detector: the bundled lidar detector on simulated scans")
    p.add_argument("--hull", type=_list(str), default=["joint"],
                   help="median | paper | joint | sampled | calibrated (sweep: a list)")
    p.add_argument("--p", type=_list(float), default=[0.95], help="hull level(s)")
    p.add_argument("--miscalibration", type=_list(float), default=[1.0],
                   help="real noise std over reported std (sweep: a list)")
    p.add_argument("--latency", type=_list(float), default=[0.0],
                   help="age of every perception frame [s], in [0, 1) (e.g. 0.1-0.3; sweep: "
                   "a list; the oracle and IDM peers have none)")
    p.add_argument("--seed", type=int_at_least(0, 2**31 - 1), default=0,
                   help="first episode seed; episodes use seed, seed+1, ...")
    p.add_argument("--out", type=output_dir, default="sim_out",
                   help="output folder (episodes.csv, events.csv, summary.json, report.md, "
                   "pareto.png, conflicts.png, journal.jsonl)")
    p.add_argument("--video", action="store_true",
                   help="write OUT/episode.gif of the first episode, one frame per policy step")
    p.add_argument("--fps", type=float_in(0.5, 100.0), default=None,
                   help="frames per second of the GIF (default: the policy frequency, so "
                   "the GIF plays in real time)")
    p.add_argument("--faults", action="store_true", help="inject perception/tracker faults")
    p.add_argument("--backend", default="process", choices=("process", "ray"),
                   help="process: a local process pool; ray: one Ray task per episode")
    p.add_argument("--workers", type=int_at_least(1), default=1,
                   help="parallel processes (or local Ray CPUs)")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--no-peers", action="store_true", help="skip the oracle and IDM peers")
    p.add_argument("--env-id", default="highway-fast-v0", choices=("highway-fast-v0",
                                                                   "highway-v0"),
                   help="highway-env environment")
    p.add_argument("--duration", type=float_in(0.0, 3600.0, lo_open=True), default=30.0,
                   help="episode length [s]")
    p.add_argument("--vehicles", type=int_at_least(0), default=None,
                   help="other vehicles on the road (default: the scenario's)")
    p.add_argument("--lanes", type=int_at_least(1), default=None,
                   help="lanes of the highway (default: the scenario's)")
    p.add_argument("--density", type=float_in(0.0, 100.0, lo_open=True), default=None,
                   help="highway-env's vehicle density factor (default: the scenario's)")
    p.add_argument("--policy-frequency", type=int_at_least(1), default=5,
                   help="planning steps per second [Hz]")
    p.add_argument("--vehicle-size", default=None, choices=("highway-env", "kitti"),
                   help="other vehicles' sizes: highway-env's 5 x 2 m, or KITTI car sizes "
                   "(default: kitti with detector perception, else highway-env)")
    p.add_argument("--detector-model", default=None,
                   help="detector perception: registry key or checkpoint (default: the "
                   "bundled default with its calibration)")
    p.add_argument("--passes", type=int_at_least(1), default=15,
                   help="detector perception: MC passes T")
    p.add_argument("--min-score", type=float, default=0.5,
                   help="detector perception: detections below this score are dropped")
    p.add_argument("--lidar", default="default", choices=("default", "fast"),
                   help="detector perception: the training sensor or a quicker 32-beam one")
    p.add_argument("--forecast", default="constant",
                   help="track forecast over the horizon: constant (the tracker's white-noise "
                   "acceleration, q = 0.5 on both axes), fitted (the bundled fit of each "
                   "scenario's traffic: longitudinal and lateral noise apart, with lane "
                   "changes) or the path of a fit written by python -m "
                   "sim_harness.forecast_fit")
    p.add_argument("--risk-allocation", default="uniform", choices=("uniform", "linear"),
                   help="the plan's miss budget over the horizon: uniform (level p at every "
                   "check step) or linear (near steps higher levels, far steps lower, "
                   "the same total)")
    p.add_argument("--hard-horizon", type=float_in(0.0, 60.0, lo_open=True), default=None,
                   help="conflicts up to this time ahead block a candidate [s]; later ones "
                   "cost progress (default: the whole horizon)")
    p.add_argument("--contingency", type=float_in(0.0, 60.0, lo_open=True), default=None,
                   metavar="S", help="check each candidate as driven for S seconds, then "
                   "braking at full deceleration, and score it by its own progress "
                   "(contingency checks; default: check it as planned over the horizon)")
    p.add_argument("--brake-max", type=float_in(0.0, 8.0, lo_open=True), default=5.0,
                   metavar="A", help="the planner's full deceleration [m/s^2] (hard stops, "
                   "contingency fallbacks, emergencies; at most the actuator's 8; default 5)")
    p.add_argument("--fallback-brake", type=float_in(0.0, 8.0, lo_open=True), default=None,
                   metavar="A", help="with --contingency: the fallbacks' deceleration [m/s^2], "
                   "at most --brake-max (default: --brake-max); below it the hard stop and the "
                   "emergency keep the rest in reserve")
    p.add_argument("--standstill-gap", type=float_in(0.0, 20.0), default=0.0, metavar="M",
                   help="the checked ego footprint reaches M metres further ahead, so the "
                   "ego stops at least that far behind a hull (default 0)")
    p.add_argument("--standstill-gap-speed", type=float_in(0.0, 100.0, lo_open=True),
                   default=float("inf"), metavar="V", help="the standstill gap shrinks "
                   "linearly to none at V m/s (default: the full gap at every speed)")
    p.add_argument("--lead-brake", type=float_in(0.0, 15.0, lo_open=True), default=None,
                   metavar="A", help="with --contingency: check the fallbacks against every "
                   "other vehicle braking at up to A m/s^2 from now to standstill (each "
                   "hull stretched back by the distance it would fall short of its "
                   "forecast; default: the forecast as it is)")
    p.add_argument("--forward-only", action="store_true",
                   help="clip each object's later hulls to ahead of the rear of its hull "
                   "now (vehicles never reverse)")
    p.add_argument("--lattice", action="store_true",
                   help="plan over the finer lattice: target speeds every 1 m/s, lane "
                   "changes over 3, 4 and 5 s, an IDM follower (default: -5, 0, +5 m/s "
                   "in each lane)")
    p.add_argument("--lane-value", type=float_in(0.0, 60.0), default=0.0, metavar="S",
                   help="also score each candidate by the distance it could cover in its "
                   "target lane in S seconds after the horizon, up to the lane's nearest "
                   "lead (default 0: progress within the horizon only)")
    p.add_argument("--lateral-noise", type=float_in(0.0, 100.0, lo_open=True), default=None,
                   help="the tracker's process noise across the road [m^2/s^3] (default: "
                   "the same as along it, 0.5)")
    p.add_argument("--maneuver-lateral-noise", type=float_in(0.0, 1e4, lo_open=True),
                   default=None,
                   help="the tracker's maneuver pass across the road [m^2/s^3] (default: "
                   "the filter's own): a track that a lane change takes out of the gate "
                   "is offered its detection again at this density")
    p.add_argument("--tentative-checks", action="store_true",
                   help="the planner also checks against tentative tracks with two hits "
                   "and replans when one appears")
    p.add_argument("--forecast-model", default="mixture", choices=("mixture", "lane_keep",
                                                                     "quantile"),
                   help="error model of a fitted forecast: mixture (lateral lane-change "
                   "mode moment-matched, default), lane_keep (lane keeping only: lane "
                   "changes are left to the hull's level) or quantile")
    p.add_argument("--calibrate-detections", action="store_true",
                   help="the calibrated hull method also calibrates the detections' "
                   "covariances before the tracker")
    p.add_argument("--lane-forecast", action="store_true",
                   help="the forecast's lateral mean stops at the lane centre a track "
                   "moves towards")
    p.add_argument("--braking-forecast", action="store_true",
                   help="forecast a track braking harder than 2 m/s^2 at its estimated "
                   "deceleration down to standstill, not at constant velocity")
    p.add_argument("--ignore-beside", action="store_true",
                   help="conflicts with a vehicle beside the ego that every candidate has "
                   "(braking cannot avoid them) do not block")
    p.add_argument("--calibration-scenario", default=None,
                   help="the scenario whose traffic the calibrated hull's horizon "
                   "calibration drives, on each setting's scene (e.g. cruise: calibrated "
                   "on nominal traffic, the hazards met only in the episodes; default: "
                   "each setting's own scenario)")
    p.add_argument("--calibrate-per-axis", action="store_true",
                   help="the calibrated hull's calibrations fit one position variance "
                   "scale along the road and one across it (default: one for both)")
    p.add_argument("--risk-top-k", type=int, default=3,
                   help="safe candidates scored with risk_bound (0: none, 1: report only, "
                   "default 3)")
    p.add_argument("--resume", action="store_true",
                   help="keep the episodes already in OUT/journal.jsonl and run only the "
                   "missing ones (without it the journal starts afresh)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--device", choices=("auto", "cpu"), default="cpu",
                   help="detector perception runs on the CPU (its random streams are the "
                   "CPU's, so episodes repeat exactly); there is no cuda option")


def _base_config(args: argparse.Namespace, scenario: str = "cruise"):
    """The setting of one scenario: its own scene, with the options given overriding it."""
    from dataclasses import replace

    from sim_harness.config import DetectorSettings, EnvConfig, FaultConfig, default_config
    from sim_harness.scenarios import get_scenario

    base = default_config()
    sim_f = max(args.policy_frequency, 5)
    sim_f += (-sim_f) % args.policy_frequency
    size = args.vehicle_size or ("kitti" if args.perception == "detector" else "highway-env")
    try:
        own = get_scenario(scenario).env
        given = {k: getattr(args, k) for k in ("lanes", "vehicles", "density", "duration")}
        env = EnvConfig(env_id=args.env_id, policy_frequency=args.policy_frequency,
                        simulation_frequency=sim_f, vehicle_size=size,
                        **{k: getattr(own, k) if v is None else v for k, v in given.items()})
        detector = DetectorSettings(model=args.detector_model, passes=args.passes,
                                    min_score=args.min_score, lidar=args.lidar)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    faults = FaultConfig.standard() if args.faults else FaultConfig()
    try:
        planner = replace(base.planner, risk_top_k=args.risk_top_k,
                          risk_allocation=args.risk_allocation,
                          hard_horizon_s=args.hard_horizon,
                          ignore_unavoidable_beside=args.ignore_beside,
                          contingency_s=args.contingency, brake_max=args.brake_max,
                          forward_only=args.forward_only, lead_brake=args.lead_brake,
                          fallback_brake=args.fallback_brake,
                          standstill_gap=args.standstill_gap,
                          standstill_gap_speed=args.standstill_gap_speed,
                          lane_value_s=args.lane_value, lattice=args.lattice)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    tracker = replace(base.tracker, forecast=_forecast(args.forecast, scenario),
                      lateral_noise=args.lateral_noise,
                      maneuver_lateral_noise=args.maneuver_lateral_noise,
                      tentative_checks=args.tentative_checks,
                      braking_forecast=args.braking_forecast,
                      lane_forecast=args.lane_forecast,
                      calibrate_detections=args.calibrate_detections,
                      forecast_model=args.forecast_model)
    try:
        return replace(base, env=env, faults=faults, perception=args.perception,
                       planner=planner, detector=detector, scenario=scenario, tracker=tracker,
                       calibration_scenario=args.calibration_scenario,
                       calibration_per_axis=args.calibrate_per_axis)
    except ValueError as exc:
        raise CommandError(str(exc)) from None


def _forecast(text: str, scenario: str):
    """``--forecast``: None (constant), the scenario's bundled fit, or a fit file."""
    from pathlib import Path

    from sim_harness.forecast_model import ForecastFit, bundled_fit

    if text == "constant":
        return None
    try:
        if text == "fitted":
            return bundled_fit(scenario)
        path = Path(text)
        if not path.is_file():
            raise ValueError(f"--forecast must be constant, fitted or a fit file; no file "
                             f"{text!r}")
        return ForecastFit.from_json(path)
    except (ValueError, OSError, TypeError, KeyError) as exc:
        raise CommandError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from sim_harness.episode import check_hull_method
    from sim_harness.errors import HullUnavailable, PerceptionUnavailable
    from sim_harness.perception import make_perception
    from sim_harness.sweep import build_settings, run_sweep, write_outputs

    if args.action == "run" and (len(args.hull) != 1 or len(args.p) != 1
                                 or len(args.miscalibration) != 1 or len(args.latency) != 1):
        raise CommandError("sim runs one setting: give one --hull, --p, --miscalibration and "
                           "--latency (or use 'sim sweep')")
    if not args.latency or any(not 0.0 <= x < 1.0 for x in args.latency):
        raise CommandError(f"--latency must lie in [0, 1) s, got {args.latency}")
    if args.episodes < 1:
        raise CommandError(f"--episodes must be >= 1, got {args.episodes}")
    if args.seed + args.episodes > 2**31:
        raise CommandError(f"--seed {args.seed} with --episodes {args.episodes} passes the "
                           f"largest seed {2**31 - 1}; use a smaller --seed")
    if args.backend == "ray" and args.ray_address and args.ray_address != "auto":
        check_tcp_reachable(args.ray_address, "--ray-address")
    if not args.scenario or len(set(args.scenario)) != len(args.scenario):
        raise CommandError(f"--scenario must name distinct scenarios, got {args.scenario}")
    bases = [_base_config(args, name) for name in args.scenario]
    base = bases[0]
    if args.action == "horizon":
        return _horizon(args, bases)
    settings = [s for b in bases for s in build_settings(b, args.hull, args.p,
                                                         args.miscalibration,
                                                         peers=not args.no_peers,
                                                         latencies=args.latency)]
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
    events: list[dict] = []
    rows, timings = run_sweep(settings, seeds, backend=args.backend, workers=args.workers,
                              progress=not args.no_progress, ray_address=args.ray_address,
                              journal=journal, events=events)
    summary = write_outputs(args.out, rows, timings, events=events)
    if args.video:
        from sim_harness.video import write_video

        fps = args.fps if args.fps is not None else float(args.policy_frequency)
        path = write_video(settings[0], seeds[0], args.out / "episode.gif", fps=fps)
        print(f"video: {path}")
    for s in summary["settings"]:
        prog = s["progress_vs_oracle"]
        prog_txt = "not measured (no oracle peer)" if prog is None else f"{prog:.3f}"
        print(f"{s['setting']:<40} collisions {s['collisions']}/{s['episodes']}  "
              f"progress vs oracle {prog_txt}")
    plot = ", pareto.png" if (args.out / "pareto.png").is_file() else ""
    print(f"wrote {args.out}/episodes.csv, summary.json, report.md{plot}")
    return 0


def _horizon(args: argparse.Namespace, bases) -> int:
    from dataclasses import replace

    from sim_harness.config import HULL_METHODS
    from sim_harness.horizon_report import horizon_table, write_horizon

    if len(args.miscalibration) != 1 or len(args.p) != 1 or len(args.latency) != 1:
        raise CommandError("sim horizon scores one setting: give one --p, --miscalibration "
                           "and --latency (and a --hull list)")
    if args.perception == "oracle":
        raise CommandError("sim horizon needs uncertain perception (noise or detector)")
    bad = [h for h in args.hull if h not in HULL_METHODS]
    if bad:
        raise CommandError(f"--hull must name {', '.join(HULL_METHODS)}; got {bad}")
    for base in bases:
        cfg = replace(base, noise=replace(base.noise, miscalibration=args.miscalibration[0]),
                      latency_s=args.latency[0], planner=replace(base.planner, p=args.p[0]))
        out = args.out / cfg.scenario if len(bases) > 1 else args.out
        try:
            res = horizon_table(cfg, args.hull, args.episodes, args.fit_episodes)
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        paths = write_horizon(out, res)
        for m in args.hull:
            cov = res[m]["coverage"]
            print(f"{cfg.scenario} {m:<11} coverage per step "
                  + " ".join(f"{c:.3f}" for c in cov))
        print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


COMMAND = Command(
    name="sim", help="closed-loop highway-env episodes and sweeps",
    add_arguments=add_arguments, run=run, extra="sim",
    examples=("uncertain-objects sim --perception noise --hull joint --p 0.95 --episodes 20 "
              "--out out/joint --video",
              "uncertain-objects sim sweep --hull median,joint,calibrated --p 0.9,0.95 "
              "--miscalibration 1,2 --episodes 200 --workers 2 --out out/sweep",
              "uncertain-objects sim sweep --scenario cut_in,braking_lead --hull median,joint "
              "--miscalibration 2 --latency 0,0.2 --episodes 50 --out out/hazards",
              "uncertain-objects sim sweep ... --out out/sweep --resume   # after Ctrl-C"),
    on_interrupt="rerun with --resume to run only the missing episodes (the finished ones "
                 "are in OUT/journal.jsonl)")

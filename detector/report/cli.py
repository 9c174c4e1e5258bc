"""``uncertain-objects evaluate``: the uncertainty report of one or more detectors.

Writes ``OUT/report.md`` (tables and PNG figures), ``OUT/report.json`` (every number)
and ``OUT/cache/<model>/`` (the detections, see :mod:`detector.report.cache`), so that
``--redraw`` rebuilds tables and figures without running the detector.

``report.json`` keys: ``format`` ("uncertain-objects-report"), ``version`` (1),
``settings`` (data, split, frames, T, max_mc, seed), ``warnings`` (list of str),
``figures`` (report-wide figures: ``convergence``) and ``models``: per model name
``display_name, config, mode, T, n_frames, n_detections, n_matched, calibration, ap``
(moderate BEV AP40/AP11 per class), ``ap_full`` (every difficulty), ``timing``
(median/mean ms with T passes and with one deterministic pass), ``rates`` (misses and
false positives, :func:`~detector.report.analyses.matching_rates`), ``uncertainty``
(:func:`~detector.report.analyses.uncertainty_stats`), ``convergence``, ``coverage``
(:func:`~detector.report.coverage.hull_coverage`), ``coverage_headline`` (joint and
calibrated joint at p = 0.9, 0.95: share, n, standard error, within 2 points) and
``figures`` (``iou, distance, base_angle, coverage, scenes``: paths relative to OUT).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from detector.flip_cli import add_flip_arguments, apply_flip_arguments, expected_flip
from uncertain_objects.cli import Command, CommandError
from uncertain_objects.cli_errors import input_dir, int_at_least, output_dir, staged_dir

__all__ = ["COMMAND", "build_report", "REPORT_FORMAT", "REPORT_VERSION"]

REPORT_FORMAT = "uncertain-objects-report"
REPORT_VERSION = 1


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None, type=input_dir,
                   help="KITTI-layout root (not needed with --redraw)")
    p.add_argument("--model", nargs="+", default=None,
                   help="configuration names (bundled weights) or checkpoint paths; default "
                        "the bundled l1_dropout")
    p.add_argument("--calibration", nargs="+", default=None,
                   help="calibration JSON per model, in order (default: the file next to "
                        "each model's weights, if any; 'none' for no calibration)")
    p.add_argument("--split", default="test", help="image set (default test)")
    p.add_argument("--frames", type=int_at_least(0), default=0,
                   help="first N frames only (0 = all)")
    p.add_argument("--T", type=int_at_least(1), default=15, help="MC passes")
    p.add_argument("--out", required=True, type=output_dir,
                   help="report folder (report.md, report.json, figures/, cache/)")
    p.add_argument("--resume", action="store_true",
                   help="reuse OUT/cache/<model> where it holds the same data, split, T "
                        "and frames (a long multi-model run picks up where it stopped)")
    p.add_argument("--redraw", action="store_true",
                   help="rebuild tables and figures from OUT/cache without the detector")
    p.add_argument("--max-mc", type=int_at_least(1), default=300,
                   help="matched detections the Monte Carlo hulls (paper, sampled) run on")
    p.add_argument("--convergence-frames", type=int_at_least(0), default=4,
                   help="frames of the T study (0 = skip)")
    p.add_argument("--convergence-T", type=int_at_least(1), nargs="+",
                   default=[1, 2, 3, 5, 7, 10, 15, 20],
                   help="pass counts of the T study")
    p.add_argument("--convergence-repeats", type=int_at_least(1), default=5,
                   help="runs per T in the T study (one run gives no spread: the report "
                   "says so)")
    p.add_argument("--timing-frames", type=int_at_least(0), default=20,
                   help="frames also timed with one deterministic pass")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="torch device; auto takes cuda when torch sees one")
    add_flip_arguments(p)
    p.add_argument("--threads", type=int_at_least(0), default=0,
                   help="torch CPU threads (0 = torch's default)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the MC passes and of the Monte Carlo hulls' subsample")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._") or "model"


def build_report(caches: dict, calibrations: dict, out, settings: dict,
                 calibration_names: dict | None = None, max_mc: int = 300, seed: int = 0,
                 progress: bool = False, warnings: list | None = None) -> dict:
    """Analyses, figures, ``report.json`` and ``report.md`` from cached detections.

    Everything is written into a staging folder beside ``out`` and moved into ``out``
    only when the whole report is built, so a failed or interrupted run leaves the
    previous report (and the detection cache) as they were.

    Parameters
    ----------
    caches : model name -> :class:`~detector.report.cache.ModelCache`.
    calibrations : model name -> :class:`uncertain_objects.Calibrator` or None.
    out : report folder (created).
    settings : shown in the report (data, split, frames, T).
    calibration_names : model name -> where its calibration came from (shown).
    max_mc, seed : see :func:`~detector.report.coverage.hull_coverage`.

    Returns
    -------
    dict : the report, as written to ``report.json`` (keys in the module docstring).
    """
    with staged_dir(Path(out)) as stage:
        return _write_report(caches, calibrations, stage, settings, calibration_names,
                             max_mc, seed, progress, warnings)


def _write_report(caches, calibrations, out: Path, settings, calibration_names, max_mc,
                  seed, progress, warnings) -> dict:
    from detector.bev_iou import bev_corners
    from detector.report import figures
    from detector.report.analyses import (
        ap_summary,
        match_cache,
        matching_rates,
        timing_summary,
        uncertainty_stats,
    )
    from detector.report.coverage import hull_coverage

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    report = {"format": REPORT_FORMAT, "version": REPORT_VERSION,
              "settings": {**settings, "max_mc": int(max_mc), "seed": int(seed)},
              "warnings": list(warnings or []), "figures": {}, "models": {}}
    conv = {}
    for name, cache in caches.items():
        slug = _slug(name)
        cal = calibrations.get(name)
        matches = match_cache(cache)
        di, gi = matches.pairs
        boxes = cache.detections(di)
        truth = bev_corners(cache.gt["boxes"][gi]) if len(gi) else None
        cov = hull_coverage(boxes, truth if truth is not None else [], matches.det_dist[di],
                            calibrator=cal, max_mc=max_mc, seed=seed, progress=progress)
        stats = uncertainty_stats(cache, matches)
        title = cache.meta.get("display_name", name)
        figs = {
            "iou": figures.plot_uncertainty_vs_iou(stats["by_iou"], fig_dir / f"{slug}_iou.png",
                                                   title),
            "distance": figures.plot_uncertainty_vs_distance(
                stats["by_distance"], fig_dir / f"{slug}_distance.png", title),
            "base_angle": figures.plot_base_angle(stats["by_base_angle"],
                                                  fig_dir / f"{slug}_base_angle.png", title),
            "coverage": figures.plot_coverage(cov, fig_dir / f"{slug}_coverage.png", title),
            "scenes": figures.plot_scenes(cache, matches, fig_dir / f"{slug}_scenes.png",
                                          calibrator=cal, title=title),
        }
        meta = cache.meta
        conv[name] = meta.get("convergence")
        report["models"][name] = {
            "display_name": title, "config": meta.get("config"), "mode": meta.get("mode"),
            "T": meta.get("T"), "n_frames": cache.n_frames,
            "flip_classes": list(meta.get("flip_classes", [])),
            "flip_single_pass": bool(meta.get("flip_single_pass", False)),
            "n_detections": int(len(cache.det["scores"])), "n_matched": int(len(di)),
            "calibration": (calibration_names or {}).get(name) if cal is not None else None,
            "ap": ap_summary(meta), "ap_full": meta.get("ap"), "timing": timing_summary(meta),
            "rates": matching_rates(cache, matches), "uncertainty": stats,
            "convergence": meta.get("convergence"), "coverage": cov,
            "coverage_headline": _headline(cov),
            "figures": {k: str(v.relative_to(out)) for k, v in figs.items()},
        }
    if any(conv.values()):
        p = figures.plot_convergence({caches[n].meta.get("display_name", n): c
                                      for n, c in conv.items()}, fig_dir / "convergence.png")
        report["figures"]["convergence"] = str(p.relative_to(out))
    from detector.report.markdown import render_report

    (out / "report.json").write_text(json.dumps(report, indent=1, default=_json_default))
    (out / "report.md").write_text(render_report(report))
    return report


def _headline(cov: dict) -> dict:
    """Joint and calibrated joint coverage at p = 0.9 and 0.95 against nominal: the
    share held, n, the binomial standard error at nominal p and whether the share is
    within 2 points of nominal."""
    out = {}
    for meth in ("joint", "calibrated"):
        for p in (0.9, 0.95):
            cell = cov["table"].get(meth, {}).get(str(p), {}).get("all")
            if not cell or cell["coverage"] is None:
                continue
            n = cell["n"]
            out[f"{meth}@{p}"] = {"coverage": cell["coverage"], "n": n,
                                 "se_at_nominal": (p * (1 - p) / n) ** 0.5,
                                 "within_2_points": abs(cell["coverage"] - p) <= 0.02}
    return out


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def weights_path(model: str) -> Path:
    """The checkpoint file behind a model argument (registry key or path)."""
    from detector.api import WEIGHTS_DIR
    from detector.model.configs import REGISTRY, get_config

    if model in REGISTRY:
        return WEIGHTS_DIR / f"{get_config(model).weights}.pt"
    return Path(model)


def _calibrations(models: list[str], given: list[str] | None) -> tuple[dict, dict]:
    from detector.calibration_io import calibration_path_for, load_calibration_for
    from uncertain_objects import Calibrator

    if given is not None and len(given) != len(models):
        raise CommandError(f"--calibration: give one file per model ({len(models)}), got "
                           f"{len(given)}")
    cals, names = {}, {}
    for i, m in enumerate(models):
        if given is not None:
            if given[i].lower() == "none":
                cals[m] = None
                continue
            path = Path(given[i])
            if not path.is_file():
                raise FileNotFoundError(f"--calibration: no such file {path}")
            try:
                cals[m], names[m] = Calibrator.load(path), str(path)
            except ValueError as exc:
                raise CommandError(f"--calibration {exc}; refit it with "
                                   f"'uncertain-objects calibrate'") from None
        else:
            cals[m] = load_calibration_for(weights_path(m))
            names[m] = str(calibration_path_for(weights_path(m)))
    return cals, names


def _provenance_warnings(cals: dict, names: dict, data, split) -> list[str]:
    out = []
    for m, path in names.items():
        if cals.get(m) is None:
            continue
        try:
            prov = json.loads(Path(path).read_text()).get("provenance") or {}
        except (OSError, ValueError):
            prov = {}
        if (data is not None and prov.get("data")
                and Path(prov["data"]).resolve() == Path(data).resolve()
                and prov.get("split") == split):
            out.append(f"the calibration of {m} ({path}) was fitted on this very split "
                       f"({split} of {data}): its coverage here is not a held-out measurement")
    return out


def _reusable_cache(folder: Path, args: argparse.Namespace, ds, model):
    """The cache in ``folder`` if it was collected on the same data, split, T, frames
    and mirror augmentation as this run asks for, else None."""
    from detector.report.cache import load_cache

    try:
        cache = load_cache(folder)
    except (FileNotFoundError, ValueError):
        return None
    meta = cache.meta
    frames = len(ds) if args.frames <= 0 else min(args.frames, len(ds))
    # a configuration without dropout runs (and records) T = 1 whatever T was asked
    t_ok = meta.get("T") == args.T or (meta.get("T") == 1 and meta.get("mode") ==
                                       "deterministic")
    same = (str(Path(meta.get("data", "")).resolve()) == str(Path(args.data).resolve())
            and meta.get("split") == args.split and t_ok
            and len(meta.get("frame_ids", ())) == frames
            and {"flip_classes": meta.get("flip_classes", []),
                 "flip_single_pass": meta.get("flip_single_pass", False)}
            == expected_flip(args, model))
    return cache if same else None


def _run(args: argparse.Namespace) -> int:
    import torch

    from detector.api import DEFAULT_MODEL
    from detector.report.cache import collect, load_cache, save_cache

    if args.threads:
        torch.set_num_threads(args.threads)
    models = args.model or [DEFAULT_MODEL]
    if len(set(models)) != len(models):
        raise CommandError(f"--model: names repeat: {models}")
    out = Path(args.out)
    cache_root = out / "cache"
    caches = {}
    # every calibration file is read (and refused) before the detector runs
    cals, names = _calibrations(models, args.calibration)
    if args.redraw:
        for m in models:
            caches[m] = load_cache(cache_root / _slug(m))
    else:
        if args.data is None:
            raise CommandError("--data is required (unless --redraw)")
        from detector.api import load_detector
        from detector.dataset import KittiDataset
        from detector.frame_checks import check_frames

        ds = KittiDataset(args.data, args.split)
        check_frames(ds, args.frames, labels=True)
        for m in models:
            if args.resume:
                reused = _reusable_cache(cache_root / _slug(m), args, ds, m)
                if reused is not None:
                    print(f"evaluate: {m}: reusing {cache_root / _slug(m)}")
                    caches[m] = reused
                    continue
            det = load_detector(m, device=args.device)
            apply_flip_arguments(det, args)
            cache = collect(det, ds, model=m, T=args.T, frames=args.frames,
                            timing_frames=args.timing_frames,
                            convergence_frames=args.convergence_frames,
                            convergence_Ts=args.convergence_T,
                            convergence_repeats=args.convergence_repeats,
                            progress=not args.no_progress, seed=args.seed)
            save_cache(cache, cache_root / _slug(m))
            caches[m] = cache
    first = next(iter(caches.values())).meta
    settings = {"data": first.get("data"), "split": first.get("split"),
                "frames": len(first["frame_ids"]), "T": first.get("T"),
                "redraw": bool(args.redraw)}
    warnings = _provenance_warnings(cals, names, settings["data"], settings["split"])
    build_report(caches, cals, out, settings, names, max_mc=args.max_mc, seed=args.seed,
                 progress=not args.no_progress, warnings=warnings)
    print(f"evaluate: report for {', '.join(models)} -> {out / 'report.md'}")
    return 0


COMMAND = Command(name="evaluate", help="uncertainty report: AP and timing, the paper's "
                  "uncertainty figures, hull coverage, scenes", add_arguments=_add_arguments,
                  run=_run, extra="detector",
                  examples=("uncertain-objects evaluate --data data/synth_test --model "
                            "l1_dropout --out report/",
                            "uncertain-objects evaluate --data data/synth_test --model "
                            "l1_dropout baseline --calibration calib.json none --out report/",
                            "uncertain-objects evaluate --model l1_dropout --out report/ "
                            "--redraw"),
                  on_interrupt="rerun with --resume to reuse the models already in "
                               "OUT/cache")

"""Per-setting aggregates, the markdown report and the Pareto plot of a sweep.

Collision rates carry Clopper-Pearson 95% intervals. Progress is relative to the
oracle peer (our planner on true boxes) on the same seeds: total distance over the
oracle's total, with a paired bootstrap 95% interval over seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.stats import beta

MEAN_COLUMNS = ("distance_m", "mean_speed", "coverage", "coverage_horizon", "hull_area_ratio",
                "blocked_share", "emergency_share", "hard_brake_s", "min_gap_m")
FAULT_COLUMNS = ("faults_empty", "faults_nan", "faults_exception", "faults_tracker_reset")


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval for k successes in n trials."""
    if n == 0:
        return float("nan"), float("nan")
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def progress_ratio(rows: Sequence[dict], oracle: dict, n_boot: int = 2000
                   ) -> tuple[float, float, float]:
    """Total distance over the oracle's on the same seeds, with a 95% bootstrap interval.

    A ratio of sums rather than a mean of per-seed ratios, so one short oracle episode
    (a crash) cannot dominate; seeds are resampled in pairs (fixed bootstrap seed).
    """
    pairs = np.array([(r["distance_m"], oracle[r["seed"]]) for r in rows
                      if r["seed"] in oracle], dtype=np.float64).reshape(-1, 2)
    if pairs.shape[0] == 0 or pairs[:, 1].sum() <= 0:
        return float("nan"), float("nan"), float("nan")
    est = float(pairs[:, 0].sum() / pairs[:, 1].sum())
    if pairs.shape[0] < 2:
        return est, float("nan"), float("nan")
    idx = np.random.default_rng(0).integers(0, pairs.shape[0], (n_boot, pairs.shape[0]))
    boot = pairs[idx, 0].sum(axis=1) / np.maximum(pairs[idx, 1].sum(axis=1), 1e-12)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return est, float(lo), float(hi)


def setting_key(row: dict) -> str:
    p = row["p"]
    p_txt = "-" if isinstance(p, float) and math.isnan(p) else f"{p:g}"
    return f"{row['perception']}/{row['hull']}/p={p_txt}/m={row['miscalibration']:g}"


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _nanmean(values) -> float:
    a = np.asarray(values, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")


def summarize(rows: Sequence[dict]) -> dict:
    """Aggregates per setting, in first-appearance order (JSON-ready, NaN as null)."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(setting_key(r), []).append(r)
    oracle = {r["seed"]: r["distance_m"] for r in rows if r["hull"] == "oracle"}
    out = []
    for key, rs in groups.items():
        n = len(rs)
        k = int(sum(r["collided"] for r in rs))
        lo, hi = clopper_pearson(k, n)
        prog, plo, phi = progress_ratio(rs, oracle)
        ttc = np.array([r["min_ttc_s"] for r in rs], dtype=np.float64)
        entry = {
            "setting": key, "perception": rs[0]["perception"], "hull": rs[0]["hull"],
            "p": rs[0]["p"], "miscalibration": rs[0]["miscalibration"], "episodes": n,
            "collisions": k, "collision_rate": k / n, "collision_ci95": [lo, hi],
            "progress_vs_oracle": prog, "progress_ci95": [plo, phi],
            "median_min_ttc_s": float(np.median(ttc)),
        }
        for c in MEAN_COLUMNS:
            entry[f"mean_{c}"] = _nanmean([r[c] for r in rs])
        for c in FAULT_COLUMNS:
            entry[c] = int(sum(r.get(c, 0) for r in rs))
        out.append({k2: (_clean(v) if not isinstance(v, list) else [_clean(x) for x in v])
                    for k2, v in entry.items()})
    return {"settings": out, "episodes": len(rows),
            "seeds": sorted({int(r["seed"]) for r in rows})}


def _f(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def markdown(summary: dict, timings: Sequence[dict] = ()) -> str:
    """The report as markdown text."""
    lines = [
        "# Closed-loop sweep", "",
        f"{summary['episodes']} episodes; every setting on the same "
        f"{len(summary['seeds'])} seeds. Collision: highway-env's crash flag, Clopper-Pearson "
        "95% interval. Progress: total distance over the oracle peer's on the same seeds, "
        "paired bootstrap 95% interval. Coverage: share of (object, planning step) pairs "
        "whose true footprint lies in its hull (now / at the horizon's end).", "",
        "| setting | n | collision rate [95% CI] | progress vs oracle [95% CI] | coverage "
        "| coverage @ horizon | hull/true area | blocked share | emergency share "
        "| median min TTC [s] | faults |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary["settings"]:
        ci, pci = s["collision_ci95"], s["progress_ci95"]
        faults = sum(s[c] for c in FAULT_COLUMNS)
        lines.append(
            f"| {s['setting']} | {s['episodes']} | {_f(s['collision_rate'])} "
            f"[{_f(ci[0])}, {_f(ci[1])}] | {_f(s['progress_vs_oracle'])} "
            f"[{_f(pci[0])}, {_f(pci[1])}] | {_f(s['mean_coverage'])} "
            f"| {_f(s['mean_coverage_horizon'])} | {_f(s['mean_hull_area_ratio'], 2)} "
            f"| {_f(s['mean_blocked_share'])} | {_f(s['mean_emergency_share'])} "
            f"| {_f(s['median_min_ttc_s'], 2)} | {faults} |")
    if timings:
        from sim_harness.sweep import KEY_COLUMNS, STAGES

        sums: dict[str, float] = {}
        for t in timings:
            for k, v in t.items():
                if k not in KEY_COLUMNS:
                    sums[k] = sums.get(k, 0.0) + v
        tot = {k: sums[k] for k in STAGES if k in sums}
        # detector perception's scan / grid map / detector are parts of "perceive"
        parts = {k: v for k, v in sums.items() if k not in STAGES}
        whole = sum(tot.values()) or 1.0
        lines += ["", "Wall time by stage (all episodes): " + ", ".join(
            f"{k} {v:.1f} s ({100 * v / whole:.0f}%)" for k, v in tot.items())]
        if parts:
            lines[-1] += "; of perceive: " + ", ".join(
                f"{k} {v:.1f} s ({100 * v / whole:.0f}%)" for k, v in parts.items())
        lines.append("")
    lines += ["", "![Pareto plot](pareto.png)", ""]
    return "\n".join(lines)


def pareto_plot(summary: dict, path: Path) -> None:
    """Collision rate against progress relative to the oracle, with 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.8))
    markers = "osD^v<>Ph*X"
    n = len(summary["settings"])
    colors = plt.get_cmap("tab10" if n <= 10 else "tab20")
    for i, s in enumerate(summary["settings"]):
        x, y = s["progress_vs_oracle"], s["collision_rate"]
        if x is None:
            continue
        xl, xh = s["progress_ci95"]
        yl, yh = s["collision_ci95"]
        xerr = [[x - xl], [xh - x]] if xl is not None else None
        # A legend, not labels at the points: settings often share a point.
        ax.errorbar(x, y, xerr=xerr, yerr=[[y - yl], [yh - y]], fmt=markers[i % len(markers)],
                    color=colors(i % colors.N), capsize=3, alpha=0.8,
                    label=s["setting"].replace("/", " "))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    ax.set_xlabel("progress relative to the oracle planner (same seeds)")
    ax.set_ylabel("collision rate per episode")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def read_rows(path: Path) -> list[dict]:
    """Rows of an ``episodes.csv`` with numbers parsed back."""
    import csv

    def num(v: str):
        try:
            f = float(v)
        except ValueError:
            return v
        return int(f) if v.lstrip("-").isdigit() else f

    with open(path, newline="") as fh:
        return [{k: num(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def write_report(out: Path, summary: dict, timings: Sequence[dict] = ()) -> None:
    (out / "report.md").write_text(markdown(summary, timings))
    pareto_plot(summary, out / "pareto.png")

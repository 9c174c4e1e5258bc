"""Per-setting aggregates, the markdown report and its plots of a sweep.

Settings are keyed by scenario, perception, hull method, level and miscalibration.
Collision rates carry Clopper-Pearson 95% intervals. Progress is relative to the
oracle peer (our planner on true boxes) of the same scenario on the same seeds: total
distance over the oracle's total, with a paired bootstrap 95% interval over seeds.
Missed-conflict and false-alarm rates pool the (planning step, candidate) pairs of all
episodes of a setting, with Wilson 95% intervals (docs/design.md, "closed-loop
benchmark").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sim_harness.conflict_metrics import fisher_greater, wilson_interval
from sim_harness.episode import KEY_COLUMNS, STAGES
from uncertain_objects.stats import clopper_pearson, cluster_interval

MEAN_COLUMNS = ("distance_m", "mean_speed", "coverage", "coverage_horizon", "hull_area_ratio",
                "blocked_share", "emergency_share", "hard_brake_s", "min_gap_m")
FAULT_COLUMNS = ("faults_empty", "faults_nan", "faults_exception", "faults_tracker_reset")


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
    lat = row.get("latency_s", 0.0)
    lat_txt = f"/L={lat:g}s" if isinstance(lat, int | float) and lat > 0 else ""
    # rows from before scenarios (no scenario column) keep their names
    scenario = f"{row['scenario']}/" if "scenario" in row else ""
    return (f"{scenario}{row['perception']}/{row['hull']}/p={p_txt}"
            f"/m={row['miscalibration']:g}{lat_txt}")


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
    oracle: dict[str, dict] = {}
    for r in rows:
        if r["hull"] == "oracle":
            oracle.setdefault(r.get("scenario", "cruise"), {})[r["seed"]] = r["distance_m"]
    out = []
    for key, rs in groups.items():
        n = len(rs)
        k = int(sum(r["collided"] for r in rs))
        lo, hi = clopper_pearson(k, n)
        prog, plo, phi = progress_ratio(rs, oracle.get(rs[0].get("scenario", "cruise"), {}))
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
        entry.update(conflict_entry(rs))
        out.append({k2: (_clean(v) if not isinstance(v, list) else [_clean(x) for x in v])
                    for k2, v in entry.items()})
    return {"settings": out, "episodes": len(rows),
            "seeds": sorted({int(r["seed"]) for r in rows})}


def _count(rs: Sequence[dict], column: str) -> int:
    return int(sum(r[column] for r in rs if _finite(r.get(column))))


def _finite(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def conflict_entry(rs: Sequence[dict]) -> dict:
    """A setting's pooled conflict, event and comfort aggregates (rows lacking the
    columns, from older journals, count as nothing measured)."""
    pairs = _count(rs, "conflict_pairs")
    missed, alarms = _count(rs, "missed_conflicts"), _count(rs, "false_alarms")
    events, hit = _count(rs, "events"), _count(rs, "event_collisions")
    km = sum(r["distance_m"] for r in rs) / 1000.0
    nan = float("nan")
    per_ep = [r for r in rs if _finite(r.get("conflict_pairs"))]
    n_ep = [r["conflict_pairs"] for r in per_ep]
    return {
        "scenario": rs[0].get("scenario", "cruise"),
        "conflict_pairs": pairs, "missed_conflicts": missed, "false_alarms": alarms,
        "missed_conflict_rate": missed / pairs if pairs else nan,
        "missed_conflict_ci95": list(wilson_interval(missed, pairs)) if pairs else [nan, nan],
        "false_alarm_rate": alarms / pairs if pairs else nan,
        "false_alarm_ci95": list(wilson_interval(alarms, pairs)) if pairs else [nan, nan],
        # over episodes (the pairs of one episode are correlated)
        "missed_conflict_ci95_episodes": list(cluster_interval(
            [r["missed_conflicts"] for r in per_ep], n_ep)) if pairs else [nan, nan],
        "false_alarm_ci95_episodes": list(cluster_interval(
            [r["false_alarms"] for r in per_ep], n_ep)) if pairs else [nan, nan],
        "events": events, "event_collisions": hit,
        "event_collision_rate": hit / events if events else nan,
        "event_collision_ci95": list(clopper_pearson(hit, events)) if events else [nan, nan],
        "collisions_per_km": (sum(r["collided"] for r in rs) / km) if km > 0 else nan,
        "mean_regret": _nanmean([r.get("regret", nan) for r in rs]),
        "mean_ttc_below_0_95s_share": _nanmean([r.get("ttc_below_0_95s_share", nan)
                                                for r in rs]),
        "max_abs_jerk": float(np.nanmax([r.get("max_abs_jerk", nan) for r in rs]))
        if any(_finite(r.get("max_abs_jerk")) for r in rs) else nan,
        "mean_comfort_violation_share": _nanmean([r.get("comfort_violation_share", nan)
                                                  for r in rs]),
    }


def _f(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


PEERS = ("oracle", "idm")

# Every column of the report's table, defined in the report itself.
COLUMN_DEFINITIONS = (
    ("n", "episodes of the setting"),
    ("collision rate", "share of episodes that ended in highway-env's crash flag, with a "
     "Clopper-Pearson 95% interval"),
    ("progress vs oracle", "the setting's total distance over the oracle peer's (our planner "
     "on true boxes) on the same seeds, with a paired bootstrap 95% interval"),
    ("coverage", "share of (object, planning step) pairs whose true footprint lies inside "
     "the track's current hull; n/a for the peers, whose boxes are the true ones"),
    ("coverage @ horizon", "the same for the hull predicted one planning horizon earlier, "
     "against the footprint at the horizon's end"),
    ("hull/true area", "mean hull area over the true footprint's area"),
    ("blocked share", "share of planning steps at which the hulls blocked a candidate "
     "trajectory that the true boxes, moved at their true velocities, allowed (the cost of "
     "caution)"),
    ("emergency share", "share of planning steps at which no candidate trajectory was safe "
     "and the planner fell back to its emergency brake"),
    ("median min TTC", "median over episodes of the smallest time to collision with the "
     "vehicle ahead [s]"),
    ("faults", "injected perception and tracker faults survived (with --faults)"),
)

# The conflict table's columns (docs/design.md, "closed-loop benchmark").
CONFLICT_DEFINITIONS = (
    ("pairs", "(planning step, candidate trajectory) pairs scored: at each planning step "
     "every candidate the planner rolled out, checked once against the hulls and once "
     "against the other vehicles' recorded motion in the episode"),
    ("missed-conflict rate", "share of the pairs that the hulls called free while the "
     "recorded motion collides with the candidate within the horizon (the safety-side "
     "error), with a Wilson 95% interval over pairs (pairs of one episode are correlated, "
     "so the interval is narrower than one over episodes would be)"),
    ("false-alarm rate", "share of the pairs that the hulls blocked while the recorded "
     "motion leaves the candidate free (the cost of caution), with a Wilson 95% interval"),
    ("over episodes", "the rate's 95% interval over episodes instead of pairs (the "
     "cluster-robust interval of uncertain_objects.stats.cluster_interval: the pooled "
     "rate's standard error from the episodes' own rates, Student's t on episodes - 1 "
     "degrees of freedom), the one to compare methods by; a dash with one episode"),
    ("regret", "mean over planning steps of the progress [m] of the best candidate that "
     "the recorded motion leaves free minus the progress of the candidate driven"),
    ("events", "scripted hazards met (cut-ins, hard braking, cut-outs, fast cars from "
     "behind), the same for every setting on the same seeds"),
    ("event collisions", "scripted events followed by the ego's crash within 5 s, as a "
     "share of the events with a Clopper-Pearson 95% interval"),
    ("collisions/km", "crashes per kilometre driven, over all episodes of the setting"),
    ("TTC < 0.95 s", "mean share of steps at which the ego, moving on at constant "
     "velocity with the vehicles ahead of it, would touch one within 0.95 s (nuPlan's "
     "bound)"),
    ("max |jerk|", "the largest absolute longitudinal jerk of the ego over all episodes "
     "[m/s^3], from its recorded speed"),
    ("comfort violations", "mean share of steps breaking nuPlan's comfort limits: "
     "longitudinal acceleration outside -4.05..2.40 m/s^2, jerk above 4.13 m/s^3 or "
     "lateral acceleration above 4.89 m/s^2"),
)


def conflict_markdown(summary: dict) -> list[str]:
    """The conflict, event and comfort table with its definitions (markdown lines)."""
    rows = summary["settings"]
    if not any(s.get("conflict_pairs") or s.get("events") for s in rows):
        return []  # nothing scored (rows from before the conflict columns)

    def span(lo_hi):
        if lo_hi is None or not all(_finite(v) for v in lo_hi):
            return "-"
        return f"[{_f(lo_hi[0], 4)}, {_f(lo_hi[1], 4)}]"

    def ci(x, lo_hi, digits):
        return "-" if x is None else f"{_f(x, digits)} [{_f(lo_hi[0], digits)}, " \
            f"{_f(lo_hi[1], digits)}]"

    lines = ["", "## Conflicts, events and comfort", "",
             "| setting | pairs | missed-conflict rate [95% CI] | over episodes "
             "| false-alarm rate [95% CI] | over episodes "
             "| regret [m] | events | event collisions [95% CI] | collisions/km "
             "| TTC < 0.95 s | max abs jerk [m/s^3] | comfort violations |",
             "|---" * 13 + "|"]
    for s in rows:
        lines.append(
            f"| {s['setting']} | {s['conflict_pairs']} "
            f"| {ci(s['missed_conflict_rate'], s['missed_conflict_ci95'], 4)} "
            f"| {span(s.get('missed_conflict_ci95_episodes'))} "
            f"| {ci(s['false_alarm_rate'], s['false_alarm_ci95'], 4)} "
            f"| {span(s.get('false_alarm_ci95_episodes'))} "
            f"| {_f(s['mean_regret'], 2)} | {s['events']} "
            f"| {ci(s['event_collision_rate'], s['event_collision_ci95'], 3)} "
            f"| {_f(s['collisions_per_km'])} | {_f(s['mean_ttc_below_0_95s_share'])} "
            f"| {_f(s['max_abs_jerk'], 2)} | {_f(s['mean_comfort_violation_share'])} |")
    lines += ["", "Columns:", ""]
    lines += [f"- **{name}**: {text}." for name, text in CONFLICT_DEFINITIONS]
    if any(s["conflict_pairs"] for s in rows):
        lines += ["", "![missed-conflict rate against false-alarm rate](conflicts.png)"]
    return lines + [""]


#: A method whose missed-conflict rate is at most the oracle's plus this much counts
#: as missing as few conflicts as the oracle (one percentage point; missing fewer than
#: the oracle is on the safe side and counts too).
NEAR_ORACLE = 0.01


def _group(s: dict) -> tuple:
    """What makes settings comparable: scenario, perception, miscalibration, latency
    (the setting's name without its hull and level)."""
    parts = s["setting"].split("/")
    scenario = s.get("scenario", "cruise")
    rest = [x for x in parts if x.startswith("m=") or x.startswith("L=")]
    return (scenario, s["perception"], *rest)


def comparisons(summary: dict) -> list[dict]:
    """Per group of comparable settings (:func:`_group`): each method's event
    collisions against median boxes' (one-sided Fisher exact p that median boxes
    collide more often) and its progress, and the method with the lowest false-alarm
    rate among those whose missed-conflict rate exceeds the oracle peer's of the same
    scenario by at most :data:`NEAR_ORACLE` (fewer misses than the oracle qualify)."""
    rows = summary["settings"]
    oracle = {s.get("scenario", "cruise"): s for s in rows if s["hull"] == "oracle"}
    groups: dict[tuple, list[dict]] = {}
    for s in rows:
        if s["hull"] not in PEERS:
            groups.setdefault(_group(s), []).append(s)
    out = []
    for key, ss in groups.items():
        med = next((s for s in ss if s["hull"] == "median"), None)
        tests = []
        for s in ss:
            if med is None or s is med or not (s.get("events") and med.get("events")):
                continue
            tests.append({"setting": s["setting"], "median_hits": med["event_collisions"],
                          "median_events": med["events"], "hits": s["event_collisions"],
                          "events": s["events"],
                          "p_median_more": fisher_greater(med["event_collisions"],
                                                          med["events"],
                                                          s["event_collisions"], s["events"]),
                          "progress_vs_oracle": s["progress_vs_oracle"]})
        orc = oracle.get(key[0])
        best = None
        if orc is not None and orc.get("missed_conflict_rate") is not None:
            near = [s for s in ss if s.get("missed_conflict_rate") is not None
                    and s.get("false_alarm_rate") is not None
                    and s["missed_conflict_rate"] - orc["missed_conflict_rate"]
                    <= NEAR_ORACLE]
            if near:
                b = min(near, key=lambda s: s["false_alarm_rate"])
                best = {"setting": b["setting"], "false_alarm_rate": b["false_alarm_rate"],
                        "missed_conflict_rate": b["missed_conflict_rate"],
                        "oracle_missed_conflict_rate": orc["missed_conflict_rate"],
                        "candidates": [s["setting"] for s in near]}
        out.append({"group": "/".join(key), "tests": tests, "lowest_false_alarm": best})
    return out


def comparison_markdown(summary: dict) -> list[str]:
    """The comparisons of :func:`comparisons` as markdown lines."""
    comps = [c for c in comparisons(summary) if c["tests"] or c["lowest_false_alarm"]]
    if not comps:
        return []
    lines = ["## Comparisons", "",
             "Event collisions against median boxes' (one-sided Fisher exact test that "
             "median boxes collide more often), and, per group, the method with the lowest "
             "false-alarm rate among those whose missed-conflict rate is at most "
             f"{NEAR_ORACLE * 100:g} point above the oracle's (fewer misses count too).",
             "",
             "| setting | event collisions | median boxes' | Fisher p (median more) "
             "| progress vs oracle |", "|---" * 5 + "|"]
    for c in comps:
        for t in c["tests"]:
            lines.append(f"| {t['setting']} | {t['hits']} / {t['events']} "
                         f"| {t['median_hits']} / {t['median_events']} "
                         f"| {t['p_median_more']:.3g} | {_f(t['progress_vs_oracle'])} |")
    lines.append("")
    for c in comps:
        b = c["lowest_false_alarm"]
        if b is None:
            lines.append(f"- {c['group']}: no method within {NEAR_ORACLE * 100:g} point of "
                         "the oracle's missed-conflict rate (or no oracle peer).")
        else:
            lines.append(f"- {c['group']}: lowest false-alarm rate near the oracle's "
                         f"missed-conflict rate ({b['oracle_missed_conflict_rate']:.4f}): "
                         f"{b['setting']} ({b['false_alarm_rate']:.4f}, missed "
                         f"{b['missed_conflict_rate']:.4f}; of "
                         f"{', '.join(b['candidates'])}).")
    return lines + [""]


def conflict_plot(summary: dict, path: Path) -> bool:
    """Missed-conflict rate against false-alarm rate per method, one panel per scenario,
    with Wilson 95% intervals; False (nothing written) when no pairs were scored."""
    rows = [s for s in summary["settings"] if s.get("conflict_pairs")]
    if not rows:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(s["scenario"] for s in rows))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(5.2 * len(scenarios) + 2.5, 4.4),
                             squeeze=False)
    labels = list(dict.fromkeys(s["setting"].split("/", 1)[1] for s in rows))
    colors = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")
    markers = "osD^v<>Ph*X"
    for ax, name in zip(axes[0], scenarios):
        for s in rows:
            if s["scenario"] != name:
                continue
            i = labels.index(s["setting"].split("/", 1)[1])
            x, y = s["false_alarm_rate"], s["missed_conflict_rate"]
            (xl, xh), (yl, yh) = s["false_alarm_ci95"], s["missed_conflict_ci95"]
            # Wilson bounds at k = 0 or k = n may round past the estimate by an ulp
            ax.errorbar(x, y, xerr=[[max(x - xl, 0.0)], [max(xh - x, 0.0)]],
                        yerr=[[max(y - yl, 0.0)], [max(yh - y, 0.0)]],
                        fmt=markers[i % len(markers)], color=colors(i % colors.N), capsize=3,
                        alpha=0.85, label=labels[i].replace("/", " "))
        ax.set_title(name)
        ax.set_xlabel("false-alarm rate (hulls block, truth free)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("missed-conflict rate (hulls free, truth collides)")
    handles, names = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in names:
                handles.append(h)
                names.append(lab)
    fig.legend(handles, names, fontsize=7, loc="center right", frameon=False)
    fig.tight_layout(rect=(0, 0, 1 - 2.3 / fig.get_figwidth(), 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def markdown(summary: dict, timings: Sequence[dict] = ()) -> str:
    """The report as markdown text: a single run (one setting besides the peers) is
    titled and worded as one; every column is defined below the table; without the
    oracle peer the progress column and the Pareto plot give way to a sentence."""
    own = [s for s in summary["settings"] if s["hull"] not in PEERS]
    single = len(own) <= 1
    has_progress = any(s["progress_vs_oracle"] is not None for s in summary["settings"])
    n_seeds = len(summary["seeds"])
    lines = [
        "# Closed-loop run" if single else "# Closed-loop sweep", "",
        (f"{summary['episodes']} episodes on {n_seeds} seed{'s' if n_seeds != 1 else ''}"
         + ("" if len(summary["settings"]) == 1 else "; every setting on the same seeds")
         + "." + ("" if has_progress else " Progress relative to the oracle is not measured: "
                  "the run has no oracle peer (it ran with --no-peers).")), "",
        "| setting | n | collision rate [95% CI] "
        + ("| progress vs oracle [95% CI] " if has_progress else "")
        + "| coverage | coverage @ horizon | hull/true area | blocked share | emergency share "
        "| median min TTC [s] | faults |",
        "|---" * (10 + has_progress) + "|",
    ]
    for s in summary["settings"]:
        ci, pci = s["collision_ci95"], s["progress_ci95"]
        faults = sum(s[c] for c in FAULT_COLUMNS)
        peer = s["hull"] in PEERS
        cov = ("n/a", "n/a") if peer else (_f(s["mean_coverage"]),
                                           _f(s["mean_coverage_horizon"]))
        prog = ""
        if has_progress:
            prog = (f"| {_f(s['progress_vs_oracle'])} [{_f(pci[0])}, {_f(pci[1])}] "
                    if pci[0] is not None else f"| {_f(s['progress_vs_oracle'])} ")
        lines.append(
            f"| {s['setting']} | {s['episodes']} | {_f(s['collision_rate'])} "
            f"[{_f(ci[0])}, {_f(ci[1])}] {prog}| {cov[0]} "
            f"| {cov[1]} | {'n/a' if peer else _f(s['mean_hull_area_ratio'], 2)} "
            f"| {_f(s['mean_blocked_share'])} | {_f(s['mean_emergency_share'])} "
            f"| {_f(s['median_min_ttc_s'], 2)} | {faults} |")
    if n_seeds == 1:
        lines += ["", "**Warning:** one episode per setting: a rate from one episode is 0 "
                  "or 1 and progress has no interval; run more --episodes before comparing "
                  "settings."]
    lines += ["", "Columns:", ""]
    lines += [f"- **{name}**: {text}." for name, text in COLUMN_DEFINITIONS
              if has_progress or name != "progress vs oracle"]
    lines.append("- A dash marks a value with nothing to measure (no pairs, or one episode "
                 "for an interval).")
    if timings:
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
    if has_progress:
        lines += ["", "![Pareto plot](pareto.png)", ""]
    else:
        lines += ["", "No Pareto plot: it plots collision rate against progress relative to "
                  "the oracle, which needs the oracle peer (run without --no-peers).", ""]
    lines += conflict_markdown(summary)
    lines += comparison_markdown(summary)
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


def write_report(out: Path, summary: dict, timings: Sequence[dict] = ()) -> list[str]:
    """Write ``report.md`` and, where there is something to plot, ``pareto.png``
    (a stale one from an earlier run is removed); returns the names written."""
    from uncertain_objects.cli_errors import atomic_write_text

    atomic_write_text(out / "report.md", markdown(summary, timings))
    written = ["report.md"]
    if any(s["progress_vs_oracle"] is not None for s in summary["settings"]):
        pareto_plot(summary, out / "pareto.png")
        written.append("pareto.png")
    else:
        (out / "pareto.png").unlink(missing_ok=True)
    if conflict_plot(summary, out / "conflicts.png"):
        written.append("conflicts.png")
    else:
        (out / "conflicts.png").unlink(missing_ok=True)
    return written

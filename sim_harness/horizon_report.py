"""``uncertain-objects sim horizon``: held-out coverage of forecast hulls per horizon step.

For one setting (scenario, perception, miscalibration, latency, tracker, forecast, level
p and risk allocation) the ``calibrated`` hull's horizon calibrator is fitted on held-out
episodes (:mod:`sim_harness.horizon_calibration`), then every hull method's forecast
hulls are scored on other held-out episodes: the share of (forecast, truth) pairs whose
true footprint lies inside the hull, per check time, with 95 % cluster-robust intervals
over episodes (:func:`uncertain_objects.stats.cluster_interval`). Writes
``horizon.json``, ``horizon.md`` and ``horizon.png`` to the output folder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sim_harness.calibrate import HELD_OUT_SEED
from sim_harness.config import SimConfig
from sim_harness.forecast_model import forecast_label
from sim_harness.horizon_calibration import (
    fit_episode_count,
    fit_horizon_calibration,
    horizon_coverage,
)

#: The scored episodes' seeds start here (the calibrator's are HELD_OUT_SEED onwards).
SCORE_SEED = HELD_OUT_SEED + 500_000


def horizon_table(cfg: SimConfig, methods, episodes: int, fit_episodes: int | None = None
                  ) -> dict:
    """Fit the horizon calibrator, score ``methods`` on ``episodes`` other episodes."""
    methods = list(methods)
    cal = fit_horizon_calibration(cfg, fit_episodes) if "calibrated" in methods else None
    res = horizon_coverage(cfg, methods, range(SCORE_SEED, SCORE_SEED + int(episodes)), cal)
    res["setting"] = {"scenario": cfg.scenario, "perception": cfg.perception,
                      "miscalibration": cfg.noise.miscalibration, "latency_s": cfg.latency_s,
                      "p": cfg.planner.p, "risk_allocation": cfg.planner.risk_allocation,
                      "forecast": forecast_label(cfg.tracker.forecast),
                      "lateral_noise": cfg.tracker.lateral_noise,
                      "episodes": int(episodes),
                      "fit_episodes": fit_episode_count(cfg, fit_episodes)}
    if cal is not None:
        res["calibration_pairs"] = list(cal.pairs)
    res["methods"] = methods
    return res


def write_horizon(out: Path, res: dict) -> list[Path]:
    """``horizon.json``, ``horizon.md`` (a table per method) and ``horizon.png``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "horizon.json", out / "horizon.md", out / "horizon.png"]
    paths[0].write_text(json.dumps(res, indent=1) + "\n")
    st = res["setting"]
    lines = [f"# Forecast hull coverage per horizon step: {st['scenario']}, {st['perception']} "
             f"perception, miscalibration {st['miscalibration']:g}", "",
             f"Forecast {st['forecast']}; risk allocation {st['risk_allocation']} (the level "
             f"per step below); the calibrated hull fitted on {st.get('fit_episodes', '?')} "
             f"held-out episodes, {st['episodes']} others scored. Intervals: "
             "95 % cluster-robust over episodes (pairs of one episode share its vehicles and "
             "scenes, so an interval over pairs, which the JSON keeps as wilson_lo / "
             "wilson_hi, would be too narrow).", "",
             "| t [s] | level | " + " | ".join(res["methods"]) + " | pairs |",
             "|---" * (len(res["methods"]) + 3) + "|"]
    for j, t in enumerate(res["times"]):
        cells = []
        for m in res["methods"]:
            r = res[m]
            cells.append(f"{r['coverage'][j]:.3f} [{r['lo'][j]:.3f}, {r['hi'][j]:.3f}]")
        n = res[res["methods"][0]]["n"][j]
        lines.append(f"| {t:.1f} | {res['levels'][j]:.4f} | " + " | ".join(cells) + f" | {n} |")
    paths[1].write_text("\n".join(lines) + "\n")
    _plot(paths[2], res)
    return paths


def _plot(path: Path, res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(res["times"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(t, res["levels"], "k--", label="level")
    for m in res["methods"]:
        r = res[m]
        ax.plot(t, r["coverage"], "o-", label=m, ms=3)
        ax.fill_between(t, r["lo"], r["hi"], alpha=0.2)
    ax.set_xlabel("forecast time ahead [s]")
    ax.set_ylabel("held-out coverage")
    st = res["setting"]
    ax.set_title(f"{st['scenario']}, {st['perception']}, m = {st['miscalibration']:g}")
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

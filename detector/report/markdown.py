"""``report.md``: the report's tables and figures as Markdown, from the report dict.

Every number shown is also in ``report.json`` (the dict this module formats); figures
are linked by their paths relative to the report folder.
"""

from __future__ import annotations

from detector.report.cache import CLASSES

__all__ = ["render_report"]


def _f(v, digits: int = 1, pct: bool = False) -> str:
    if v is None:
        return "–"
    if pct:
        return f"{100 * v:.{digits}f}"
    return f"{v:.{digits}f}"


def _cov_cell(c: dict) -> str:
    if c["coverage"] is None:
        return "–"
    lo, hi = c["ci95"]
    return f"{100 * c['coverage']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] (n={c['n']})"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _ap_table(report: dict) -> list[str]:
    head = ["Model", "Scheme", "T"] + [f"{c} AP40" for c in CLASSES] + \
        [f"{c} AP11" for c in CLASSES] + ["Time T passes [ms]", "Time 1 pass [ms]"]
    rows = []
    for name, m in report["models"].items():
        ap = m["ap"]
        t = m["timing"]
        scheme = str(m["mode"])
        if m.get("flip_classes"):
            look = "one pass" if m.get("flip_single_pass") else "same scheme"
            scheme += f" + mirror ({', '.join(m['flip_classes'])}; {look})"
        rows.append([f"{m['display_name']} (`{name}`)", scheme, str(m["T"])]
                    + [_f(ap[c]["ap40"]) for c in CLASSES] + [_f(ap[c]["ap11"]) for c in CLASSES]
                    + [_f(t["T"]["median_ms"], 0), _f(t["deterministic"]["median_ms"], 0)])
    return _table(head, rows)


def _convergence(report: dict) -> list[str]:
    lines = []
    for m in report["models"].values():
        c = m["convergence"]
        if not c:
            continue
        lines += [f"*{m['display_name']}* ({c['repeats']} runs per T, objects per T: "
                  f"{c['n_objects']}):", ""]
        if c["repeats"] < 2:
            lines += ["**Warning:** one run per T: a spread over runs needs at least two, "
                      "so the stds below are 0 by construction and say nothing about "
                      "convergence (rerun with --convergence-repeats 5).", ""]
        lines += _table(["T"] + [str(t) for t in c["T"]],
                        [["std score"] + [_f(v, 4) for v in c["score_std"]],
                         ["std TV"] + [_f(v, 4) for v in c["tv_std"]]])
        lines.append("")
    return lines or ["No configuration with dropout: T is ignored, nothing to converge.", ""]


def _coverage(m: dict) -> list[str]:
    cov = m["coverage"]
    ps = cov["p_levels"]
    lines = [f"{cov['n_matched']} matched detections; `paper` and `sampled` on a seeded "
             f"subsample of {cov['n_mc']} (at most {cov['max_mc']}). Cells: coverage [%] "
             f"[Clopper-Pearson 95 %] (n); then mean hull area / true footprint area.", ""]
    rows = []
    for meth in cov["methods"]:
        cells = [cov["table"][meth][str(p)]["all"] for p in ps]
        rows.append([meth] + [_cov_cell(c) for c in cells]
                    + [_f(c["mean_area_ratio"], 2) for c in cells])
    lines += _table(["method"] + [f"p={p}" for p in ps] + [f"area p={p}" for p in ps], rows)
    lines += ["", "By class (p = 0.9 and 0.95):", ""]
    rows = []
    for meth in cov["methods"]:
        for p in (0.9, 0.95):
            if str(p) not in cov["table"][meth]:
                continue
            t = cov["table"][meth][str(p)]
            rows.append([meth, str(p)] + [_cov_cell(t[c]) for c in CLASSES])
    lines += _table(["method", "p"] + list(CLASSES), rows)
    lines += ["", "By distance [m] (p = 0.95):", ""]
    rows = []
    for meth in cov["methods"]:
        if "0.95" not in cov["table"][meth]:
            continue
        t = cov["table"][meth]["0.95"]["by_distance"]
        rows.append([meth] + [_cov_cell(c) for c in t])
    edges = cov["distance_edges"]
    lines += _table(["method"] + [f"{edges[i]:g}-{edges[i + 1]:g}"
                                  for i in range(len(edges) - 1)], rows)
    return lines + [""]


def _headline(m: dict) -> list[str]:
    out = []
    for key, h in m.get("coverage_headline", {}).items():
        meth, p = key.split("@")
        name = {"joint": "uncalibrated joint", "calibrated": "calibrated joint"}[meth]
        out.append(f"- {name} hull at p = {p}: {100 * h['coverage']:.1f} % of "
                   f"{h['n']} true footprints inside (standard error at nominal "
                   f"{100 * h['se_at_nominal']:.1f} points); within 2 points of nominal: "
                   f"{'yes' if h['within_2_points'] else 'no'}")
    return out + [""] if out else []


def _rates(m: dict) -> list[str]:
    r = m["rates"]
    rows = []
    for c in ("all", *CLASSES):
        e = r[c]
        rows.append([c, f"{e['missed']['n']}", _f(e["missed"]["rate"], 1, True),
                     _f(e["missed_visible"]["rate"], 1, True), f"{e['false_positive']['n']}",
                     _f(e["false_positive"]["rate"], 1, True)])
    return _table(["class", "labelled", "missed [%]", "missed, reached by lidar [%]",
                   "detections", "no object [%]"], rows) + [""]


def _fig(path: str, caption: str) -> list[str]:
    return [f"![{caption}]({path})", "", f"*{caption}*", ""]


def render_report(report: dict) -> str:
    """The Markdown text of a report dict (as written to ``report.json``)."""
    s = report["settings"]
    lines = ["# Uncertainty evaluation", "",
             f"Data `{s['data']}`, split `{s['split']}`, frames {s['frames']}, T = {s['T']}. "
             "Matching rule: greedily by score, nearest same-class centre within 2 m (cars) "
             "or 1 m (pedestrians, cyclists). Covariances are the detector's own unless "
             "marked calibrated. Every number is in `report.json`.", ""]
    for w in report.get("warnings", []):
        lines += [f"> **Warning:** {w}", ""]
    lines += ["## Detection accuracy and inference time (cf. the paper's Table II)", "",
              "BEV AP at moderate difficulty [%]; median time per frame (grid map and "
              "post-processing included) with the configuration's MC scheme at T passes "
              "and with one deterministic pass (with the mirror augmentation, both looks: "
              "`detector.flip_tta`).", ""]
    lines += _ap_table(report) + [""]
    lines += ["## Number of forward passes", "",
              "Std over repeated runs of each reference object's score and total variance "
              "against T (the paper saw the estimates settle after about ten passes).", ""]
    if report["figures"].get("convergence"):
        lines += _fig(report["figures"]["convergence"], "Std of scores and of total "
                      "variance against the number of passes T")
    lines += _convergence(report)
    for name, m in report["models"].items():
        figs = m["figures"]
        lines += [f"## {m['display_name']} (`{name}`)", "",
                  f"{m['n_frames']} frames, {m['n_detections']} detections, "
                  f"{m['n_matched']} matched. Calibration: {m['calibration'] or 'none'}.", ""]
        lines += ["### Uncertainty against IoU, distance and heading", ""]
        lines += _fig(figs["iou"], "Entropy, epistemic and aleatoric total variance against "
                      "IoU (10 % bins), per class, with the IoU histogram")
        lines += _fig(figs["distance"], "Std of x, y, multiplicative std of l, w and total "
                      "variance against distance (matched detections), with the distance "
                      "histogram of labelled objects")
        lines += _fig(figs["base_angle"], "Heading uncertainty against the difference to the "
                      "nearest base angle (0 or 90 degrees)")
        lines += ["### Hull coverage", ""] + _headline(m) + _coverage(m)
        lines += _fig(figs["coverage"], "Coverage and area of the hull methods against "
                      "nominal p; the joint hull's coverage curve")
        lines += ["### Misses and false positives", "",
                  "Not part of any hull's p: the share of labelled objects (in the "
                  "detector's range) that no detection matched, and of detections with no "
                  "object.", ""] + _rates(m)
        lines += ["### Scenes", ""]
        lines += _fig(figs["scenes"], "Top views: ground truth (green), median box (blue), "
                      "95 % hull (red) and each detection's total variance")
    return "\n".join(lines) + "\n"

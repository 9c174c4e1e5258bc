"""Sweeps: settings x episode seeds, on a local process pool or as Ray tasks.

Every setting runs on the same episode seeds, so settings meet the same traffic.
Rows come back in (setting, seed) order whatever the backend, and are written with
exact float formatting, so the same seeds give a byte-identical ``episodes.csv``;
wall-clock timings go to ``timings.csv``.

Long sweeps keep a journal (one JSON line per finished episode, keyed by a hash of the
setting and the seed): an interrupted sweep resumed on the same journal runs only the
episodes it lacks, and episodes run seed by seed across the settings, so a sweep cut
short holds about as many episodes of every setting.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path

from sim_harness.config import SimConfig, idm_peer, oracle_peer
from sim_harness.episode import KEY_COLUMNS, STAGES, run_episode
from sim_harness.report import summarize, write_report
from uncertain_objects.cli_errors import atomic_write_text

BACKENDS = ("process", "ray")


def build_settings(base: SimConfig, hulls: Sequence[str], ps: Sequence[float],
                   miscalibrations: Sequence[float], peers: bool = True,
                   latencies: Sequence[float] = (0.0,)) -> list[SimConfig]:
    """Settings of a sweep: latencies x miscalibrations x hull methods x levels, then the
    peers.

    ``median`` has no level and appears once per miscalibration; the peers (our planner
    on oracle perception, highway-env's IDM ego; both without latency) appear once each.
    """
    out: list[SimConfig] = []
    for lat in latencies:
        for m in miscalibrations:
            noise = replace(base.noise, miscalibration=float(m))
            for h in hulls:
                for p in ([ps[0]] if h == "median" else ps):
                    out.append(replace(base, noise=noise, label="", latency_s=float(lat),
                                       planner=replace(base.planner, hull=h, p=float(p))))
    if peers:
        out += [oracle_peer(base), idm_peer(base)]
    return out


def _task(args: tuple[int, SimConfig, int]) -> tuple[int, int, dict, dict, list[dict]]:
    index, cfg, seed = args
    result = run_episode(cfg, seed)
    return index, seed, result.row, result.timings, [e.row() for e in result.events]


def setting_key(cfg: SimConfig) -> str:
    """A short hash of everything that shapes a setting's episodes (a changed setting
    gets a new key; the detector settings count only for detector perception)."""
    d = cfg.to_dict()
    if cfg.perception != "detector":
        d.pop("detector", None)
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def read_journal(path: Path) -> dict[tuple[str, int], tuple[dict, dict, list[dict]]]:
    """Finished episodes of a journal: (setting key, seed) -> (row, timings, events).

    A last line cut short by an interruption is skipped.
    """
    done: dict[tuple[str, int], tuple[dict, dict, list[dict]]] = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
            done[(rec["key"], int(rec["seed"]))] = (rec["row"], rec["timings"],
                                                    rec.get("events", []))
        except (ValueError, KeyError, TypeError):
            continue
    return done


def _ends_mid_line(path: Path) -> bool:
    """Whether a non-empty file's last byte is not a newline (an interrupted write)."""
    if not path.is_file() or path.stat().st_size == 0:
        return False
    with path.open("rb") as fh:
        fh.seek(-1, 2)
        return fh.read(1) != b"\n"


def run_sweep(settings: Sequence[SimConfig], seeds: Sequence[int], backend: str = "process",
              workers: int = 1, progress: bool = True, ray_address: str | None = None,
              journal: Path | None = None, events: list | None = None
              ) -> tuple[list[dict], list[dict]]:
    """Run every setting on every seed.

    Parameters
    ----------
    settings : the settings. seeds : the episode seeds, shared by all settings.
    backend : ``process`` (a local process pool; ``workers=1`` runs in this process)
        or ``ray`` (one Ray task per episode; local Ray unless ``ray_address``).
    workers : pool size for ``process``; CPUs of a local Ray.
    journal : a JSON-lines file; episodes already in it are not run again, and each
        finished episode is appended to it at once (None: no journal).
    events : a list to extend with one dict per event met (the setting's key columns,
        then the :class:`sim_harness.scenarios.Event` fields), in the rows' order.

    Returns
    -------
    rows : one per (setting, seed), in that order. timings : the same keys plus the
        wall time per stage [s].
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    keys = [setting_key(cfg) for cfg in settings]
    done = read_journal(journal) if journal is not None else {}
    results = [(i, int(s), *done[(keys[i], int(s))]) for s in seeds
               for i in range(len(settings)) if (keys[i], int(s)) in done]
    tasks = [(i, settings[i], int(s)) for s in seeds for i in range(len(settings))
             if (keys[i], int(s)) not in done]
    stream = (_run_ray(tasks, workers, progress, ray_address) if backend == "ray"
              else _run_pool(tasks, workers, progress))
    if journal is None:
        results += list(stream)
    else:
        journal.parent.mkdir(parents=True, exist_ok=True)
        torn = _ends_mid_line(journal)
        with journal.open("a") as fh:
            if torn:
                fh.write("\n")  # end a line cut short, so the next record stands alone
            for r in stream:
                results.append(r)
                fh.write(json.dumps({"key": keys[r[0]], "seed": r[1], "row": r[2],
                                     "timings": r[3], "events": r[4]}) + "\n")
                fh.flush()
    results.sort(key=lambda r: (r[0], r[1]))
    rows = [r[2] for r in results]
    timings = [{**{k: r[2][k] for k in KEY_COLUMNS}, **r[3]} for r in results]
    if events is not None:
        events.extend({**{k: r[2][k] for k in KEY_COLUMNS}, **e} for r in results
                      for e in r[4])
    return rows, timings


def _bar(total: int, progress: bool):
    from tqdm import tqdm

    # the total counts every setting's episodes, the oracle and IDM peers' included
    return tqdm(total=total, disable=not progress, unit="episode", dynamic_ncols=True,
                desc="episodes, all settings and peers")


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which stops the sweep in one piece."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_pool(tasks, workers: int, progress: bool) -> Iterable:
    with _bar(len(tasks), progress) as bar:
        if workers == 1:
            for t in tasks:
                yield _task(t)
                bar.update()
            return
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                   initializer=_ignore_sigint)
        try:
            for fut in as_completed([pool.submit(_task, t) for t in tasks]):
                yield fut.result()
                bar.update()
        finally:  # on Ctrl-C: drop the queued episodes, wait only for the running ones
            pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(tasks, workers: int, progress: bool, address: str | None) -> Iterable:
    import ray

    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(_task)
        pending = [remote.remote(t) for t in tasks]
        with _bar(len(tasks), progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield ray.get(ref)
                    bar.update()
    finally:
        if started:
            ray.shutdown()


def _fmt(value) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


def rows_to_csv(rows: Sequence[dict]) -> str:
    """CSV text with exact, platform-independent number formatting.

    The columns are the union of the rows' keys in first-seen order (detector
    perception times stages the other modes lack); a row without a column leaves its
    cell empty.
    """
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    columns = list(dict.fromkeys(c for r in rows for c in r))  # union, first-seen order
    writer.writerow(columns)
    for r in rows:
        writer.writerow([_fmt(r[c]) if c in r else "" for c in columns])
    return buf.getvalue()


def write_outputs(out: Path, rows: Sequence[dict], timings: Sequence[dict],
                  report: bool = True, events: Sequence[dict] | None = None) -> dict:
    """Write episodes.csv, timings.csv, summary.json (and report.md, pareto.png,
    conflicts.png; events.csv, one row per event met, when ``events`` are given)."""

    out.mkdir(parents=True, exist_ok=True)  # each file whole or not at all
    atomic_write_text(out / "episodes.csv", rows_to_csv(rows))
    if events is not None:
        atomic_write_text(out / "events.csv", rows_to_csv(events))
    atomic_write_text(out / "timings.csv", rows_to_csv(timings))
    summary = summarize(rows)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    if report:
        write_report(out, summary, timings)
    return summary


__all__ = ["BACKENDS", "STAGES", "build_settings", "read_journal", "rows_to_csv", "run_sweep",
           "setting_key", "write_outputs"]

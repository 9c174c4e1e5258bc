"""A forecast fitted to the simulator's own traffic: lane-aware process noise.

The tracker forecasts every vehicle at constant velocity with a white-noise
acceleration of one spectral density ``q`` on both axes, so the position error after
``tau`` seconds has variance ``q tau^3 / 3`` along and across the road alike. Traffic is
not like that: along the road IDM drivers speed up and brake; across it they hold the
lane centre and now and then change lane. This module measures the true
constant-velocity extrapolation errors of recorded highway-env traffic,

    e(t, tau) = p(t + tau) - p(t) - v(t) tau     (road frame, true p and v),

and fits (docs/design.md, "forecast fit"):

- ``q_lon``: longitudinal spectral density [m^2/s^3] over all windows;
- ``q_lat``: lateral spectral density of the lane-keeping windows;
- a lane-change mode: per horizon step the share of windows in which the vehicle
  changes lane (its highway-env target lane differs from its lane at some time in the
  window) and the second moment of their lateral error, and the lane-change rate
  ``lane_change_rate`` [1/s] (target-lane switches per vehicle-second);
- per horizon step, the empirical standard deviations and 95th percentiles.

:func:`predicted_covariance` turns the fit into a (T, 2, 2) position covariance per
horizon step (the lateral one the moment-matched mixture of keeping and changing lane);
:func:`mixture` gives the two lateral modes themselves. :func:`compare` scores a fit
and the tracker's ``q`` on held-out traffic. ``python -m sim_harness.forecast_fit``
records, fits, writes the fit to JSON and prints the comparison.

Frames: road frame, x along the road, y to the left [m].
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_harness.forecast_model import (  # noqa: F401  (the fit's model, re-exported)
    BUNDLED_DIR,
    FORMAT_VERSION,
    MODELS,
    Z95,
    ForecastFit,
    as_times,
    bundled_fit,
    constant_q_covariance,
    forecast_label,
    interp_steps,
    mixture,
    predicted_covariance,
)

#: The horizon the planner forecasts over [s].
HORIZON_S = 3.2
#: A vehicle further than this from its lane's centre is still changing lane [m].
SETTLED_OFFSET = 0.5


@dataclass(frozen=True)
class Errors:
    """True constant-velocity extrapolation errors per horizon step.

    Attributes
    ----------
    dt : policy step [s]. steps : (K,) horizon steps 1..K.
    lon, lat : K arrays of errors along and across the road [m], one per window.
    lane_change : K bool arrays, the window holds a lane change.
    """

    dt: float
    steps: np.ndarray
    lon: list[np.ndarray]
    lat: list[np.ndarray]
    lane_change: list[np.ndarray]

    @property
    def taus(self) -> np.ndarray:
        """(K,) horizon times [s]."""
        return self.dt * self.steps


def extrapolation_errors(tracks: Sequence, horizon_steps: int) -> tuple[Errors, float, int]:
    """Errors of every full window of every recorded vehicle.

    Parameters
    ----------
    tracks : recorded episodes (:class:`sim_harness.scenarios.drive.Traffic`; any object
        with ``xy``, ``velocity`` (S, N, 2), ``lane``, ``target_lane`` (S, N) int,
        ``present`` (S, N) bool, ``lanes_y`` (L,) and ``dt``).
    horizon_steps : K, windows of 1..K steps.

    A window holds a lane change when at some step in it the vehicle's lane differs
    from its lane at the start, its target lane differs from its lane, or it is more
    than :data:`SETTLED_OFFSET` from its lane's centre.

    Returns
    -------
    The :class:`Errors`, the observed vehicle-seconds [s] and the number of lane-change
    starts (target-lane switches) in them.
    """
    if not tracks:
        raise ValueError("need at least one recorded episode")
    if horizon_steps < 1:
        raise ValueError(f"horizon_steps must be >= 1, got {horizon_steps!r}")
    dt = float(tracks[0].dt)
    lon: list[list] = [[] for _ in range(horizon_steps)]
    lat: list[list] = [[] for _ in range(horizon_steps)]
    lc: list[list] = [[] for _ in range(horizon_steps)]
    exposure, starts = 0.0, 0
    for tr in tracks:
        if abs(tr.dt - dt) > 1e-12:
            raise ValueError(f"every episode needs the same dt, got {tr.dt} and {dt}")
        pres = np.asarray(tr.present, dtype=bool)
        both = pres[1:] & pres[:-1]
        exposure += dt * float(both.sum())
        starts += int(np.sum(both & (tr.target_lane[1:] != tr.target_lane[:-1])))
        lanes_y = np.asarray(tr.lanes_y, dtype=np.float64)
        offset = np.abs(tr.xy[..., 1] - lanes_y[np.clip(tr.lane, 0, lanes_y.size - 1)])
        # a lane change: its target lane differs, or it has not settled on its lane yet
        moving = (tr.lane != tr.target_lane) | ~pres | ~(offset <= SETTLED_OFFSET)
        n_s = pres.shape[0]
        for k in range(1, horizon_steps + 1):
            if n_s <= k:
                break
            ok = np.ones((n_s - k, pres.shape[1]), dtype=bool)
            change = np.zeros_like(ok)
            for j in range(k + 1):
                ok &= pres[j:n_s - k + j]
                change |= moving[j:n_s - k + j] | (tr.lane[j:n_s - k + j] != tr.lane[:n_s - k])
            e = tr.xy[k:] - tr.xy[:-k] - k * dt * tr.velocity[:-k]
            lon[k - 1].append(e[..., 0][ok])
            lat[k - 1].append(e[..., 1][ok])
            lc[k - 1].append(change[ok])
    out = Errors(dt=dt, steps=np.arange(1, horizon_steps + 1),
                 lon=[np.concatenate(a) if a else np.empty(0) for a in lon],
                 lat=[np.concatenate(a) if a else np.empty(0) for a in lat],
                 lane_change=[np.concatenate(a).astype(bool) if a else np.empty(0, bool)
                              for a in lc])
    return out, exposure, starts


def _density(errors: list[np.ndarray], taus: np.ndarray) -> float:
    """Pooled estimate ``sum e^2 / sum tau^3 / 3`` over every window of every step."""
    num = sum(float(np.sum(e ** 2)) for e in errors)
    den = sum(e.size * t ** 3 / 3.0 for e, t in zip(errors, taus))
    if den <= 0:
        raise ValueError("no windows to fit")
    return num / den


def fit(errors: Errors, exposure_s: float, lane_change_starts: int,
        source: str = "") -> ForecastFit:
    """Fit the forecast to extrapolation errors (:func:`extrapolation_errors`)."""
    taus = errors.taus
    keep = [lat[~c] for lat, c in zip(errors.lat, errors.lane_change)]
    change = [lat[c] for lat, c in zip(errors.lat, errors.lane_change)]
    n = np.array([e.size for e in errors.lon])
    if np.any(n == 0):
        raise ValueError(f"every horizon step needs windows, got counts {n.tolist()}")

    def rms(a):
        return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")

    def p95(a):
        return float(np.quantile(np.abs(a), 0.95)) if a.size else float("nan")

    return ForecastFit(
        q_lon=_density(errors.lon, taus), q_lat=_density(keep, taus),
        lane_change_rate=lane_change_starts / exposure_s if exposure_s > 0 else 0.0,
        taus=tuple(float(t) for t in taus),
        lane_change_share=tuple(float(np.mean(c)) for c in errors.lane_change),
        lane_change_m2=tuple(float(np.mean(c ** 2)) if c.size else 0.0 for c in change),
        lon_std=tuple(rms(e) for e in errors.lon), lat_std=tuple(rms(e) for e in errors.lat),
        lon_p95=tuple(p95(e) for e in errors.lon), lat_p95=tuple(p95(e) for e in errors.lat),
        windows=tuple(int(x) for x in n), source=source)


def half_widths(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """95 % half-widths (1.96 sigma) on each axis of (K, 2, 2) covariances [m]."""
    cov = np.asarray(cov, dtype=np.float64)
    return Z95 * np.sqrt(cov[:, 0, 0]), Z95 * np.sqrt(cov[:, 1, 1])


def mixture_half_width(fit: ForecastFit, times, level: float = 0.95) -> np.ndarray:
    """Lateral half-width (T,) [m] that the two-mode mixture puts ``level`` inside.

    Solves ``sum_m w_m P(|N(0, v_m)| <= h) = level`` by bisection; narrower than the
    moment-matched Gaussian when lane changes are rarer than ``1 - level``.
    """
    from scipy.special import erf

    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    w, v = mixture(fit, times)
    sd = np.sqrt(np.maximum(v, 1e-300))
    lo, hi = np.zeros(w.shape[0]), 10.0 * sd.max(axis=1) + 1e-9
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        inside = np.sum(w * erf(mid[:, None] / (np.sqrt(2.0) * sd)), axis=1)
        lo, hi = np.where(inside < level, mid, lo), np.where(inside < level, hi, mid)
    return hi


def compare(errors: Errors, halves: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict:
    """Score forecasts' 95 % intervals on held-out errors, per horizon step.

    Parameters
    ----------
    errors : held-out :class:`Errors`.
    halves : name -> (lon_half, lat_half), each (K,) 95 % half-widths [m] at
        ``errors.taus`` (:func:`half_widths`, :func:`mixture_half_width`).

    Returns
    -------
    dict with ``taus``, the empirical ``lon_p95`` / ``lat_p95`` [m], ``windows`` and,
    per forecast, its half-widths ``lon_half`` / ``lat_half`` and the shares of windows
    inside them, ``lon_cover`` / ``lat_cover``.
    """
    out = {"taus": errors.taus.tolist(),
           "lon_p95": [float(np.quantile(np.abs(e), 0.95)) for e in errors.lon],
           "lat_p95": [float(np.quantile(np.abs(e), 0.95)) for e in errors.lat],
           "windows": [int(e.size) for e in errors.lon]}
    k = errors.steps.size
    for name, (lon_h, lat_h) in halves.items():
        lon_h, lat_h = np.asarray(lon_h, dtype=np.float64), np.asarray(lat_h, dtype=np.float64)
        if lon_h.shape != (k,) or lat_h.shape != (k,):
            raise ValueError(f"{name}: half-widths must be ({k},), got {lon_h.shape}, "
                             f"{lat_h.shape}")
        out[name] = {
            "lon_half": lon_h.tolist(), "lat_half": lat_h.tolist(),
            "lon_cover": [float(np.mean(np.abs(e) <= h)) for e, h in zip(errors.lon, lon_h)],
            "lat_cover": [float(np.mean(np.abs(e) <= h)) for e, h in zip(errors.lat, lat_h)],
        }
    return out


def record(scenario, seeds: Sequence[int], duration: float | None = None,
           ego: str = "idm") -> list:
    """Recorded traffic of ``scenario`` on ``seeds`` (:func:`sim_harness.scenarios.drive.drive`).

    Every vehicle is recorded, a scenario's scripted actors included (``cruise`` and
    ``dense`` have none).
    """
    from sim_harness.scenarios.drive import drive

    return [drive(scenario, int(s), ego=ego, duration=duration).traffic for s in seeds]


def main(argv: Sequence[str] | None = None) -> dict:
    """Record, fit, write the fit and compare it with the tracker's q on held-out seeds."""
    from sim_harness.scenarios import SCENARIOS, get_scenario

    ap = argparse.ArgumentParser(prog="python -m sim_harness.forecast_fit",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cruise", choices=list(SCENARIOS))
    ap.add_argument("--episodes", type=int, default=20, help="fitting episodes")
    ap.add_argument("--held-out", type=int, default=10, help="held-out episodes")
    ap.add_argument("--duration", type=float, default=30.0, help="episode length [s]")
    ap.add_argument("--seed", type=int, default=0, help="first fitting seed")
    ap.add_argument("--ego", default="idm", choices=["constant", "reference", "idm"])
    ap.add_argument("--q", type=float, default=0.5, help="the tracker's q to compare with")
    ap.add_argument("--out", required=True, help="JSON file for the fit")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.held_out < 1:
        raise SystemExit("--episodes and --held-out must be >= 1")
    sc = get_scenario(args.scenario)
    steps = int(round(HORIZON_S / sc.env.dt))
    train = record(sc, range(args.seed, args.seed + args.episodes), args.duration, args.ego)
    err, exposure, starts = extrapolation_errors(train, steps)
    source = (f"{args.scenario}, seeds {args.seed}..{args.seed + args.episodes - 1}, "
              f"{args.duration:g} s, ego {args.ego}")
    result = fit(err, exposure, starts, source=source)
    result.to_json(args.out)
    first = args.seed + args.episodes
    held = record(sc, range(first, first + args.held_out), args.duration, args.ego)
    herr, _, _ = extrapolation_errors(held, steps)
    taus = herr.taus
    q_name = f"q={args.q:g}"
    moment = half_widths(predicted_covariance(result, taus))
    table = compare(herr, {
        "moment": moment,
        "mixture": (moment[0], mixture_half_width(result, taus)),
        "quantile": half_widths(predicted_covariance(result, taus, "quantile")),
        q_name: half_widths(constant_q_covariance(args.q, taus))})
    print(f"fit: q_lon={result.q_lon:.4f} q_lat={result.q_lat:.5f} m^2/s^3, "
          f"lane changes {result.lane_change_rate:.4f} /s ({starts} in {exposure:.0f} "
          f"vehicle-s); written to {args.out}")
    print(f"held-out: {herr.lon[-1].size} windows at {taus[-1]:.1f} s; lane-change share "
          f"of the fit's windows at {taus[-1]:.1f} s: {result.lane_change_share[-1]:.3f}")
    names = ("moment", "mixture", "quantile", q_name)
    print("95 % half-widths [m] and held-out coverage, lon | lat, per forecast: "
          + ", ".join(names) + " (moment: q_lon and the moment-matched lateral mixture;"
          " mixture: the same q_lon and the mixture's own lateral 95 % interval)")
    print("tau[s] p95_lon p95_lat | " + " | ".join(f"{n:>29s}" for n in names))
    for k in range(taus.size):
        cells = [f"{table[n]['lon_half'][k]:6.3f} {table[n]['lon_cover'][k]:5.3f} "
                 f"{table[n]['lat_half'][k]:6.3f} {table[n]['lat_cover'][k]:5.3f}"
                 for n in names]
        print(f"{taus[k]:6.1f} {table['lon_p95'][k]:7.3f} {table['lat_p95'][k]:7.3f} | "
              + " | ".join(f"{c:>29s}" for c in cells))
    return table


if __name__ == "__main__":
    main()

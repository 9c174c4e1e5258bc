"""The fitted forecast model: its parameters and the covariance it predicts.

:class:`ForecastFit` holds a fit of the simulator's traffic made by
:mod:`sim_harness.forecast_fit` (its docstring describes the fit); this module, which
imports nothing of the harness, turns it into forecast-error covariances per horizon
time (:func:`predicted_covariance`) and loads the bundled fits (:func:`bundled_fit`).

Frames: road frame, x along the road, y to the left [m].
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
#: The bundled fits, one per scenario (``<scenario>.json``), made by
#: ``python -m sim_harness.forecast_fit`` (docs/design.md, "forecast fit").
BUNDLED_DIR = Path(__file__).resolve().parent / "forecasts"
#: The z of a two-sided 95 % Gaussian interval.
Z95 = 1.959963984540054


@dataclass(frozen=True)
class ForecastFit:
    """The fitted forecast (see the module docstring).

    Attributes
    ----------
    q_lon, q_lat : spectral densities [m^2/s^3]. lane_change_rate : [1/s].
    taus : (K,) horizon times [s]. lane_change_share : (K,) share of windows with a
    lane change. lane_change_m2 : (K,) mean squared lateral error of those [m^2].
    lon_std, lat_std : (K,) empirical RMS errors [m]. lon_p95, lat_p95 : (K,) 95th
    percentiles of the absolute errors [m]. windows : (K,) windows per step.
    source : what the fit was made on.
    """

    q_lon: float
    q_lat: float
    lane_change_rate: float
    taus: tuple[float, ...]
    lane_change_share: tuple[float, ...]
    lane_change_m2: tuple[float, ...]
    lon_std: tuple[float, ...]
    lat_std: tuple[float, ...]
    lon_p95: tuple[float, ...]
    lat_p95: tuple[float, ...]
    windows: tuple[int, ...]
    source: str = ""

    def to_json(self, path: str | Path) -> None:
        """Write the fit (format version :data:`FORMAT_VERSION`)."""
        d = {"format_version": FORMAT_VERSION, **asdict(self)}
        Path(path).write_text(json.dumps(d, indent=1) + "\n")

    @classmethod
    def from_json(cls, path: str | Path) -> ForecastFit:
        d = json.loads(Path(path).read_text())
        if d.pop("format_version", None) != FORMAT_VERSION:
            raise ValueError(f"{path}: not a forecast fit of format {FORMAT_VERSION}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def bundled_fit(scenario: str) -> ForecastFit:
    """The bundled fit of a scenario's traffic (``sim_harness/forecasts/<name>.json``)."""
    path = BUNDLED_DIR / f"{scenario}.json"
    if not path.is_file():
        have = sorted(p.stem for p in BUNDLED_DIR.glob("*.json"))
        raise ValueError(f"no bundled forecast fit for scenario {scenario!r}; bundled: "
                         f"{', '.join(have) or 'none'} (make one with python -m "
                         f"sim_harness.forecast_fit --scenario {scenario} --out FILE)")
    return ForecastFit.from_json(path)


def forecast_label(fit: ForecastFit | None) -> str:
    """The ``forecast`` column of an episode row: ``constant`` (the tracker's
    white-noise model) or ``fitted (<source>)``."""
    if fit is None:
        return "constant"
    return f"fitted ({fit.source})" if fit.source else "fitted"


def interp_steps(fit: ForecastFit, values, times: np.ndarray) -> np.ndarray:
    """Linear in tau from 0 at tau = 0 through the fitted steps, held beyond the last."""
    return np.interp(times, np.concatenate([[0.0], fit.taus]),
                     np.concatenate([[0.0], np.asarray(values, dtype=np.float64)]))


def mixture(fit: ForecastFit, times) -> tuple[np.ndarray, np.ndarray]:
    """The lateral modes per horizon time: weights and variances (T, 2) [-, m^2].

    Column 0 keeps the lane (white-noise acceleration at ``q_lat``), column 1 changes
    lane (zero-mean, the fitted second moment: left and right alike on average).
    """
    t = as_times(times)
    share = np.clip(interp_steps(fit, fit.lane_change_share, t), 0.0, 1.0)
    keep_var = fit.q_lat * t ** 3 / 3.0
    change_var = np.maximum(interp_steps(fit, fit.lane_change_m2, t), keep_var)
    return np.stack([1.0 - share, share], -1), np.stack([keep_var, change_var], -1)


MODELS = ("mixture", "quantile", "lane_keep")


def predicted_covariance(fit: ForecastFit, times, model: str = "mixture") -> np.ndarray:
    """Position covariance (T, 2, 2) [m^2] of the forecast error at ``times`` [s].

    ``mixture``: longitudinal ``q_lon tau^3 / 3``, lateral the moment-matched mixture
    of :func:`mixture`. ``quantile``: per horizon step, the Gaussian whose 95 % interval
    is the fitted 95th percentile on each axis (``p95 / 1.96``; interpolated in tau),
    a per-step calibration of the same errors. ``lane_keep``: the mixture's
    lane-keeping mode alone (``q_lat tau^3 / 3`` across the road): lane changes, a few
    per cent of the windows, are left to the hull's level (a conformal level fitted on
    all forecasts, lane changes included, charges them to its miss budget) instead of
    widening every forecast to their second moment. Add the track's own propagated
    covariance for a track forecast.
    """
    t = as_times(times)
    cov = np.zeros((t.size, 2, 2))
    if model == "mixture":
        w, v = mixture(fit, t)
        cov[:, 0, 0] = fit.q_lon * t ** 3 / 3.0
        cov[:, 1, 1] = np.sum(w * v, axis=-1)
    elif model == "lane_keep":
        cov[:, 0, 0] = fit.q_lon * t ** 3 / 3.0
        cov[:, 1, 1] = fit.q_lat * t ** 3 / 3.0
    elif model == "quantile":
        cov[:, 0, 0] = (interp_steps(fit, fit.lon_p95, t) / Z95) ** 2
        cov[:, 1, 1] = (interp_steps(fit, fit.lat_p95, t) / Z95) ** 2
    else:
        raise ValueError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    return cov


def constant_q_covariance(q: float, times) -> np.ndarray:
    """The tracker's forecast error covariance (T, 2, 2): ``q tau^3 / 3`` on both axes."""
    if not q > 0:
        raise ValueError(f"q must be positive, got {q!r}")
    t = as_times(times)
    cov = np.zeros((t.size, 2, 2))
    cov[:, 0, 0] = cov[:, 1, 1] = q * t ** 3 / 3.0
    return cov


def as_times(times) -> np.ndarray:
    t = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if t.ndim != 1 or np.any(~np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"times must be finite and >= 0, got {times!r}")
    return t

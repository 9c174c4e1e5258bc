"""Track forecasts with a fitted traffic model, per-step hull levels (risk allocation) and
the per-horizon-step calibration of the ``calibrated`` hull."""

from dataclasses import replace

import numpy as np
import pytest

from sim_harness.config import EnvConfig, PlannerConfig, SimConfig, TrackerConfig
from sim_harness.forecast import predict_tracks
from sim_harness.forecast_model import ForecastFit, bundled_fit, forecast_label
from sim_harness.horizon_calibration import (
    HorizonCalibrator,
    calibration_key,
    fit_horizon_calibration,
    forecast_pairs,
    horizon_coverage,
)
from sim_harness.planner import Planner
from sim_harness.risk_allocation import horizon_levels
from sim_harness.tracker import Tracks
from uncertain_objects import Calibrator, UncertainBoxes

TAUS = (1.0, 2.0)


def _fit(q_lon=0.3, q_lat=0.01, share=(0.1, 0.2), m2=(1.5, 6.0)) -> ForecastFit:
    return ForecastFit(q_lon=q_lon, q_lat=q_lat, lane_change_rate=0.01, taus=TAUS,
                       lane_change_share=share, lane_change_m2=m2, lon_std=(0, 0),
                       lat_std=(0, 0), lon_p95=(0, 0), lat_p95=(0, 0), windows=(9, 9),
                       source="test")


def _tracks(n=2) -> Tracks:
    x = np.column_stack([np.arange(n) * 20.0, np.zeros(n), np.full(n, 10.0), np.zeros(n)])
    P = np.tile(np.diag([0.04, 0.09, 0.25, 0.16]), (n, 1, 1))
    P[:, 0, 2] = P[:, 2, 0] = 0.05
    shape_mean = np.tile([np.log(4.5), np.log(1.9), 0.0, 1.0], (n, 1))
    shape_cov = np.tile(np.diag([1e-3, 1e-3, 1e-3, 1e-3]), (n, 1, 1))
    return Tracks(ids=np.arange(n), x=x, P=P, shape_mean=shape_mean, shape_cov=shape_cov,
                  misses=np.zeros(n, dtype=np.int64), hits=np.full(n, 5),
                  truth=np.arange(n))


def test_fitted_forecast_adds_the_traffic_error_to_the_estimation_error():
    tracks, fit = _tracks(), _fit()
    times = np.array([0.0, 1.0, 2.0])
    fitted = predict_tracks(tracks, times, 0.5, forecast=fit)
    const = predict_tracks(tracks, times, 0.5)
    for t, f, c in zip(times, fitted, const):
        np.testing.assert_allclose(f.mean, c.mean)  # the same constant-velocity means
        # estimation part by hand: x + t vx, y + t vy with the state covariance
        F = np.array([[1, 0, t, 0], [0, 1, 0, t]])
        est = F @ tracks.P[0] @ F.T
        k = int(round(t))
        lat = 0.0 if k == 0 else ((1 - fit.lane_change_share[k - 1]) * fit.q_lat * t ** 3 / 3
                                   + fit.lane_change_share[k - 1] * fit.lane_change_m2[k - 1])
        want = est + np.diag([fit.q_lon * t ** 3 / 3, lat])
        np.testing.assert_allclose(f.cov[0, :2, :2], want, rtol=1e-12, atol=1e-15)
        # the constant model adds q t^3 / 3 on both axes instead
        np.testing.assert_allclose(c.cov[0, :2, :2], est + np.eye(2) * 0.5 * t ** 3 / 3,
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(f.cov[:, 2:, 2:], c.cov[:, 2:, 2:])  # shape untouched


def test_bundled_fits_load_and_label():
    fit = bundled_fit("cut_in")
    assert fit.q_lon > 0 and fit.q_lat > 0 and len(fit.taus) == 16
    assert forecast_label(None) == "constant" and forecast_label(fit).startswith("fitted (")
    with pytest.raises(ValueError, match="no bundled forecast fit"):
        bundled_fit("no_such_scenario")
    with pytest.raises(ValueError, match="forecast must be a ForecastFit"):
        TrackerConfig(forecast={"q_lon": 1.0})


@pytest.mark.parametrize("p,n", [(0.95, 8), (0.9, 4), (0.99, 16)])
def test_linear_allocation_spends_the_uniform_budget(p, n):
    lv = horizon_levels(p, 0.4, n, "linear")
    assert lv.shape == (n + 1,) and lv[0] == lv[1]
    # the J check steps' miss probabilities add to J (1 - p), never more
    assert np.sum(1 - lv[1:]) <= n * (1 - p) * (1 + 1e-12)
    assert np.sum(1 - lv[1:]) == pytest.approx(n * (1 - p), rel=1e-9)
    assert np.all(np.diff(lv[1:]) < 0)  # far steps take more of the budget
    assert lv[1] > p > lv[-1]
    np.testing.assert_array_equal(horizon_levels(p, 0.4, n), np.full(n + 1, p))
    with pytest.raises(ValueError, match="miss probability >= 1"):
        horizon_levels(0.3, 0.4, 16, "linear")
    with pytest.raises(ValueError, match="risk_allocation"):
        PlannerConfig(risk_allocation="quadratic")


def _box(x=30.0, std=0.5):
    mean = np.array([[x, 0.0, np.log(4.5), np.log(1.9), 0.0, 1.0]])
    cov = np.diag([std ** 2, std ** 2, 1e-3, 1e-3, 1e-3, 1e-3])[None]
    return UncertainBoxes(mean, cov=cov, labels=["Car"])


def _calibrator(scale: float) -> Calibrator:
    """A calibrator whose variance scale is about ``scale`` (truth drawn that wide)."""
    rng = np.random.default_rng(int(scale * 10))
    n = 400
    mean = np.tile([0.0, 0.0, np.log(4.0), np.log(2.0), 0.0, 1.0], (n, 1))
    cov = np.tile(np.diag([0.04, 0.04, 1e-4, 1e-4, 1e-4, 1e-4]), (n, 1, 1))
    truth = mean.copy()
    truth[:, :2] += rng.normal(size=(n, 2)) * 0.2 * np.sqrt(scale)
    return Calibrator.fit(UncertainBoxes(mean, cov=cov), truth, p_levels=(0.9, 0.95))


def test_planner_uses_each_steps_calibrator_and_level():
    env = EnvConfig()
    narrow, wide = _calibrator(1.0), _calibrator(9.0)
    cfg = PlannerConfig(hull="calibrated", p=0.95)
    probe = Planner(cfg, env, calibrator=narrow)
    cals = tuple(wide if j == probe.J else narrow for j in range(probe.J + 1))
    hc = HorizonCalibrator(tuple(probe.check_times), cals, (400,) * (probe.J + 1))
    planner = Planner(cfg, env, calibrator=hc)
    assert planner.per_step
    box = _box()
    a0 = planner.hulls(box, 0).area[0]
    aJ = planner.hulls(box, planner.J).area[0]
    assert aJ > 2.0 * a0  # the last step's calibrator scales the variance ~9x
    assert a0 == pytest.approx(Planner(cfg, env, calibrator=narrow).hulls(box).area[0])
    with pytest.raises(ValueError, match="step"):
        planner.hulls(box)
    with pytest.raises(ValueError, match="horizon step"):
        hc.at(planner.J + 1)
    # per-step levels: the linear allocation's near steps get larger joint hulls
    lin = Planner(PlannerConfig(hull="joint", p=0.95, risk_allocation="linear"), env)
    assert lin.per_step
    uni = Planner(PlannerConfig(hull="joint", p=0.95), env)
    assert lin.hulls(box, 1).area[0] > uni.hulls(box).area[0] > lin.hulls(box, lin.J).area[0]


def _short(scenario="cut_in", **planner) -> SimConfig:
    from sim_harness.scenarios import get_scenario

    env = replace(get_scenario(scenario).env, duration=8.0)
    return SimConfig(env=env, scenario=scenario,
                     planner=PlannerConfig(hull="calibrated", p=0.9, **planner))


def test_forecast_pairs_match_forecasts_with_their_vehicles_later():
    cfg = _short()
    pairs = forecast_pairs(cfg, [1_000_000])
    assert pairs.times[0] == 0.0 and pairs.times.size == 9
    n = [len(pairs.step(j)[0]) for j in range(pairs.times.size)]
    assert n[0] > 50 and all(a >= b for a, b in zip(n, n[1:]))  # later steps: fewer
    bx, truth = pairs.step(0)
    # now: the forecast is the track itself, its centre near the true centre
    err = np.hypot(*(bx.mean[:, :2] - truth.mean(axis=1)).T)
    assert np.median(err) < 0.5
    bx, truth = pairs.step(pairs.times.size - 1)
    err_far = np.hypot(*(bx.mean[:, :2] - truth.mean(axis=1)).T)
    assert np.median(err_far) > np.median(err)  # 3.2 s ahead the error has grown
    assert np.all(np.hypot(*bx.origin) == 0)  # ego-centred at forecast time


def test_horizon_coverage_pools_its_episodes_and_intervals_span_them():
    """Coverage per step is the pooled share over the episodes' pairs; each pair knows
    its episode; the interval is over episodes (wider than the one over pairs when the
    episodes differ) and holds the pooled share."""
    cfg = _short()
    seeds = [1_000_000, 1_000_001, 1_000_002]
    res = horizon_coverage(cfg, ["joint"], seeds)
    pairs = forecast_pairs(cfg, seeds)
    for j in (0, 4, 8):
        r = res["joint"]
        ep = pairs.episode_of(j)
        assert ep.size == r["n"][j] and set(ep.tolist()) <= {0, 1, 2}
        per = np.array(r["per_episode"][j])
        ne = np.bincount(ep, minlength=3)
        assert r["coverage"][j] == pytest.approx(float(np.nansum(per * ne) / ne.sum()))
        assert r["lo"][j] <= r["coverage"][j] <= r["hi"][j]
        if np.nanmax(per) - np.nanmin(per) > 0.05:
            assert r["hi"][j] - r["lo"][j] > r["wilson_hi"][j] - r["wilson_lo"][j]
    one = horizon_coverage(cfg, ["joint"], seeds[:1])  # one episode: no spread to show
    assert np.isnan(one["joint"]["lo"][0]) and np.isfinite(one["joint"]["wilson_lo"][0])


def test_horizon_table_records_how_many_episodes_it_fitted_on(tmp_path):
    from sim_harness.horizon_report import horizon_table, write_horizon

    cfg = _short()
    res = horizon_table(cfg, ["calibrated"], 2, fit_episodes=1)
    assert res["setting"]["fit_episodes"] == 1 and res["setting"]["episodes"] == 2
    assert horizon_table(cfg, ["median"], 2)["setting"]["fit_episodes"] == 3  # noise default
    md = write_horizon(tmp_path, res)[1].read_text()
    assert "fitted on 1 held-out episodes, 2 others scored" in md


def test_horizon_calibration_holds_its_level_on_its_own_pairs():
    """Split conformal: on its calibration pairs each step's hull holds at least
    ceil((n + 1) p) / n of them per class and distance bin, so at least p overall; the
    calibrators differ by step (the far steps need larger scales)."""
    cfg = _short()
    hc = fit_horizon_calibration(cfg, episodes=1)
    assert fit_horizon_calibration(replace(cfg, label="other"), episodes=1) is hc  # cached
    assert calibration_key(replace(cfg, planner=replace(cfg.planner, hull="joint"))) \
        == calibration_key(cfg)
    pairs = forecast_pairs(calibration_key(cfg), [1_000_000])  # its fitting episode
    for j in (0, pairs.times.size - 1):
        bx, truth = pairs.step(j)
        h = hc.at(j).hulls(bx, 0.9)
        assert np.mean(h.contains(truth)) >= 0.9
    # the steps need calibrations of their own: position scales a factor apart
    s = [hc.at(j).scales("Car")[0] for j in range(pairs.times.size)]
    assert max(s) > 1.5 * min(s)


def test_the_horizon_calibration_can_drive_another_scenarios_traffic():
    """``calibration_scenario``: the calibration drives that scenario's script on the
    setting's scene; here nominal traffic instead of braking_lead's hazard, whose hard
    braking makes far forecast errors the nominal traffic never has."""
    cfg = _short("braking_lead")
    own = calibration_key(cfg)
    assert own.scenario == cfg.calibrated_on == "braking_lead"
    assert calibration_key(replace(cfg, calibration_scenario="braking_lead")) == own
    nominal = calibration_key(replace(cfg, calibration_scenario="cruise"))
    assert nominal.scenario == "cruise" and nominal.calibration_scenario is None
    assert nominal.env == own.env  # the setting's scene, another script
    far = []
    for key in (own, nominal):
        pairs = forecast_pairs(key, [1_000_000])
        bx, truth = pairs.step(pairs.times.size - 1)
        # the 90th percentile of the along-road error 3.2 s ahead (measured: 13.5 m and
        # 2.2 m; the largest nominal errors are young tracks')
        far.append(np.quantile(np.abs(bx.mean[:, 0] - truth.mean(axis=1)[:, 0]), 0.9))
    assert far[0] > 8.0 and far[1] < 4.0
    with pytest.raises(ValueError, match="calibration_scenario"):
        SimConfig(calibration_scenario="merge")

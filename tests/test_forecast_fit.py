"""The lane-aware forecast fit (sim_harness.forecast_fit)."""

from dataclasses import dataclass

import numpy as np
import pytest

from sim_harness import forecast_fit as ff

DT = 0.2
K = 16  # 3.2 s
LANE_W = 4.0


@dataclass(frozen=True)
class Tracks:
    """The fields extrapolation_errors reads."""

    xy: np.ndarray
    velocity: np.ndarray
    lane: np.ndarray
    target_lane: np.ndarray
    present: np.ndarray
    lanes_y: np.ndarray
    dt: float = DT


def wna(rng, q, n_tracks, n_steps):
    """Exact discrete white-noise-acceleration paths (n_steps, n_tracks): position, speed."""
    Q = q * np.array([[DT ** 3 / 3, DT ** 2 / 2], [DT ** 2 / 2, DT]])
    w = rng.multivariate_normal(np.zeros(2), Q, size=(n_steps - 1, n_tracks))
    p, v = np.zeros((n_steps, n_tracks)), np.zeros((n_steps, n_tracks))
    for t in range(1, n_steps):
        p[t] = p[t - 1] + DT * v[t - 1] + w[t - 1, :, 0]
        v[t] = v[t - 1] + w[t - 1, :, 1]
    return p, v


def synthetic(seed, n_tracks, q_lon, q_lat, rate, n_steps=K + 1, lc_s=3.0):
    """Independent short tracks with WNA on both axes and Poisson lane changes.

    A lane change starts at each step with probability ``rate * DT``, toward a random
    side, and moves the target lane by one at once and the position by a quintic of
    one lane width over ``lc_s``; concurrent changes add up.
    """
    rng = np.random.default_rng(seed)
    px, vx = wna(rng, q_lon, n_tracks, n_steps)
    py, vy = wna(rng, q_lat, n_tracks, n_steps)
    px += 25.0 * DT * np.arange(n_steps)[:, None]
    vx += 25.0
    start = rng.uniform(size=(n_steps - 1, n_tracks)) < rate * DT
    side = rng.choice([-1.0, 1.0], size=(n_steps - 1, n_tracks))
    t = DT * np.arange(n_steps)
    n_lanes = 41
    home = n_lanes // 2
    target = np.full((n_steps, n_tracks), home)
    for s in range(n_steps - 1):
        target[s + 1:] += (start[s] * side[s]).astype(int)[None]
        u = np.clip((t - t[s + 1]) / lc_s, 0.0, 1.0)[:, None]
        shape = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
        rate_shape = (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / lc_s * (u < 1)
        # lane k's centre is at y = -LANE_W k: a step to a higher lane goes to the right
        py -= LANE_W * (start[s] * side[s])[None] * shape
        vy -= LANE_W * (start[s] * side[s])[None] * rate_shape
    lanes_y = -LANE_W * np.arange(n_lanes)
    py += lanes_y[home]
    lane = np.clip(np.round(-py / LANE_W).astype(int), 0, n_lanes - 1)
    return Tracks(xy=np.stack([px, py], -1), velocity=np.stack([vx, vy], -1), lane=lane,
                  target_lane=target, present=np.ones_like(lane, dtype=bool), lanes_y=lanes_y)


def test_fit_recovers_known_noise_within_sample_size_tolerance():
    q_lon, q_lat, rate, n = 0.3, 0.001, 0.05, 1500
    tracks = synthetic(0, n, q_lon, q_lat, rate)
    err, exposure, starts = ff.extrapolation_errors([tracks], K)
    fit = ff.fit(err, exposure, starts)
    # q_hat = sum over tracks of X_i / E: X_i's std is at most sqrt(2) times its mean
    # (the sum of the windows' e^2 stds, each sqrt(2) of its mean), so the relative std
    # of q_hat is at most sqrt(2 / n); 4 of those
    tol = 4 * np.sqrt(2 / n)
    assert fit.q_lon == pytest.approx(q_lon, rel=tol)
    assert fit.q_lat == pytest.approx(q_lat, rel=tol)
    # starts: binomial over n * K steps at rate * DT each
    p = rate * DT
    assert exposure == pytest.approx(n * K * DT)
    assert fit.lane_change_rate == pytest.approx(rate, rel=4 * np.sqrt((1 - p) / (n * K * p)))
    # lane-change mode: a k-step window holds a change when one starts in its k steps
    # (share >= 1 - (1 - p)^k) and only when one starts before its end (<= 1 - (1 - p)^K,
    # a track being K steps long); binomial 4-sigma slack on the last step's n windows
    share = np.array(fit.lane_change_share)
    k = np.arange(1, K + 1)
    lo, hi = 1 - (1 - p) ** k, 1 - (1 - p) ** K
    slack = 4 * np.sqrt(hi * (1 - hi) / n)
    assert np.all(share >= lo - slack) and np.all(share <= hi + slack)
    keep_var = q_lat * np.array(fit.taus) ** 3 / 3
    assert np.all(np.array(fit.lane_change_m2)[4:] > 10 * keep_var[4:])


def test_true_model_covers_95_percent_on_held_out_tracks():
    q_lon, n = 0.3, 1500
    held = synthetic(1, n, q_lon, 0.001, 0.0)
    err, _, _ = ff.extrapolation_errors([held], K)
    table = ff.compare(err, {"true": ff.half_widths(ff.constant_q_covariance(q_lon, err.taus)),
                             "q=0.5": ff.half_widths(ff.constant_q_covariance(0.5, err.taus))})
    last = err.lon[-1].size  # one window per track at the last step
    assert last == n
    tol = 4 * np.sqrt(0.95 * 0.05 / last)
    assert table["true"]["lon_cover"][-1] == pytest.approx(0.95, abs=tol)
    # without lane changes lateral errors are q_lat-sized: q=0.5 covers nearly all
    assert table["q=0.5"]["lat_cover"][-1] > 0.999
    assert table["lon_p95"][-1] == pytest.approx(
        ff.Z95 * np.sqrt(q_lon * 3.2 ** 3 / 3), rel=0.1)


def test_predicted_covariance_and_mixture_from_a_fit():
    tracks = synthetic(2, 400, 0.3, 0.001, 0.1)
    err, exposure, starts = ff.extrapolation_errors([tracks], K)
    fit = ff.fit(err, exposure, starts, source="synthetic")
    taus = np.array(fit.taus)
    cov = ff.predicted_covariance(fit, taus)
    assert cov[:, 0, 0] == pytest.approx(fit.q_lon * taus ** 3 / 3)
    assert np.all(cov[:, 0, 1] == 0)
    w, v = ff.mixture(fit, taus)
    assert np.allclose(w.sum(axis=1), 1.0)
    assert cov[:, 1, 1] == pytest.approx((w * v).sum(axis=1))
    assert np.all(cov[:, 1, 1] >= fit.q_lat * taus ** 3 / 3 - 1e-15)
    # at tau = 0 nothing is uncertain; between steps the table interpolates
    zero = ff.predicted_covariance(fit, [0.0])
    assert np.all(zero == 0)
    mid = ff.predicted_covariance(fit, [0.5 * (taus[3] + taus[4])], model="quantile")
    lo = ff.predicted_covariance(fit, [taus[3]], model="quantile")
    hi = ff.predicted_covariance(fit, [taus[4]], model="quantile")
    assert lo[0, 0, 0] <= mid[0, 0, 0] <= hi[0, 0, 0]
    # the quantile model puts each fitted p95 at 1.96 sigma
    qc = ff.predicted_covariance(fit, taus, model="quantile")
    assert ff.Z95 * np.sqrt(qc[:, 0, 0]) == pytest.approx(np.array(fit.lon_p95))
    # the mixture's own 95 % interval holds 95 % of the mixture
    from scipy.special import erf
    h = ff.mixture_half_width(fit, taus)
    inside = (w * erf(h[:, None] / np.sqrt(2 * v))).sum(axis=1)
    assert inside == pytest.approx(0.95, abs=1e-9)
    # lane keeping alone: the keep mode across the road, the same along it; narrower
    # than the mixture wherever the fit saw lane changes
    kc = ff.predicted_covariance(fit, taus, model="lane_keep")
    assert kc[:, 1, 1] == pytest.approx(fit.q_lat * taus ** 3 / 3)
    assert kc[:, 0, 0] == pytest.approx(cov[:, 0, 0])
    changes = np.array(fit.lane_change_share) > 0
    assert changes[-1] and np.all(kc[changes, 1, 1] < cov[changes, 1, 1])
    with pytest.raises(ValueError, match="mixture, quantile"):
        ff.predicted_covariance(fit, taus, model="gauss")
    with pytest.raises(ValueError, match="times"):
        ff.predicted_covariance(fit, [-1.0])


def test_fit_json_round_trip(tmp_path):
    tracks = synthetic(3, 100, 0.3, 0.001, 0.1)
    fit = ff.fit(*ff.extrapolation_errors([tracks], K), source="synthetic")
    path = tmp_path / "fit.json"
    fit.to_json(path)
    assert ff.ForecastFit.from_json(path) == fit
    path.write_text('{"format_version": 0}')
    with pytest.raises(ValueError, match="format"):
        ff.ForecastFit.from_json(path)


def test_lane_change_windows_exclude_unsettled_vehicles():
    # a vehicle 0.6 m off its lane's centre, not moving: every window counts as changing
    n_steps = 5
    xy = np.zeros((n_steps, 1, 2))
    xy[:, 0, 1] = -0.6
    tr = Tracks(xy=xy, velocity=np.zeros_like(xy), lane=np.zeros((n_steps, 1), int),
                target_lane=np.zeros((n_steps, 1), int), present=np.ones((n_steps, 1), bool),
                lanes_y=np.array([0.0, -4.0]))
    err, exposure, starts = ff.extrapolation_errors([tr], 2)
    assert all(c.all() for c in err.lane_change) and starts == 0
    assert exposure == pytest.approx(4 * DT)
    # absent steps break windows
    tr2 = Tracks(xy=np.zeros_like(xy), velocity=np.zeros_like(xy), lane=tr.lane,
                 target_lane=tr.target_lane,
                 present=np.array([[True], [True], [False], [True], [True]]),
                 lanes_y=tr.lanes_y)
    err2, _, _ = ff.extrapolation_errors([tr2], 2)
    assert [e.size for e in err2.lon] == [2, 0]


def test_validation():
    with pytest.raises(ValueError, match="at least one"):
        ff.extrapolation_errors([], 4)
    tracks = synthetic(4, 10, 0.3, 0.001, 0.0, n_steps=3)
    err, exposure, starts = ff.extrapolation_errors([tracks], 4)
    with pytest.raises(ValueError, match="every horizon step"):
        ff.fit(err, exposure, starts)


@pytest.mark.slow
def test_fit_on_recorded_highway_env_traffic(tmp_path):
    """The command records highway-env traffic, writes a fit and compares it."""
    out = tmp_path / "fit.json"
    table = ff.main(["--episodes", "1", "--held-out", "1", "--duration", "8", "--out",
                     str(out)])
    fit = ff.ForecastFit.from_json(out)
    assert fit.q_lon > 0 and fit.q_lat > 0 and fit.windows[-1] > 0
    assert "cruise" in fit.source
    assert len(table["taus"]) == K and table["windows"][-1] > 0
    for name in ("moment", "mixture", "quantile", "q=0.5"):
        assert all(0.0 <= c <= 1.0 for c in table[name]["lon_cover"])

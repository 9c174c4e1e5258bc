"""Constant-velocity prediction: hand-expanded F P F^T + Q, cross terms, Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from uncertain_objects import UncertainBox, UncertainBoxes, predict
from uncertain_objects.prediction import predict_state_cov, transition

# A tracker covariance of [x, y, vx, vy] with every cross term non-zero.
P_TRACK = np.array([
    [0.50, 0.10, 0.20, 0.05],
    [0.10, 0.40, 0.03, 0.15],
    [0.20, 0.03, 1.00, 0.10],
    [0.05, 0.15, 0.10, 0.80],
])


def test_state_cov_matches_hand_expansion():
    """filterpy-style F P F^T + Q expanded by hand for dt = 0.5, q = 2.

    Q (continuous white-noise acceleration): q dt^3/3 = 1/12 on positions, q dt^2/2 = 0.25
    between position and velocity of the same axis, q dt = 1 on velocities.
    """
    got = predict_state_cov(P_TRACK, 0.5, 2.0)
    # xx = Pxx + 2 dt P[x,vx] + dt^2 P[vx,vx] + q dt^3/3 = 0.5 + 0.2 + 0.25 + 1/12
    assert got[0, 0] == pytest.approx(0.95 + 1 / 12, abs=1e-12)
    # xy = Pxy + dt (P[x,vy] + P[vx,y]) + dt^2 P[vx,vy] = 0.1 + 0.5 * 0.08 + 0.25 * 0.1
    assert got[0, 1] == pytest.approx(0.165, abs=1e-12)
    # yy = 0.4 + 2 * 0.5 * 0.15 + 0.25 * 0.8 + 1/12
    assert got[1, 1] == pytest.approx(0.75 + 1 / 12, abs=1e-12)
    # x-vx = P[x,vx] + dt P[vx,vx] + q dt^2/2 = 0.2 + 0.5 + 0.25
    assert got[0, 2] == pytest.approx(0.95, abs=1e-12)
    # x-vy = P[x,vy] + dt P[vx,vy] = 0.05 + 0.05 (no process noise across axes)
    assert got[0, 3] == pytest.approx(0.10, abs=1e-12)
    # y-vx = P[y,vx] + dt P[vy,vx] = 0.03 + 0.05
    assert got[1, 2] == pytest.approx(0.08, abs=1e-12)
    # vx-vx = 1 + q dt; vx-vy unchanged
    assert got[2, 2] == pytest.approx(2.0, abs=1e-12)
    assert got[2, 3] == pytest.approx(0.10, abs=1e-12)
    np.testing.assert_allclose(got, got.T, atol=0)


def test_per_axis_process_noise_by_hand():
    """q = (2, 0.5) at dt = 0.5: the x rows as with q = 2, the y rows as with q = 0.5, and
    a pair of equal values is the scalar bit for bit."""
    got = predict_state_cov(P_TRACK, 0.5, (2.0, 0.5))
    two, half = predict_state_cov(P_TRACK, 0.5, 2.0), predict_state_cov(P_TRACK, 0.5, 0.5)
    ix, iy = [0, 2], [1, 3]
    np.testing.assert_array_equal(got[np.ix_(ix, ix)], two[np.ix_(ix, ix)])
    np.testing.assert_array_equal(got[np.ix_(iy, iy)], half[np.ix_(iy, iy)])
    np.testing.assert_array_equal(got[np.ix_(ix, iy)], two[np.ix_(ix, iy)])  # no q across
    # yy = 0.4 + 2 * 0.5 * 0.15 + 0.25 * 0.8 + 0.5 * 0.5^3 / 3
    assert got[1, 1] == pytest.approx(0.75 + 0.5 / 24, abs=1e-12)
    np.testing.assert_array_equal(predict_state_cov(P_TRACK, 0.5, (2.0, 2.0)), two)
    F, Q = transition(0.5, (0.0, 0.0))
    assert not Q.any()


def test_predicted_box_mean_and_position_block():
    box = UncertainBox([3.0, -1.0, np.log(4.5), np.log(1.9), 0.2, 0.95],
                       var=[0.5, 0.4, 0.01, 0.01, 0.02, 0.02], label="Van", score=0.7)
    out = predict(box, P_TRACK, 0.5, 2.0, velocity=[12.0, -2.0])
    assert isinstance(out, UncertainBox)
    np.testing.assert_allclose(out.mean, [9.0, -2.0, np.log(4.5), np.log(1.9), 0.2, 0.95],
                               atol=1e-12)
    assert out.cov[0, 0] == pytest.approx(0.95 + 1 / 12, abs=1e-12)
    assert out.cov[0, 1] == pytest.approx(0.165, abs=1e-12)
    assert out.cov[1, 1] == pytest.approx(0.75 + 1 / 12, abs=1e-12)
    np.testing.assert_allclose(out.cov[2:, 2:], box.cov[2:, 2:], atol=0)
    assert out.label == "Van" and out.score == 0.7


def test_cross_terms_follow_position():
    """Pxx = I, Pxv = diag(0.5, 0), dt = 2: Cov(x', s) = (I + dt Pvx) C = diag(2, 1) C."""
    cov = np.eye(6) * 0.04
    cov[:2, :2] = np.eye(2)
    C = np.array([[0.05, -0.02, 0.01, 0.03], [0.04, 0.01, -0.02, 0.02]])
    cov[:2, 2:] = C
    cov[2:, :2] = C.T
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], cov=cov)
    P = np.eye(4)
    P[0, 2] = P[2, 0] = 0.5
    out = predict(box, P, 2.0, 0.0, velocity=[0.0, 0.0])
    np.testing.assert_allclose(out.cov[0, 2:], 2 * C[0], atol=1e-12)
    np.testing.assert_allclose(out.cov[1, 2:], C[1], atol=1e-12)
    # Position variance: 1 + 2 * 2 * 0.5 + 4 * 1 = 7 on x, 1 + 4 = 5 on y.
    assert out.cov[0, 0] == pytest.approx(7.0, abs=1e-12)
    assert out.cov[1, 1] == pytest.approx(5.0, abs=1e-12)


def test_cross_terms_rescaled_to_tracker_position():
    """Box position variance 4, tracker 1 (both isotropic): the cross covariance halves."""
    cov = np.eye(6) * 0.04
    cov[:2, :2] = 4 * np.eye(2)
    C = np.array([[0.2, -0.1, 0.05, 0.0], [0.1, 0.1, -0.05, 0.1]])
    cov[:2, 2:] = C
    cov[2:, :2] = C.T
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1], cov=cov)
    out = predict(box, np.eye(4) * np.array([1, 1, 0, 0]), 1.0, 0.0, velocity=[0, 0])
    np.testing.assert_allclose(out.cov[:2, 2:], C / 2, atol=1e-12)
    np.testing.assert_allclose(out.cov[:2, :2], np.eye(2), atol=1e-12)


def test_monte_carlo_matches_predicted_moments():
    """Sample the stated model and compare moments within 5 standard errors.

    Model: (x, s) from the box's Gaussian (its position block equals the tracker's);
    v | x from the tracker's Gaussian (velocity depends on shape only through x); white
    acceleration noise w ~ N(0, Q); x' = x + dt v + w_pos.
    """
    rng = np.random.default_rng(41)
    a = rng.standard_normal((6, 6))
    std = np.array([0.7, 0.6, 0.08, 0.06, 0.1, 0.12])
    corr = a @ a.T + 3 * np.eye(6)
    d = 1 / np.sqrt(np.diag(corr))
    cov = corr * d[:, None] * d[None, :] * std[:, None] * std[None, :]
    mean = np.array([5.0, 2.0, np.log(4.4), np.log(1.8), 0.3, 0.9])
    P = P_TRACK.copy()
    P[:2, :2] = cov[:2, :2]
    P = P + np.diag([0, 0, 0.5, 0.5])  # keep P positive definite with the new block
    assert np.linalg.eigvalsh(P).min() > 0
    vel = np.array([8.0, -1.0])
    dt, q = 0.8, 1.5
    box = UncertainBox(mean, cov=cov)
    out = predict(box, P, dt, q, velocity=vel)

    n = 200_000
    xs = rng.multivariate_normal(mean, cov, size=n)
    Pxx, Pvx, Pvv = P[:2, :2], P[2:, :2], P[2:, 2:]
    gain = Pvx @ np.linalg.inv(Pxx)
    v = vel + (xs[:, :2] - mean[:2]) @ gain.T + rng.multivariate_normal(
        np.zeros(2), Pvv - gain @ Pvx.T, size=n)
    _, Q = transition(dt, q)
    w = rng.multivariate_normal(np.zeros(4), Q, size=n)
    y = xs.copy()
    y[:, :2] = xs[:, :2] + dt * v + w[:, :2]

    emp_mean = y.mean(axis=0)
    emp_cov = np.cov(y, rowvar=False)
    sig = np.diag(out.cov)
    se_mean = np.sqrt(sig / n)
    assert np.all(np.abs(emp_mean - out.mean) <= 5 * se_mean)
    se_cov = np.sqrt((np.outer(sig, sig) + out.cov**2) / n)
    assert np.all(np.abs(emp_cov - out.cov) <= 5 * se_cov), np.abs(emp_cov - out.cov) / se_cov


def test_batch_equals_single_and_stays_psd():
    rng = np.random.default_rng(42)
    boxes = []
    Ps = []
    for _ in range(6):
        a = rng.standard_normal((6, 6)) * 0.2
        boxes.append(UncertainBox(rng.normal(size=6) + [0, 0, 1.4, 0.6, 0, 1], cov=a @ a.T))
        b = rng.standard_normal((4, 4)) * 0.5
        Ps.append(b @ b.T)
    vel = rng.normal(size=(6, 2)) * 5
    batch = predict(UncertainBoxes.from_list(boxes), np.array(Ps), 1.3, 0.7, velocity=vel)
    assert isinstance(batch, UncertainBoxes) and len(batch) == 6
    for i in range(6):
        single = predict(boxes[i], Ps[i], 1.3, 0.7, velocity=vel[i])
        np.testing.assert_allclose(batch.mean[i], single.mean, atol=1e-12)
        np.testing.assert_allclose(batch.cov[i], single.cov, atol=1e-12)
        assert np.linalg.eigvalsh(single.cov).min() >= -1e-10


def test_zero_variance_and_zero_time():
    box = UncertainBox([1.0, 2.0, np.log(4), np.log(2), 0, 1])
    out = predict(box, np.zeros((4, 4)), 0.0, 0.0, velocity=[3.0, 4.0])
    np.testing.assert_allclose(out.mean, box.mean, atol=0)
    np.testing.assert_allclose(out.cov, 0.0, atol=0)


@pytest.mark.parametrize("kwargs, field", [
    (dict(state_cov=-np.eye(4)), "state_cov"),
    (dict(state_cov=np.eye(3)), "state_cov"),
    (dict(state_cov=np.triu(np.ones((4, 4)))), "state_cov"),
    (dict(state_cov=np.full((4, 4), np.nan)), "state_cov"),
    (dict(dt=-1.0), "dt"),
    (dict(dt=np.inf), "dt"),
    (dict(process_noise=-0.1), "process_noise"),
    (dict(process_noise=(0.1, -0.1)), r"process_noise\[1\]"),
    (dict(process_noise=(0.1, 0.2, 0.3)), "pair"),
    (dict(process_noise="q"), "process_noise"),
    (dict(velocity=[1.0, 2.0, 3.0]), "velocity"),
    (dict(velocity=[np.nan, 0.0]), "velocity"),
])
def test_bad_input(kwargs, field):
    box = UncertainBox([0, 0, np.log(4), np.log(2), 0, 1])
    args = dict(state_cov=np.eye(4), dt=1.0, process_noise=0.0, velocity=[1.0, 0.0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        predict(box, args["state_cov"], args["dt"], args["process_noise"],
                velocity=args["velocity"])


def test_predict_over_is_predict_at_each_time_to_the_bit():
    """Several times from one state, the time-independent parts computed once: the same
    numbers as one predict per time, also for rank-deficient tracker and box covariances
    (a zero position block, a rank-one one) and at t = 0; its input errors are predict's."""
    from uncertain_objects.prediction import predict_over

    rng = np.random.default_rng(7)
    boxes, Ps = [], []
    for k in range(5):
        a = rng.standard_normal((6, 6)) * 0.2
        cov = a @ a.T
        b = rng.standard_normal((4, 4)) * 0.5
        P = b @ b.T
        if k == 1:
            P[:2, :] = P[:, :2] = 0.0  # position known exactly
        if k == 2:
            u = rng.standard_normal((6, 1))
            cov = u @ u.T  # rank one
        boxes.append(UncertainBox(rng.normal(size=6) + [0, 0, 1.4, 0.6, 0, 1], cov=cov))
        Ps.append(P)
    batch, Ps, vel = UncertainBoxes.from_list(boxes), np.array(Ps), rng.normal(size=(5, 2))
    times = [0.0, 0.4, 1.3, 3.2]
    for q in (0.0, (0.7, 0.2)):
        many = predict_over(batch, Ps, times, q, velocity=vel)
        for t, got in zip(times, many):
            one = predict(batch, Ps, t, q, velocity=vel)
            np.testing.assert_array_equal(got.mean, one.mean)
            np.testing.assert_array_equal(got.cov, one.cov)
            np.testing.assert_array_equal(got.velocity_cov, one.velocity_cov)
    with pytest.raises(ValueError, match="dt"):
        predict_over(batch, Ps, [1.0, -1.0], 0.0, velocity=vel)
    with pytest.raises(ValueError, match="velocity"):
        predict_over(batch, Ps, times, 0.0, velocity=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="state_cov"):
        predict_over(batch, -Ps, times, 0.0, velocity=vel)

"""Frame reflection at the highway-env boundary, and the exactness of the ego model."""

import numpy as np
import pytest

from sim_harness.config import EnvConfig
from sim_harness.controller import bicycle_step, rollout, speed_profile
from sim_harness.env_adapter import PARAM_SIGNS, STATE_SIGNS, HighwayAdapter, reflect


def test_reflect_parameters_by_hand():
    phi = 0.3
    mean = np.array([10.0, 4.0, np.log(5.0), np.log(2.0), np.sin(2 * phi), np.cos(2 * phi)])
    cov = np.zeros((6, 6))
    cov[:2, :2] = [[1.0, 0.5], [0.5, 2.0]]
    cov[4:, 4:] = [[0.01, 0.003], [0.003, 0.02]]
    cov[0, 4] = cov[4, 0] = 0.07
    m, c = reflect(mean, cov)
    # y and sin 2phi change sign: the heading -phi
    np.testing.assert_allclose(m, [10.0, -4.0, np.log(5.0), np.log(2.0), np.sin(-2 * phi),
                                   np.cos(-2 * phi)])
    np.testing.assert_allclose(c[:2, :2], [[1.0, -0.5], [-0.5, 2.0]])
    np.testing.assert_allclose(c[4:, 4:], [[0.01, -0.003], [-0.003, 0.02]])
    assert c[0, 4] == pytest.approx(-0.07)  # x with sin 2phi: one sign flips
    m2, c2 = reflect(m, c)
    np.testing.assert_array_equal(m2, mean)
    np.testing.assert_array_equal(c2, cov)


def test_reflect_state_batch_and_errors():
    x = np.array([[1.0, 2.0, 3.0, 4.0], [5.0, -6.0, 7.0, -8.0]])
    P = np.broadcast_to(np.arange(16.0).reshape(4, 4), (2, 4, 4))
    m, c = reflect(x, P, STATE_SIGNS)
    np.testing.assert_array_equal(m, [[1, -2, 3, -4], [5, 6, 7, 8]])
    assert c[0, 0, 1] == -1.0 and c[0, 1, 3] == 7.0 and c[0, 2, 3] == -11.0
    with pytest.raises(ValueError, match="mean"):
        reflect(np.zeros(5), None, PARAM_SIGNS)
    with pytest.raises(ValueError, match="cov"):
        reflect(np.zeros(4), np.zeros((3, 3)), STATE_SIGNS)


@pytest.fixture(scope="module")
def adapter():
    a = HighwayAdapter(EnvConfig(vehicles=3, duration=6.0, simulation_frequency=10))
    yield a
    a.close()


def test_scene_is_highway_env_reflected(adapter):
    scene = adapter.reset(seed=3)
    ego = adapter.vehicle
    assert scene.ego[0] == ego.position[0] and scene.ego[1] == -ego.position[1]
    assert scene.ego[2] == -ego.heading
    others = [v for v in adapter.road.vehicles if v is not ego]
    np.testing.assert_array_equal(scene.xy[:, 1], [-v.position[1] for v in others])
    np.testing.assert_array_equal(scene.velocity[:, 1], [-v.velocity[1] for v in others])
    # lane 0 is highway-env's y = 0; the others lie to its right, i.e. at negative y here
    np.testing.assert_array_equal(scene.lanes_y, [0.0, -4.0, -8.0])


def test_positive_steering_turns_left_and_rollout_is_driven_exactly(adapter):
    for seed in range(5, 25):  # start from a lane that has a left neighbour
        scene = adapter.reset(seed=seed)
        if scene.ego_lane > 0:
            break
    cfg = adapter.cfg
    target_lane = scene.lanes_y[max(scene.ego_lane - 1, 0)]  # the lane to the left
    assert target_lane > scene.ego[1]
    v_ref = speed_profile(scene.ego[3], np.array([27.0]), 15, cfg.dt, 2.0, 3.0)
    ro = rollout(scene.ego, np.array([target_lane]), v_ref, cfg.dt, cfg.substeps)
    err = 0.0
    for k in range(15):
        scene = adapter.step(ro.controls[0, k])
        err = max(err, float(np.abs(scene.ego - ro.states[0, k + 1]).max()))
    assert err < 1e-9  # the checked trajectory is the driven one
    if target_lane > ro.states[0, 0, 1]:
        # left in the road frame of docs/design.md is +y here and -y in highway-env's
        assert ro.states[0, -1, 1] > ro.states[0, 0, 1] + 2.0
        assert adapter.vehicle.position[1] < -ro.states[0, 0, 1] - 2.0


def test_bicycle_step_by_hand():
    # straight: x advances v dt, speed by a dt
    s = bicycle_step(np.array([0.0, 0.0, 0.0, 10.0]), 2.0, 0.0, 0.1)
    np.testing.assert_allclose(s, [1.0, 0.0, 0.0, 10.2])
    # steering delta: beta = atan(tan(delta)/2), yaw rate = v sin(beta) / (L/2)
    d = 0.2
    beta = np.arctan(0.5 * np.tan(d))
    s = bicycle_step(np.array([0.0, 0.0, 0.0, 10.0]), 0.0, d, 0.1, length=5.0)
    np.testing.assert_allclose(s[:3], [np.cos(beta), np.sin(beta), 10 * np.sin(beta) / 2.5 * 0.1])


def test_rollout_is_track_control_then_bicycle_steps_to_the_bit():
    """The rollout's component loop against the state-array functions, step by step."""
    from sim_harness.controller import track_control

    rng = np.random.default_rng(4)
    for substeps in (1, 3):
        c, k = 7, 9
        s0 = np.c_[rng.normal(0, 5, (c, 2)), rng.normal(0, 0.2, c), rng.uniform(-1, 35, c)]
        y_ref, v_ref = rng.normal(0, 4, (c, k)), rng.uniform(0, 35, (c, k))
        yaw_ref = rng.normal(0, 0.05, (c, k))
        ro = rollout(s0, y_ref, v_ref, 0.2, substeps, length=4.5, yaw_ref=yaw_ref)
        state = s0.copy()
        for i in range(k):
            a, s = track_control(state, y_ref[:, i], v_ref[:, i], 0.2, length=4.5,
                                 yaw_ref=yaw_ref[:, i])
            np.testing.assert_array_equal(ro.controls[:, i], np.stack([a, s], axis=1))
            for j in range(substeps):
                state = bicycle_step(state, a, s, 0.2 / substeps, 4.5)
                np.testing.assert_array_equal(ro.fine[:, i * substeps + j + 1], state)
            np.testing.assert_array_equal(ro.states[:, i + 1], state)

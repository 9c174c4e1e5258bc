"""The registered gymnasium env passes check_env; registration is idempotent."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")


def test_register_is_idempotent_and_import_is_side_effect_free():
    import sim_harness.gym_env as ge

    ids = ge.register_envs()
    assert ge.register_envs() == ids == ["UncertainHighway-v0"]
    assert "UncertainHighway-v0" in gym.registry


@pytest.mark.parametrize("env_id", ["UncertainHighway-v0"])
def test_check_env_passes_and_observations_are_relative_to_the_ego(env_id):
    from gymnasium.utils.env_checker import check_env

    from sim_harness.gym_env import register_envs

    register_envs()
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    for _ in range(3):  # tracks are handed over once confirmed
        obs, reward, term, trunc, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
    n = int(obs["mask"].sum())
    assert n > 0 and np.all(obs["cov"][:n].diagonal(axis1=1, axis2=2) > 0)
    assert len(info["hull_counts"]) == n and env.unwrapped.last_hulls.boxes.frame == "ego"
    h = obs["hulls"][0]
    centre = obs["mean"][0, :2]
    assert np.all(h.min(axis=0) <= centre) and np.all(h.max(axis=0) >= centre)
    # ego frame: the nearest track lies within sensor range of the ego, not 100s of m
    # down the road; the ego field is (lateral position, heading, speed)
    assert np.hypot(*centre) <= 80.0 and obs["ego"].shape == (3,)
    env.close()


def test_calibrated_hulls_in_the_gym_env():
    from dataclasses import replace

    from sim_harness.config import EnvConfig, default_config
    from sim_harness.gym_env import UncertainHighwayEnv

    base = default_config()
    cfg = replace(base, env=EnvConfig(vehicles=10, duration=5.0),
                  planner=replace(base.planner, hull="calibrated", p=0.9))
    env = UncertainHighwayEnv(cfg)
    obs, info = env.reset(seed=1)
    for _ in range(3):
        obs, _, _, _, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
    hulls = env.last_hulls
    assert hulls.method == "calibrated" and len(hulls) == int(obs["mask"].sum()) > 0
    np.testing.assert_array_equal(hulls.levels, env.calibrator.levels(hulls.boxes, 0.9))
    np.testing.assert_array_equal(info["hull_levels"], hulls.levels)
    env.close()

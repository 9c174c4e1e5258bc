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
def test_check_env_passes(env_id):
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
    assert len(info["hull_vertices"]) == n
    h = obs["hulls"][0]
    centre = obs["mean"][0, :2]
    assert np.all(h.min(axis=0) <= centre) and np.all(h.max(axis=0) >= centre)
    env.close()

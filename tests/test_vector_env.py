"""The Gymnasium vector env over the batched engine: what gymnasium.make_vec gives, and the same
episodes as Gymnasium's own SyncVectorEnv of single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import dqtcp  # noqa: F401  (registers the environment)
from dqtcp.envs.vector_env import TargetCoverageVectorEnv
from dqtcp.errors import DqtcpError

ENV = "dqtcp/TargetCoverage-v0"


def test_make_vec_builds_the_batched_env():
    envs = gym.make_vec(ENV, num_envs=8, vectorization_mode="vector_entry_point", radius=3.0)
    assert isinstance(envs.unwrapped, TargetCoverageVectorEnv)
    assert envs.num_envs == 8 and envs.unwrapped.scenario.radius == 3.0
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, *envs.single_observation_space.shape) and envs.observation_space.contains(obs)
    assert info["uav_positions"].shape == (8, 1, 2)
    envs.close()


def test_the_same_episodes_as_a_sync_vector_env_of_single_envs():
    """On a fixed layout, every observation, reward, end and final observation agree, across resets."""
    batched = TargetCoverageVectorEnv(num_envs=4, scenario="paper-single")
    looped = SyncVectorEnv(
        [lambda: gym.make(ENV, scenario="paper-single") for _ in range(4)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    rng = np.random.default_rng(0)
    a, _ = batched.reset(seed=1)
    b, _ = looped.reset(seed=1)
    np.testing.assert_array_equal(a, b)
    ends = 0
    for _ in range(75):  # two episodes and a half
        actions = rng.integers(0, 6, size=4)
        oa, ra, ta, ua, ia = batched.step(actions)
        ob, rb, tb, ub, ib = looped.step(actions)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_allclose(ra, rb)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(ua, ub)
        if (ta | ua).any():
            ends += 1
            np.testing.assert_array_equal(ia["_final_obs"], ib["_final_obs"])
            np.testing.assert_array_equal(
                ia["final_obs"][ia["_final_obs"]], np.stack(ib["final_obs"][ib["_final_obs"]])
            )
            returns = ia["final_info"]["metrics"]["return"]
            assert all(
                returns[i] == ib["final_info"]["metrics"]["return"][i] for i in np.flatnonzero(ia["_final_info"])
            )
    assert ends == 2


def test_random_layouts_stay_in_the_observation_space_over_whole_episodes():
    envs = TargetCoverageVectorEnv(num_envs=64, scenario="paper-single", layout="random")
    obs, _ = envs.reset(seed=3)
    layouts = {tuple(map(tuple, t)) for t in envs.world.target_pos}
    for _ in range(65):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert envs.observation_space.contains(obs) and reward.shape == (64,)
        if (terminated | truncated).any():
            assert envs.single_observation_space.contains(info["final_obs"][0])
    assert len(layouts) > 32  # a batch of different layouts, not one copied


def test_bad_actions_and_settings_get_clear_errors():
    envs = TargetCoverageVectorEnv(num_envs=3)
    envs.reset(seed=0)
    with pytest.raises(DqtcpError, match="3 integers"):
        envs.step(np.array([0, 1]))
    with pytest.raises(DqtcpError, match="3 integers"):
        envs.step(np.array([0, 1, 6]))
    with pytest.raises(DqtcpError, match="parallel_env"):
        TargetCoverageVectorEnv(num_envs=2, scenario="paper-kcov")
    with pytest.raises(DqtcpError, match="num_envs"):
        TargetCoverageVectorEnv(num_envs=0)

"""The Gymnasium vector env over the batched engine: what gymnasium.make_vec gives, and the same
episodes as Gymnasium's own SyncVectorEnv of single envs."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import dqtcp  # noqa: F401  (registers the environment)
from dqtcp.envs.vector_env import TargetCoverageVectorEnv
from dqtcp.errors import DqtcpError

ENV = "dqtcp/TargetCoverage-v1"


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


@pytest.mark.slow
def test_a_cleanrl_style_dqn_loop_learns_paper_single_on_make_vec():
    """A user's own DQN, written as CleanRL writes one (a Q-network, a target network, a replay of
    (obs, action, reward, next_obs, done)), over gymnasium.make_vec with SAME_STEP autoreset: the next
    observation of an ended episode is info["final_obs"], the episode's return info["final_info"]."""
    import torch
    from torch import nn

    torch.manual_seed(0)
    torch.set_num_threads(1)
    envs = gym.make_vec(ENV, num_envs=16, vectorization_mode="vector_entry_point")
    size = envs.single_observation_space.shape[0]
    q = nn.Sequential(nn.Linear(size, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, 6))
    target = copy.deepcopy(q)
    optimizer = torch.optim.Adam(q.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    capacity, filled, cursor = 50_000, 0, 0
    store = {
        "obs": np.zeros((capacity, size), np.float32),
        "next": np.zeros((capacity, size), np.float32),
        "action": np.zeros(capacity, np.int64),
        "reward": np.zeros(capacity, np.float32),
        "done": np.zeros(capacity, np.float32),
    }
    obs, _ = envs.reset(seed=0)
    returns: list[float] = []
    for step in range(2400):  # 1280 episodes of 30 steps, 16 at a time
        epsilon = max(0.05, 1.0 - step / 1200)
        with torch.no_grad():
            greedy = q(torch.as_tensor(obs)).argmax(-1).numpy()
        actions = np.where(rng.random(16) < epsilon, rng.integers(0, 6, 16), greedy)
        next_obs, reward, terminated, truncated, info = envs.step(actions)
        done = terminated | truncated
        real_next = next_obs.copy()
        if done.any():
            real_next[info["_final_obs"]] = info["final_obs"][info["_final_obs"]]
            returns += info["final_info"]["metrics"]["return"][info["_final_info"]].tolist()
        rows = (cursor + np.arange(16)) % capacity
        store["obs"][rows], store["next"][rows], store["action"][rows] = obs, real_next, actions
        store["reward"][rows], store["done"][rows] = reward / 100.0, terminated  # time left is observed
        cursor, filled = (cursor + 16) % capacity, min(capacity, filled + 16)
        obs = next_obs
        if filled >= 1000:
            pick = rng.integers(0, filled, 128)
            o, n = torch.as_tensor(store["obs"][pick]), torch.as_tensor(store["next"][pick])
            with torch.no_grad():
                goal = (
                    torch.as_tensor(store["reward"][pick])
                    + (1 - torch.as_tensor(store["done"][pick])) * target(n).max(-1).values
                )
            chosen = q(o).gather(1, torch.as_tensor(store["action"][pick])[:, None]).squeeze(1)
            loss = nn.functional.smooth_l1_loss(chosen, goal)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                for p_t, p in zip(target.parameters(), q.parameters()):
                    p_t.lerp_(p, 0.01)
    envs.close()
    from dqtcp.judge.oracle import optimal_return
    from dqtcp.world.scenario import preset

    sc = preset("paper-single")
    score = (np.mean(returns[-160:]) - sc.no_coverage_return) / (optimal_return(sc) - sc.no_coverage_return)
    assert len(returns) == 2400 * 16 // 30
    assert score > 0.8, score


def test_the_step_limit_is_a_termination_never_a_truncation():
    envs = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", max_steps=4)
    envs.reset(seed=0)
    for step in range(4):
        _, _, terminated, truncated, _ = envs.step(np.full(3, 5))
        assert terminated.all() == (step == 3) and not truncated.any()


def test_a_list_of_seeds_seeds_the_batch_and_every_info_key_has_its_mask():
    envs = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", layout="random")
    first, info = envs.reset(seed=[0, 1, 2])
    again, _ = envs.reset(seed=[0, 1, 2])
    other, _ = envs.reset(seed=[0, 1, 3])
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    with pytest.raises(DqtcpError, match="one per environment"):
        envs.reset(seed=[0, 1])
    for key in [k for k in info if not k.startswith("_")]:
        assert info[f"_{key}"].tolist() == [True] * 3, key

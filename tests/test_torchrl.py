"""TorchRL takes both environments as they are: whole episodes, resets included."""

from __future__ import annotations

import pytest
import torch

import dqtcp

torchrl = pytest.importorskip("torchrl", reason="the torchrl extra: pip install 'dqtcp[torchrl]'")
from torchrl.envs import GymEnv  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402


@pytest.fixture(autouse=True)
def quiet():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's note that it was tested with another PettingZoo
        yield


def test_pettingzoo_wrapper_rolls_out_whole_episodes_of_a_team():
    env = PettingZooWrapper(dqtcp.parallel_env("paper-kcov", metrics_info=False), use_mask=False, seed=0)
    rollout = env.rollout(65, break_when_any_done=False)
    group = rollout["next", "uav"]
    assert group["observation"].shape == (65, 4, 29) and group["reward"].shape == (65, 4, 1)
    ends = rollout["next", "done"].squeeze(-1)
    assert ends.nonzero().squeeze(-1).tolist() == [29, 59]  # two 30-step episodes, reset in between
    assert group["info", "uav_positions"].shape == (65, 4, 4, 2)
    low, high = dqtcp.parallel_env("paper-kcov").observation_space("uav_0").low, 1.0
    assert (group["observation"] >= torch.as_tensor(low)).all() and (group["observation"] <= high).all()


def test_gym_env_rolls_out_and_unknown_keywords_are_dropped_as_python_would():
    env = GymEnv("dqtcp/TargetCoverage-v0", radius=3.0)  # TorchRL first tries frameskip=..., a TypeError
    rollout = env.rollout(65, break_when_any_done=False)
    assert rollout["next", "observation"].shape == (65, 23)
    assert rollout["next", "done"].squeeze(-1).nonzero().squeeze(-1).tolist() == [29, 59]
    rewards = rollout["next", "reward"].squeeze(-1)
    assert ((rewards >= -50) & (rewards <= 100)).all()

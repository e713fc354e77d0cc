"""TorchRL takes both environments as they are: whole episodes, resets included."""

from __future__ import annotations

import pytest
import torch

import dqtcp

torchrl = pytest.importorskip("torchrl", reason="the torchrl extra: pip install -e '.[torchrl]' torch==2.13.0")
from torchrl.envs import GymEnv  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402


@pytest.fixture(autouse=True)
def quiet():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL's note that it was tested with another PettingZoo
        yield


def test_pettingzoo_wrapper_rolls_out_whole_episodes_of_a_team():
    env = PettingZooWrapper(dqtcp.parallel_env("paper-kcov"), use_mask=False, seed=0)  # the default env, as it is
    rollout = env.rollout(65, break_when_any_done=False)
    group = rollout["next", "uav"]
    assert group["observation"].shape == (65, 4, 29) and group["reward"].shape == (65, 4, 1)
    ends = rollout["next", "done"].squeeze(-1)
    assert ends.nonzero().squeeze(-1).tolist() == [29, 59]  # two 30-step episodes, reset in between
    assert group["info", "uav_positions"].shape == (65, 4, 4, 2)
    returns = group["info", "episode_return"][:, 0]  # the episode's metrics, NaN until its last step
    assert torch.isfinite(returns).nonzero().squeeze(-1).tolist() == [29, 59]
    low, high = dqtcp.parallel_env("paper-kcov").observation_space("uav_0").low, 1.0
    assert (group["observation"] >= torch.as_tensor(low)).all() and (group["observation"] <= high).all()


def test_gym_env_rolls_out_and_unknown_keywords_are_dropped_as_python_would():
    env = GymEnv("dqtcp/TargetCoverage-v1", radius=3.0)  # TorchRL first tries frameskip=..., a TypeError
    rollout = env.rollout(65, break_when_any_done=False)
    assert rollout["next", "observation"].shape == (65, 23)
    assert rollout["next", "done"].squeeze(-1).nonzero().squeeze(-1).tolist() == [29, 59]
    rewards = rollout["next", "reward"].squeeze(-1)
    assert ((rewards >= -50) & (rewards <= 100)).all()


def test_the_batched_env_passes_torchrl_checks_and_runs_whole_episodes_in_every_world():
    from torchrl.envs.utils import check_env_specs

    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv

    env = TargetCoverageTorchEnv("paper-kcov", num_envs=8, seed=0, layout="random")
    check_env_specs(env)
    rollout = env.rollout(65, break_when_any_done=False)  # 2 whole episodes and a bit, resets in between
    assert rollout.batch_size == (8, 65)
    ends = rollout["next", "done"].squeeze(-1)
    assert all(row.nonzero().squeeze(-1).tolist() == [29, 59] for row in ends)
    assert env.observation_spec.is_in(rollout[:, -1].select("uav"))
    for t in range(65):  # every observation of every world, not only the first step's
        assert env.full_observation_spec["uav", "observation"].is_in(rollout["next", "uav", "observation"][:, t])
    assert rollout["next", "uav", "reward"].shape == (8, 65, 4, 1)
    # A new layout after each reset: the worlds' second episodes fly over other targets.
    first, second = rollout["uav", "observation"][:, 0], rollout["uav", "observation"][:, 30]
    assert not torch.equal(first, second)


def test_the_batched_env_is_the_engine_step_for_step():
    import numpy as np

    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv
    from dqtcp.world import engine
    from dqtcp.world.observation import observe

    sc = dqtcp.preset("paper-kcov").replace(layout="random", credit="difference")
    env = TargetCoverageTorchEnv(sc, num_envs=5, seed=3)
    world = engine.World(sc, batch=5, seed=3)
    world.reset()  # the env's first reset
    td = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(70):
        actions = rng.integers(0, engine.N_ACTIONS, size=(5, sc.n_uavs))
        td["uav", "action"] = torch.as_tensor(actions)
        out, td = env.step_and_maybe_reset(td)
        result = world.step(actions)
        assert np.array_equal(out["next", "uav", "observation"].numpy(), observe(world))
        assert np.array_equal(out["next", "uav", "reward"].squeeze(-1).numpy(), result.agent_rewards.astype(np.float32))
        assert np.array_equal(out["next", "done"].squeeze(-1).numpy(), result.done)
        world.reset(result.done)
        assert np.array_equal(td["uav", "observation"].numpy(), observe(world))


def test_the_batched_env_resets_only_the_worlds_it_is_asked_to():
    from tensordict import TensorDict

    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv

    env = TargetCoverageTorchEnv("paper-kcov", num_envs=4, seed=0)
    td = env.reset()
    for _ in range(5):
        td = env.rand_step(td)["next"]
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False], [True], [False]])}, batch_size=[4]))
    assert env.world.t.tolist() == [0, 5, 0, 5]


def test_the_batched_env_refuses_bad_actions_and_unknown_settings_by_name():
    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv
    from dqtcp.errors import DqtcpError

    env = TargetCoverageTorchEnv("paper-kcov", num_envs=2)
    td = env.reset()
    td["uav", "action"] = torch.tensor([[0, 1, 2, 3], [4, 5, 6, 0]])
    with pytest.raises(DqtcpError, match="action 6 is outside the action space"):
        env.step(td)
    with pytest.raises(TypeError, match="radiuss"):
        TargetCoverageTorchEnv("paper-kcov", radiuss=3.0)
    with pytest.raises(DqtcpError, match="num_envs"):
        TargetCoverageTorchEnv("paper-kcov", num_envs=0)

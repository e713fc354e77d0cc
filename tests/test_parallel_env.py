import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test

import dqtcp
from dqtcp.errors import DqtcpError


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("paper-kcov", {}),
        ("paper-kcov", {"layout": "random"}),
        ("paper-kcov", {"credit": "difference", "sensing": "always"}),
        ("paper-kcov", {"observation": "grid"}),
        ("energy-kcov", {}),
    ],
)
def test_pettingzoo_api_test_passes(scenario, overrides):
    parallel_api_test(dqtcp.parallel_env(scenario, **overrides), num_cycles=200)


def test_registered_with_pettingzoo():
    env = pettingzoo.make("parallel", "dqtcp/TeamCoverage-v1", scenario="paper-kcov")
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3"]


def rollout(seed, episodes=3, **overrides):
    env = dqtcp.parallel_env("paper-kcov", layout="random", **overrides)
    rng = np.random.default_rng(seed)
    trace = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        trace.append(env.state().tolist())
        while env.agents:
            actions = {a: int(rng.integers(6)) for a in env.agents}
            obs, rewards, _, _, _ = env.step(actions)
            trace.append(([o.tolist() for o in obs.values()], list(rewards.values()), env.state().tolist()))
    return trace


def test_same_seed_gives_the_same_whole_episodes():
    assert rollout(11) == rollout(11)
    assert rollout(11) != rollout(12)


def test_whole_episodes_stay_in_their_spaces_and_counts_match_a_recount():
    env = dqtcp.parallel_env("paper-kcov", layout="random")
    rng = np.random.default_rng(0)
    for ep in range(4):
        obs, infos = env.reset(seed=ep)
        steps = 0
        while env.agents:
            for agent, o in obs.items():
                assert env.observation_space(agent).contains(o), (agent, o)
            assert env.state_space.contains(env.state())
            actions = {a: int(rng.integers(6)) for a in env.agents}
            obs, rewards, term, trunc, infos = env.step(actions)
            steps += 1
            info = infos["uav_0"]
            pos, targets = info["uav_positions"], info["target_positions"]
            assert len({tuple(p) for p in pos.tolist()}) == 4
            scanning = np.array([actions[f"uav_{i}"] == 4 for i in range(4)])
            d2 = ((pos[scanning, None, :] - targets[None]) ** 2).sum(-1)
            assert info["coverage_degree"].tolist() == (d2 <= 16).sum(0).tolist()
            assert len(set(rewards.values())) == 1  # team credit: everyone gets the team reward
        assert steps == 30 and all(term.values()) and not any(trunc.values())


def test_bad_actions_get_clear_errors():
    env = dqtcp.parallel_env("paper-kcov")
    env.reset(seed=0)
    with pytest.raises(DqtcpError, match="outside the action space"):
        env.step({"uav_0": 9, "uav_1": 0, "uav_2": 0, "uav_3": 0})
    with pytest.raises(DqtcpError, match="no action for uav_3"):
        env.step({"uav_0": 0, "uav_1": 0, "uav_2": 0})
    with pytest.raises(DqtcpError, match="unknown agent"):
        env.step({"uav_0": 0, "uav_1": 0, "uav_2": 0, "uav_3": 0, "uav_9": 0})


def test_the_step_limit_is_a_termination_never_a_truncation():
    env = dqtcp.parallel_env("paper-kcov", max_steps=5)
    env.reset(seed=0)
    for step in range(5):
        _, _, terminated, truncated, _ = env.step(dict.fromkeys(env.agents, 5))
        assert all(terminated.values()) == (step == 4) and not any(truncated.values())
    assert not env.agents

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dqtcp  # noqa: F401  (registers the environment)
from dqtcp.errors import ConfigError, DqtcpError

INFO_KEYS = {"uav_positions", "target_positions", "coverage_degree", "k_covered", "blocked_moves", "step"}


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("paper-single", {}),
        ("paper-single", {"layout": "random"}),
        ("paper-single", {"sensing": "always", "terminate_on_full_coverage": True}),
        ("paper-single", {"observation": "grid"}),
        ("energy-single", {}),
        ("energy-single", {"observation": "grid"}),
    ],
)
def test_gymnasium_checker_passes_with_warnings_as_errors(scenario, overrides):
    env = gym.make("dqtcp/TargetCoverage-v1", scenario=scenario, **overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_whole_episodes_stay_in_the_observation_space_and_report_the_world():
    env = gym.make("dqtcp/TargetCoverage-v1", layout="random")
    obs, info = env.reset(seed=0)
    assert set(info) >= INFO_KEYS
    steps, total = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert set(info) >= INFO_KEYS
        pos, targets = info["uav_positions"][0], info["target_positions"]
        d = np.sqrt(((targets - pos) ** 2).sum(-1))
        assert obs[2 + 2] == float(d[0] <= 4)  # in-range flag of target 0 agrees with the cells
        steps, total = steps + 1, total + reward
        if terminated or truncated:
            break
    assert steps == 30 and terminated and not truncated  # time left is observed: the limit is terminal
    assert info["metrics"]["return"] == total


def test_same_seed_gives_the_same_whole_episodes():
    def rollout(seed):
        env = gym.make("dqtcp/TargetCoverage-v1", layout="random")
        env.action_space.seed(seed)
        out = []
        for ep in range(3):
            obs, info = env.reset(seed=seed if ep == 0 else None)
            out.append(info["target_positions"].tolist())
            done = False
            while not done:
                obs, r, term, trunc, info = env.step(env.action_space.sample())
                out.append((obs.tolist(), r))
                done = term or trunc
        return out

    assert rollout(4) == rollout(4)
    assert rollout(4) != rollout(5)


def test_bad_action_and_bad_scenario_get_clear_errors():
    env = gym.make("dqtcp/TargetCoverage-v1").unwrapped
    env.reset(seed=0)
    for bad in (6, -1, np.int64(6), np.int32(-1), 2.0, "4", np.array([4])):
        with pytest.raises(DqtcpError, match="outside the action space"):
            env.step(bad)
    for good in (4, np.int64(4), np.int32(0), np.array(5), np.uint8(3)):
        env.step(good)
    with pytest.raises(ConfigError, match="parallel_env"):
        gym.make("dqtcp/TargetCoverage-v1", scenario="paper-kcov")
    with pytest.raises(ConfigError, match="raduis"):
        gym.make("dqtcp/TargetCoverage-v1", raduis=3)


def test_an_unknown_keyword_is_a_type_error_as_in_python():
    with pytest.raises(TypeError, match="no_such_setting") as caught:  # what TorchRL's GymEnv probes for
        gym.make("dqtcp/TargetCoverage-v1", no_such_setting=1)
    assert isinstance(caught.value, ConfigError)


@pytest.mark.parametrize("overrides", [{"observation": "grid"}, {"battery": 8.0, "recharge": 1.0}])
def test_whole_grid_and_energy_episodes_stay_in_the_observation_space(overrides):
    env = gym.make("dqtcp/TargetCoverage-v1", scenario="energy-single", max_steps=60, **overrides)
    env.reset(seed=1)
    for _ in range(60):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and 0 <= info["battery"][0] <= env.unwrapped.scenario.battery
        if terminated or truncated:
            break
    assert terminated and not truncated and "uavs_lost" in info["metrics"]


def test_stepping_past_the_end_of_an_episode_is_refused():
    env = gym.make("dqtcp/TargetCoverage-v1", max_steps=3).unwrapped
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(4)
    assert terminated and not truncated
    with pytest.raises(DqtcpError, match="finished episode; call reset"):
        env.step(4)
    env.reset(seed=0)
    env.step(4)

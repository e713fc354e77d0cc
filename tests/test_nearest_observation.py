"""The nearest-K observation (``scenario.observe_nearest``): each UAV's K nearest other UAVs and targets,
nearest first, with exactly the features the full observation gives them."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import dqtcp
from dqtcp import config
from dqtcp.errors import ConfigError
from dqtcp.judge.evaluate import run_episodes
from dqtcp.learn.train import train
from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
from dqtcp.world import observation
from dqtcp.world.engine import World
from dqtcp.world.observation import TARGET_FEATURES, VectorLayout, observe
from dqtcp.world.scenario import Scenario

CROWDED = Scenario(width=7, height=6, n_uavs=7, n_targets=9, k=2, radius=2.0, layout="random", max_steps=12)
"""A small grid, so equal distances (ties) are common."""


def reference(full: np.ndarray, world: World, k: int) -> np.ndarray:
    """The nearest observation built by hand from the full one: parts sorted by (squared distance, index)."""
    sc = world.scenario
    whole, near = VectorLayout.of(sc), VectorLayout.of(sc.replace(observe_nearest=k))
    out = np.empty((*full.shape[:2], near.size), dtype=np.float32)
    pos, targets = world.uav_pos, world.target_pos
    for b in range(full.shape[0]):
        for i in range(sc.n_uavs):
            f = full[b, i]
            others = [o for o in range(sc.n_uavs) if o != i]
            uav_rank = sorted(range(len(others)), key=lambda j: (((pos[b, others[j]] - pos[b, i]) ** 2).sum(), j))
            target_rank = sorted(range(sc.n_targets), key=lambda j: (((targets[b, j] - pos[b, i]) ** 2).sum(), j))
            pairs = f[whole.others].reshape(-1, 2)[uav_rank[:k]]
            quads = f[whole.targets].reshape(-1, TARGET_FEATURES)[target_rank[:k]]
            out[b, i] = np.concatenate([f[whole.own], pairs.ravel(), quads.ravel(), f[whole.targets.stop :]])
    return out


@pytest.mark.parametrize("k", [1, 3, 20])
@pytest.mark.parametrize("energy", [False, True])
@pytest.mark.parametrize(
    "search", ["whole, 32-bit keys", "whole, 64-bit keys", "rings, 32-bit keys", "rings, 64-bit keys"]
)
def test_nearest_parts_are_the_full_observations_parts_nearest_first(k, energy, search, monkeypatch):
    if search.endswith("64-bit keys"):  # the keys huge grids take
        monkeypatch.setattr(observation, "NARROW_KEYS_BELOW", 0)
    # The ring search large teams take, here for every set (its first rings hold too few for k = 3 and 20).
    monkeypatch.setattr(observation, "RINGS_BELOW", np.inf if search.startswith("rings") else 0.0)
    sc = CROWDED.replace(battery=30.0, chargers=((3, 3),)) if energy else CROWDED
    full_world, near_world = World(sc, batch=5, seed=4), World(sc.replace(observe_nearest=k), batch=5, seed=4)
    rng = np.random.default_rng(1)
    for _ in range(sc.max_steps + 2):
        got = observe(near_world)
        assert got.shape == (5, sc.n_uavs, VectorLayout.of(near_world.scenario).size)
        np.testing.assert_array_equal(got, reference(observe(full_world), full_world, k))
        actions = rng.integers(0, 6, size=(5, sc.n_uavs))
        for world in (full_world, near_world):
            result = world.step(actions)
            world.reset(result.done)


def test_the_ring_search_ranks_uavs_written_into_one_cell_as_the_whole_ranking_does(monkeypatch):
    sc = CROWDED.replace(observe_nearest=3)
    world = World(sc, batch=4, seed=3)
    world.uav_pos[1, 2] = world.uav_pos[1, 5]  # written from outside: the engine never lets two share a cell
    monkeypatch.setattr(observation, "RINGS_BELOW", 0.0)
    whole = observe(world)
    monkeypatch.setattr(observation, "RINGS_BELOW", np.inf)
    np.testing.assert_array_equal(observe(world), whole)


def test_blocks_of_environments_change_nothing(monkeypatch):
    sc = CROWDED.replace(observe_nearest=2)
    world = World(sc, batch=9, seed=2)
    whole = observe(world)
    monkeypatch.setattr(observation, "NEAREST_BLOCK", 2 * sc.n_uavs * sc.n_targets)  # two environments a block
    np.testing.assert_array_equal(observe(world), whole)


def test_the_team_env_passes_pettingzoos_checks_and_every_observation_lies_in_its_space():
    sc = CROWDED.replace(observe_nearest=2)
    parallel_api_test(dqtcp.parallel_env(sc), num_cycles=50)
    env = dqtcp.parallel_env(sc)
    obs, _ = env.reset(seed=0)
    for _ in range(3 * sc.max_steps):
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o), agent
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        if not env.agents:
            obs, _ = env.reset()
    single = gym.make(
        "dqtcp/TargetCoverage-v1", **dataclasses.asdict(CROWDED.replace(n_uavs=1, k=1, observe_nearest=3))
    )
    check_env(single.unwrapped)
    assert single.observation_space.shape == (2 + 3 * TARGET_FEATURES + 1,)


def test_hand_written_policies_read_the_worlds_view_whatever_the_observation_holds():
    sc = CROWDED.replace(observe_nearest=2, layout="fixed")
    world = World(sc, batch=1)
    with pytest.raises(ValueError, match=r"world\.view"):  # the observation alone does not hold the layout
        PlacementPolicy(sc).act(observe(world))
    full = sc.replace(observe_nearest=0)
    assert (
        PlacementPolicy(sc).act(observe(world), world.view()) == PlacementPolicy(full).act(observe(World(full)))
    ).all()
    assert run_episodes(sc, PlacementPolicy(sc), 1).summary() == run_episodes(full, PlacementPolicy(full), 1).summary()


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["scenario.observation=grid"], "observe_nearest.*vector observation"),
        (["scenario.observe_nearest=-1"], "observe_nearest.*must be in"),
    ],
)
def test_what_cannot_read_the_nearest_observation_is_refused_by_name(overrides, key):
    with pytest.raises(ConfigError, match=key):
        config.build(preset="paper-kcov", overrides=["scenario.observe_nearest=2", *overrides])


# Three UAVs and one target three cells above the base; two must scan it together. Each UAV sees only its
# nearest other UAV.
THREE = Scenario(
    width=6, height=6, n_uavs=3, k=2, n_targets=1, radius=1.5, max_steps=10, base=(3, 2),
    layout="explicit", targets=((3, 5),), observe_nearest=1,
)  # fmt: skip


def test_a_team_learns_k_coverage_from_the_nearest_observation():
    random = run_episodes(THREE, RandomPolicy(0), 300).summary()
    cfg = config.build(
        overrides=[
            "train.learner=shared",
            "train.episodes=400",
            "agent.epsilon_decay_episodes=200",
            "train.learning_starts=300",
            "train.eval_every=40",
        ]
    )
    result = train(dataclasses.replace(cfg, scenario=THREE), progress=False)
    assert random["k_coverage"] < 0.05
    assert result.final["k_coverage"] == 1.0 and result.final["mean_k_coverage"] >= 0.4

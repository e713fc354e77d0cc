"""Augmentation by the grid's symmetries: a mirrored transition must be one the engine would produce."""

import dataclasses

import numpy as np
import pytest
import torch
from tests.learning import gradient_steps

from dqtcp import config
from dqtcp.errors import ConfigError
from dqtcp.learn.networks import q_network
from dqtcp.learn.replay import Batch
from dqtcp.learn.symmetry import ACTION_MAPS, MirroredQ, Symmetries
from dqtcp.learn.train import new_learner, train
from dqtcp.world import engine
from dqtcp.world.observation import observe
from dqtcp.world.scenario import Scenario


def _image(cells: np.ndarray, transforms: np.ndarray, width: int, height: int) -> np.ndarray:
    """Cells (B, k, 2) under one transform per row, as the docstring of dqtcp.learn.symmetry defines them."""
    x, y = cells[..., 0].copy(), cells[..., 1].copy()
    swap, flip_x, flip_y = (
        (transforms // 4)[:, None] == 1,
        (transforms // 2 % 2)[:, None] == 1,
        (transforms % 2)[:, None] == 1,
    )
    x, y = np.where(swap, y, x), np.where(swap, x, y)
    x = np.where(flip_x, width - 1 - x, x)
    y = np.where(flip_y, height - 1 - y, y)
    return np.stack([x, y], axis=-1)


SCENARIOS = {
    "one UAV": Scenario(layout="random"),
    "four UAVs, k = 2": Scenario(n_uavs=4, k=2, layout="random"),
    "rectangle": Scenario(width=14, height=9, n_uavs=2, k=2, layout="random", base=(7, 4)),
    "energy, charger at the centre": Scenario(
        width=21, height=21, n_uavs=3, k=2, layout="random", base=(10, 10), battery=12.0, recharge=3.0
    ),
    "grid observation": Scenario(width=11, height=11, n_uavs=2, k=2, layout="random", base=(5, 5), observation="grid"),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_mirrored_world_steps_to_the_mirrored_observation_with_the_same_reward(name):
    sc = SCENARIOS[name]
    sym = Symmetries.of(sc)
    b, rng = 64, np.random.default_rng(1)
    world = engine.World(sc, batch=b, seed=0)
    for _ in range(5):
        world.step(rng.integers(0, 6, size=(b, sc.n_uavs)))
    transforms = sym.draw(b, rng).numpy()
    assert set(transforms) == set(range(8 if sc.width == sc.height else 4))
    mirror = engine.World(sc, batch=b, seed=0)
    mirror.load_state_dict(world.state_dict())
    mirror.uav_pos = _image(world.uav_pos, transforms, sc.width, sc.height)
    mirror.target_pos = _image(world.target_pos, transforms, sc.width, sc.height)
    t = torch.as_tensor(transforms)
    for _ in range(sc.max_steps - 5):
        obs = torch.as_tensor(observe(world))
        torch.testing.assert_close(sym.observations(obs, t), torch.as_tensor(observe(mirror)))
        actions = rng.integers(0, 6, size=(b, sc.n_uavs))
        mapped = ACTION_MAPS[t].gather(1, torch.as_tensor(actions)).numpy()
        step, step_mirror = world.step(actions), mirror.step(mapped)
        np.testing.assert_allclose(step.agent_rewards, step_mirror.agent_rewards)
        np.testing.assert_array_equal(world.degree, mirror.degree)
        np.testing.assert_allclose(world.battery, mirror.battery)


def test_every_transform_maps_the_moves_one_to_one_and_keeps_scan_and_stay():
    assert ACTION_MAPS[0].tolist() == list(range(6))
    for row in ACTION_MAPS:
        assert sorted(row.tolist()) == list(range(6))
        assert row[engine.SCAN] == engine.SCAN and row[engine.STAY] == engine.STAY
    # Transpose then mirror both axes: up (y+1) becomes right (x+1), then left (x-1).
    assert ACTION_MAPS[7, engine.UP] == engine.LEFT


def test_a_joint_batch_gets_one_transform_for_all_its_uavs():
    sc = SCENARIOS["four UAVs, k = 2"]
    sym = Symmetries.of(sc)
    world = engine.World(sc, batch=32, seed=3)
    obs = torch.as_tensor(observe(world))
    actions = torch.full((32, 4), engine.UP)
    batch = Batch(obs, actions, torch.zeros(32), obs, torch.ones(32))
    out = sym.augment(batch, np.random.default_rng(0))
    assert (out.actions == out.actions[:, :1]).all()  # the same image of "up" for all four UAVs
    assert len(set(out.actions[:, 0].tolist())) == 4  # up goes to each of the four moves somewhere
    torch.testing.assert_close(out.obs[..., -1], obs[..., -1])  # time left does not change


def test_augment_is_refused_where_the_vector_observation_does_not_show_the_world():
    sc = Scenario(no_fly=((3, 3),))
    with pytest.raises(ConfigError, match=r"agent\.augment.*no-fly"):
        Symmetries.of(sc)
    Symmetries.of(dataclasses.replace(sc, observation="grid"))


def test_every_learner_trains_with_augment_and_the_relational_network():
    for learner in ("independent", "shared", "vdn"):
        overrides = [
            "scenario.layout=random",
            "scenario.max_steps=8",
            "agent.augment=true",
            "agent.network=relational",
            "agent.offset_embedding=8",
            "train.episodes=16",
            "train.num_envs=4",
            "train.learning_starts=32",
            "agent.batch_size=32",  # the preset's batch is larger than 16 short episodes hold
            "train.eval_every=0",
            f"train.learner={learner}",
        ]
        result = train(config.build(preset="paper-kcov", overrides=overrides), progress=False)
        assert result.episodes >= 16 and gradient_steps(result.learner) > 0, learner


def test_an_offset_embedding_without_a_set_network_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"agent\.offset_embedding.*'set', 'relational' or 'team'"):
        config.build(overrides=["agent.offset_embedding=32"])
    assert config.build(overrides=["agent.offset_embedding=32", "agent.network=set"]).agent.offset_embedding == 32


def _net(sc: Scenario, seed: int) -> torch.nn.Module:
    """An untrained network for ``sc``'s observation: far from symmetric, which is what these tests need."""
    torch.manual_seed(seed)
    shape = observe(engine.World(sc, batch=1, seed=0)).shape[2:]
    return q_network(shape, engine.N_ACTIONS, (32,))


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_symmetric_play_rates_every_mirror_image_of_a_state_alike(name):
    """Q(g s, g a) = Q(s, a) for every transform g, even for a network that is itself far from it."""
    sc = SCENARIOS[name]
    sym, net = Symmetries.of(sc), _net(sc, 0)
    world = engine.World(sc, batch=16, seed=2)
    world.step(np.random.default_rng(2).integers(0, 6, size=(16, sc.n_uavs)))
    obs = torch.as_tensor(observe(world)[:, 0])
    with torch.no_grad():
        values = sym.mean_q(net, obs)
        assert not torch.allclose(
            net(sym.observations(obs, torch.ones(16, dtype=torch.int64))), net(obs)[:, ACTION_MAPS[1]]
        )
        for g in range(sym.count):
            image = sym.mean_q(net, sym.observations(obs, torch.full((16,), g)))
            torch.testing.assert_close(image[:, ACTION_MAPS[g]], values)


def test_symmetric_play_is_the_mean_over_the_images_written_out_one_by_one():
    sc = SCENARIOS["rectangle"]
    sym, net = Symmetries.of(sc), _net(sc, 1)
    obs = torch.as_tensor(observe(engine.World(sc, batch=8, seed=4))[:, 1])
    with torch.no_grad():
        by_hand = sum(net(sym.observations(obs, torch.full((8,), g)))[:, ACTION_MAPS[g]] for g in range(4)) / 4
    np.testing.assert_allclose(MirroredQ(net, sym).q_values(obs.numpy()), by_hand.numpy(), rtol=1e-5, atol=1e-6)


def test_every_learner_plays_symmetrically_when_asked_and_explores_with_its_plain_network():
    for learner in ("independent", "shared", "vdn"):
        overrides = ["scenario.layout=random", f"train.learner={learner}", "train.num_envs=4"]
        cfg = config.build(preset="paper-kcov", overrides=[*overrides, "agent.symmetric_play=true"])
        mirrored, plain = new_learner(cfg), new_learner(config.build(preset="paper-kcov", overrides=overrides))
        world, moves = engine.World(cfg.scenario, batch=64, seed=5), np.random.default_rng(5)
        for _ in range(6):
            world.step(moves.integers(0, 6, size=(64, cfg.scenario.n_uavs)))
        obs = observe(world)
        assert all(isinstance(q, MirroredQ) for q in mirrored.policy().q_functions)
        for q in [*mirrored.policy().q_functions, *plain.policy().q_functions]:  # no action preferred at the start
            [layer for layer in q.net.modules() if isinstance(layer, torch.nn.Linear)][-1].bias.data.zero_()
        assert (mirrored.policy().act(obs) != plain.policy().act(obs)).any()
        rng, rng_plain = np.random.default_rng(0), np.random.default_rng(0)
        np.testing.assert_array_equal(mirrored.act(obs, 10**6, rng)[0], plain.act(obs, 10**6, rng_plain)[0])


def test_symmetric_play_is_refused_where_a_mirror_image_is_not_one_of_the_world_and_by_the_assign_learner():
    with pytest.raises(ConfigError, match=r"agent\.symmetric_play.*no-fly"):
        config.build(overrides=["agent.symmetric_play=true", "scenario.no_fly=[[3, 3]]"])
    with pytest.raises(ConfigError, match=r"agent\.symmetric_play.*assign"):
        config.build(
            preset="paper-kcov",
            overrides=[
                "agent.symmetric_play=true",
                "train.learner=assign",
                "train.teacher=none",
                "scenario.layout=random",
            ],
        )

import dataclasses

import numpy as np
import pytest
import torch
from tests.learning import gradient_steps

from dqtcp import config
from dqtcp.errors import ConfigError
from dqtcp.experiments.training import train
from dqtcp.judge.evaluate import run_episodes
from dqtcp.learn.learners import make_learner
from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
from dqtcp.world import engine
from dqtcp.world.observation import observe
from dqtcp.world.scenario import Scenario, preset

# One target two cells above the base: one UAV reaches it in one move, the other needs three (around
# it), and only both scanning together earn the k-coverage reward.
TWO = Scenario(
    width=6,
    height=6,
    n_uavs=2,
    k=2,
    n_targets=1,
    radius=1.5,
    max_steps=10,
    base=(3, 3),
    layout="explicit",
    targets=((3, 5),),
)


def quick(learner, *overrides):
    cfg = config.build(
        overrides=[
            f"train.learner={learner}",
            "train.episodes=400",
            "agent.epsilon_decay_episodes=200",
            "train.learning_starts=300",
            "train.eval_every=40",
            *overrides,
        ]
    )
    return dataclasses.replace(cfg, scenario=TWO)


@pytest.mark.slow  # trains each of the four learners to a score
@pytest.mark.parametrize("learner", ["independent", "shared", "vdn", "assign"])
def test_each_learner_beats_random_play_at_k_coverage(learner):
    random = run_episodes(TWO, RandomPolicy(0), 300).summary()
    result = train(quick(learner), progress=False)
    assert random["k_coverage"] < 0.02 and random["mean_k_coverage"] < 0.02
    assert result.final["k_coverage"] == result.final["k_coverage_max"] == 1.0
    assert result.final["mean_k_coverage"] >= 0.4


def test_per_uav_parameters_really_differ():
    cfg = dataclasses.replace(
        config.build(
            preset="paper-kcov",
            overrides=[
                "train.learner=independent",
                "agent.lr=0.001",
                "agents.uav_2.lr=0.01",
                "agents.uav_1.epsilon_decay_episodes=5",
            ],
        )
    )
    learner = make_learner(cfg, 0)
    lrs = [a.optimizer.lr for a in learner.agents]
    assert lrs == [0.001, 0.001, 0.01, 0.001]
    obs = np.zeros((64, 4, 29), dtype=np.float32)
    _, eps = learner.act(obs, episode=10, rng=np.random.default_rng(0))
    assert eps[1] == pytest.approx(cfg.agent.epsilon_end) and eps[0] > 0.9
    assert not all(
        torch.equal(p, q) for p, q in zip(learner.agents[0].online.parameters(), learner.agents[1].online.parameters())
    )


def test_learners_refuse_per_uav_settings_they_cannot_honour():
    with pytest.raises(ConfigError, match="shared learner"):
        make_learner(config.build(preset="paper-kcov", overrides=["train.learner=shared", "agents.uav_1.lr=0.01"]), 0)
    with pytest.raises(ConfigError, match=r"agents\.uav_1\.lr"):
        make_learner(config.build(preset="paper-kcov", overrides=["train.learner=vdn", "agents.uav_1.lr=0.01"]), 0)
    make_learner(config.build(preset="paper-kcov", overrides=["train.learner=vdn", "agents.uav_1.epsilon_end=0.2"]), 0)
    with pytest.raises(ConfigError, match="uav_7"):
        config.build(preset="paper-kcov", overrides=["agents.uav_7.lr=0.01"])


def test_greedy_placement_baseline_reaches_the_oracle_k_coverage():
    sc = preset("paper-kcov")
    summary = run_episodes(sc, PlacementPolicy(sc), 1).summary()
    assert summary["k_coverage"] == summary["k_coverage_max"] == 1.0
    assert summary["k_coverage_ratio"] == 1.0


@pytest.mark.parametrize("relational", [False, True])
@pytest.mark.parametrize("embedding", [0, 8])
def test_set_network_does_not_depend_on_the_order_of_the_targets(relational, embedding):
    from dqtcp.learn.networks import TargetFeatures, q_network
    from dqtcp.world.observation import obs_size, target_slice

    sc = Scenario(n_uavs=2, k=2, n_targets=4)
    start, m = target_slice(sc)
    targets = TargetFeatures(start, m, (sc.width - 1, sc.height - 1))
    net = q_network(obs_size(sc), 6, (32,), targets=targets, relational=relational, embedding=embedding)
    x = torch.rand(7, obs_size(sc)) * 2 - 1
    perm = torch.tensor([2, 0, 3, 1])
    shuffled = x.clone()
    shuffled[:, start : start + 4 * m] = x[:, start : start + 4 * m].reshape(7, m, 4)[:, perm].reshape(7, -1)
    torch.testing.assert_close(net(x), net(shuffled))
    other = x.clone()
    other[:, start] += 0.5
    assert not torch.allclose(net(x), net(other))


def test_offset_embedding_gives_every_exact_cell_offset_its_own_row():
    from dqtcp.learn.networks import TargetFeatures, TargetSetQNetwork

    net = TargetSetQNetwork(10, TargetFeatures(2, 1, (19, 9)), 6, (8,), embedding=4)
    cells = torch.stack(torch.meshgrid(torch.arange(-19, 20), torch.arange(-9, 10), indexing="ij"), -1).reshape(-1, 2)
    rows = net._cell(cells / torch.tensor([19.0, 9.0]))
    assert sorted(rows.tolist()) == list(range(39 * 19)) == list(range(net.embed.num_embeddings))


def test_grid_observation_gets_a_cnn_and_every_learner_trains_on_it(small):
    for learner in ("independent", "shared", "vdn"):
        sc = small.replace(observation="grid", n_uavs=2, k=2)
        overrides = ["train.episodes=24", "train.learning_starts=64", "train.eval_every=0", f"train.learner={learner}"]
        cfg = dataclasses.replace(config.build(overrides=overrides), scenario=sc)
        result = train(cfg, progress=False)
        assert result.episodes >= 24 and gradient_steps(result.learner) > 0, learner
        obs = observe(engine.World(sc, batch=3, seed=1))
        assert result.learner.policy().act(obs).shape == (3, 2)
    with pytest.raises(ConfigError, match="'set' reads the vector observation"):
        train(dataclasses.replace(config.build(overrides=["agent.network='set'"]), scenario=sc), progress=False)


def test_the_learning_rate_falls_linearly_to_lr_end_and_stays_put_by_default():
    from dqtcp.learn.dqn import learning_rate

    base = [
        "scenario.max_steps=8",
        "train.episodes=32",
        "train.num_envs=4",
        "train.learning_starts=16",
        "train.eval_every=0",
    ]
    for learner in ("independent", "shared", "vdn"):
        overrides = [*base, f"train.learner={learner}", "agent.lr=0.001", "agent.lr_end=0.0001"]
        cfg = config.build(preset="paper-kcov", overrides=[*overrides, "agent.lr_decay_episodes=16"])
        result = train(cfg, progress=False)
        trained = result.learner
        if learner == "independent":
            optimizers = [a.optimizer for a in trained.agents]
        else:
            optimizers = [trained.agent.optimizer if learner == "shared" else trained.optimizer]
        assert all(o.lr == pytest.approx(1e-4) for o in optimizers), learner
    halfway = config.build(overrides=["agent.lr=0.001", "agent.lr_end=0.0001", "agent.lr_decay_episodes=100"]).agent
    assert learning_rate(halfway, 50) == pytest.approx(0.00055)
    assert learning_rate(config.build(overrides=["agent.lr=0.001"]).agent, 10**6) == 0.001


def test_acting_makes_no_optimiser_state_only_learning_does():
    """The learning rate is set where it is used: exploring (as a rollout worker or an evaluation does)
    leaves every optimiser without moments, and the first gradient step makes them."""
    from dqtcp.learn.train import new_learner
    from dqtcp.world import engine
    from dqtcp.world.observation import observe

    base = ["train.num_envs=2", "train.learning_starts=2", "agent.batch_size=2", "agent.lr_end=0.0001"]
    for learner in ("independent", "shared", "vdn", "assign"):
        overrides = [*base, f"train.learner={learner}", *(["train.teacher=none"] if learner == "assign" else [])]
        cfg = config.build(preset="paper-kcov", overrides=overrides)
        trained = new_learner(cfg)
        owners = trained.agents if learner == "independent" else [trained.agent] if learner == "shared" else [trained]
        adams = [a.optimizer for a in owners]
        world = engine.World(cfg.scenario, batch=2, seed=0)
        rng = np.random.default_rng(0)
        done = False
        while not done:  # the assign learner stores an episode's decisions when it ends
            obs = observe(world)
            actions, _ = trained.act(obs, 0, rng)
            step = world.step(actions)
            trained.store(obs, actions, step, observe(world))
            done = bool(step.done.any())
        assert all(not a.state for a in adams), learner
        assert trained.update(rng, episode=10**6) is not None
        assert all(a.state and a.lr == pytest.approx(1e-4) for a in adams), learner


def _team_features(sc: Scenario):
    from dqtcp.learn.networks import TargetFeatures
    from dqtcp.world.observation import obs_size, target_slice

    start, m = target_slice(sc)
    return TargetFeatures(start, m, (sc.width - 1, sc.height - 1), obs_size(sc))


def test_team_network_reads_targets_and_other_uavs_as_sets_with_no_weight_tied_to_n_m_or_grid():
    from dqtcp.learn.networks import TeamQNetwork
    from dqtcp.world import engine
    from dqtcp.world.observation import observe

    sc = Scenario(n_uavs=4, k=2, n_targets=5, layout="random")
    torch.manual_seed(0)
    net = TeamQNetwork(_team_features(sc), 6, (32,), embedding=8)
    world = engine.World(sc, batch=7, seed=1)
    world.step(np.random.default_rng(0).integers(0, 6, size=(7, 4)))
    x = torch.as_tensor(observe(world)[:, 0])
    start, m = _team_features(sc).start, sc.n_targets
    shuffled = x.clone()
    shuffled[:, start : start + 4 * m] = x[:, start : start + 4 * m].reshape(7, m, 4)[:, [3, 0, 4, 1, 2]].reshape(7, -1)
    shuffled[:, 2:start] = x[:, 2:start].reshape(7, 3, 2)[:, [2, 0, 1]].reshape(7, -1)
    torch.testing.assert_close(net(x), net(shuffled))
    moved = x.clone()
    moved[:, 2] += 1 / 19  # another UAV one cell over changes what this one should do
    assert not torch.allclose(net(x), net(moved))
    # The same weights serve another team size, target count and grid.
    other = TeamQNetwork(_team_features(Scenario(width=32, height=24, n_uavs=12, k=3, n_targets=15)), 6, (32,), 8)
    other.load_state_dict(net.state_dict())


def test_every_learner_trains_the_team_network():
    for learner in ("independent", "shared", "vdn"):
        cfg = config.build(
            preset="paper-kcov",
            overrides=[
                "scenario.max_steps=8",
                "train.episodes=16",
                "train.num_envs=4",
                "train.learning_starts=16",
                "agent.batch_size=16",  # the preset's batch is larger than 16 short episodes hold
                "train.eval_every=0",
                f"train.learner={learner}",
                "agent.network=team",
                "agent.augment=true",
            ],
        )
        result = train(cfg, progress=False)
        assert result.episodes >= 16 and gradient_steps(result.learner) > 0, learner


def test_greedy_placement_goes_around_a_uav_parked_in_its_way():
    from dqtcp.world import engine
    from dqtcp.world.observation import observe

    sc = Scenario(width=9, height=9, n_uavs=2, k=2, layout="explicit", targets=((0, 8),), n_targets=1, base=(4, 4))
    world = engine.World(sc, batch=1)
    world.uav_pos[0] = [(4, 3), (4, 4)]  # UAV 1 sits on its own goal, right above UAV 0
    policy = PlacementPolicy(sc)
    policy._goals[world.target_pos[0].tobytes()] = np.array([(4, 7), (4, 4)])
    for _ in range(8):
        world.step(policy.act(observe(world)))
    assert world.uav_pos[0].tolist() == [[4, 7], [4, 4]]


def test_greedy_placement_passes_a_uav_flying_head_on_at_it():
    from dqtcp.world import engine
    from dqtcp.world.observation import observe

    # Both UAVs fly along x = 0, towards each other: each one's next cell is the other's. Waiting for
    # the other would last for ever; the later UAV steps aside, then both go on (4 + 1 + 1 steps at most).
    sc = Scenario(width=9, height=9, n_uavs=2, k=2, layout="explicit", targets=((8, 8),), n_targets=1, base=(4, 4))
    world = engine.World(sc, batch=1)
    world.uav_pos[0] = [(0, 4), (0, 5)]
    policy = PlacementPolicy(sc)
    policy._goals[world.target_pos[0].tobytes()] = np.array([(0, 8), (0, 1)])
    for _ in range(8):
        world.step(policy.act(observe(world)))
    assert world.uav_pos[0].tolist() == [[0, 8], [0, 1]]


@pytest.mark.slow  # 200 placement programs
def test_greedy_placement_with_the_k_coverage_objective_reaches_the_oracle_on_held_out_layouts():
    from dqtcp.judge import heldout

    sc = preset("paper-kcov").replace(layout="random")
    episodes = heldout.run(sc, PlacementPolicy(sc, "k_coverage"), heldout.heldout_layouts(sc, 200, 7))
    ratio = episodes.k_coverage_ratio
    assert ratio is not None and (ratio >= 1).mean() >= 0.98 and ratio.mean() >= 0.99


class _WanderFirst:
    """Random moves for the first ``steps`` steps, then ``policy``: states a teacher's own episodes never reach."""

    def __init__(self, policy, steps: int) -> None:
        self.policy, self.steps, self.t, self.rng = policy, steps, 0, np.random.default_rng(0)

    def act(self, obs, world=None):
        self.t += 1
        if self.t <= self.steps:
            return self.rng.integers(0, 4, size=obs.shape[:2])
        return self.policy.act(obs, world)


def test_the_rematching_teacher_labels_states_its_own_episodes_never_reach():
    from dqtcp.judge import heldout

    sc = preset("paper-kcov").replace(layout="random")
    layouts = heldout.heldout_layouts(sc, 100, 7)
    teacher = PlacementPolicy(sc, "k_coverage", rematch=True)
    fresh = heldout.run(sc, teacher, layouts).k_coverage_ratio
    assert fresh is not None and fresh.mean() >= 0.99  # as good as matching from the start cells
    # After 8 random steps the UAVs are scattered; matched afresh from there, the teacher still gets
    # the k-coverage maximum on nearly every layout in the 22 steps left.
    late = heldout.run(sc, _WanderFirst(teacher, 8), layouts).k_coverage_ratio
    assert late is not None and late.mean() >= 0.95
    # The action depends on the observation alone: a teacher with a history answers as a fresh one.
    world = engine.World(sc, batch=16, seed=3)
    for _ in range(5):
        world.step(np.random.default_rng(2).integers(0, 4, size=(16, sc.n_uavs)))
    obs = observe(world)
    assert (teacher.act(obs) == PlacementPolicy(sc, "k_coverage", rematch=True).act(obs)).all()


def test_teacher_advice_labels_every_step_the_learner_drives():
    from dqtcp.learn.replay import NO_ADVICE
    from dqtcp.learn.train import Trainer

    cfg = config.build(
        preset="paper-kcov",
        overrides=[
            "layout=random",
            "train.episodes=8",
            "train.num_envs=4",
            "train.teacher_share=0",
            "train.teacher_advice=true",
            "train.learning_starts=100000",
        ],
    )
    trainer = Trainer(cfg, None)
    trainer.run(progress=False)
    (buffer,) = trainer.learner.replays()
    n, rows = cfg.scenario.n_uavs, buffer.filled
    advice = buffer.advice[:rows].reshape(rows, -1, n)
    assert (advice != NO_ADVICE).all()
    obs = buffer.obs[:rows].reshape(rows, -1, n, buffer.obs.shape[-1])[..., :-n]  # without the UAV index
    teacher = PlacementPolicy(cfg.scenario, cfg.scenario.objective, rematch=True)
    for row in range(0, rows, 7):
        assert (teacher.act(obs[row]) == advice[row]).all()
    assert (buffer.actions[:rows] != buffer.advice[:rows]).any()  # the learner drove, exploring


def test_teacher_advice_needs_a_teacher():
    with pytest.raises(ConfigError, match=r"train\.teacher_advice.*train\.teacher"):
        config.build(preset="paper-kcov", overrides=["train.teacher=none", "train.teacher_advice=true"])


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_paper_kcov_preset_trains_to_full_k_coverage_by_itself(seed):
    # `dqtcp train --preset paper-kcov` with no other settings: its recipe has the greedy placement
    # teacher drive half the first 250 episodes; the same budget without the teacher ends near 0.8.
    result = train(config.build(preset="paper-kcov", overrides=[f"train.seed={seed}"]), progress=False)
    sc = preset("paper-kcov")
    greedy = run_episodes(sc, PlacementPolicy(sc), 1).summary()
    assert "kept_from" not in result.final  # the last weights, not a kept evaluation
    assert result.final["k_coverage"] == 1.0
    assert result.final["return"] >= 0.98 * greedy["return"]


def test_every_network_the_config_names_is_built_by_the_registry():
    from dqtcp.learn.learners import _targets
    from dqtcp.learn.networks import NETWORKS, network_for
    from dqtcp.settings import choices
    from dqtcp.world.observation import obs_size

    assert set(NETWORKS) == set(choices(config.AgentConfig, "network"))
    sc = Scenario(n_uavs=3, k=2, n_targets=4)
    x = torch.rand(5, obs_size(sc)) * 2 - 1
    for name in NETWORKS:
        agent = config.AgentConfig(network=name, hidden=(16,))
        net = network_for(agent, obs_size(sc), 6, _targets(agent, sc))
        assert net(x).shape == (5, 6), name
    with pytest.raises(ValueError, match="'team' reads the vector observation's targets"):
        network_for(config.AgentConfig(network="team"), obs_size(sc), 6, None)


def test_a_loaded_learner_acts_without_touching_its_optimiser_and_saves_the_same(tmp_path):
    from dqtcp.learn.train import load_learner

    for learner in ("independent", "vdn"):
        out = tmp_path / learner
        cfg = config.build(
            preset="paper-kcov", overrides=[f"train.learner={learner}", "train.episodes=24", "train.learning_starts=64"]
        )
        trained = train(cfg, out=out, progress=False)
        _, loaded = load_learner(out)
        run_episodes(cfg.scenario, loaded.policy(), 2)
        saved, again = trained.learner.state_dict(), loaded.state_dict()  # acting left the moments as saved
        first = saved["agents"][0]["optimizer"] if learner == "independent" else saved["optimizer"]
        second = again["agents"][0]["optimizer"] if learner == "independent" else again["optimizer"]
        assert first["state"].keys() == second["state"].keys() and first["state"]
        assert all(
            torch.equal(first["state"][i][name], second["state"][i][name])
            for i in first["state"]
            for name in ("step", "exp_avg", "exp_avg_sq")
        )

import dataclasses

import numpy as np
import pytest
import torch

from dqtcp import config
from dqtcp.errors import ConfigError
from dqtcp.judge import heldout
from dqtcp.judge.oracle import cover_matrix
from dqtcp.learn.assignment import (
    FEATURES,
    AssignmentPolicy,
    CandidateQNetwork,
    Planner,
    candidates,
    cover_sets,
)
from dqtcp.learn.train import train
from dqtcp.policies.baselines import ScanInPlacePolicy
from dqtcp.world import engine
from dqtcp.world.layouts import draw_targets
from dqtcp.world.scenario import Scenario, preset

KCOV = preset("paper-kcov").replace(layout="random")


def layouts(scenario, count, seed=0):
    return draw_targets(scenario, np.random.default_rng(seed), count)


def test_every_cell_that_covers_a_target_covers_exactly_its_set():
    for t in layouts(KCOV, 20):
        s = cover_sets(KCOV, t)
        cells, covers = cover_matrix(KCOV, t)
        useful = covers.any(1)
        assert (s.cells == cells[useful]).all()
        assert (s.sets[s.set_of] == covers[useful]).all()
        assert len(np.unique(s.sets, axis=0)) == len(s.sets)
        assert (np.diff(s.sets.sum(1)) <= 0).all()  # the largest first


def test_candidates_are_the_largest_sets_a_free_cell_still_covers():
    for t in layouts(KCOV, 30, seed=1):
        s = cover_sets(KCOV, t)
        rng = np.random.default_rng(0)
        for _ in range(5):
            taken = rng.random(len(s.cells)) < 0.5
            options = candidates(s, taken)
            free = np.unique(s.set_of[~taken])
            assert set(options) <= set(free)
            for a in options:  # none inside another candidate
                assert not any((s.sets[a] <= s.sets[b]).all() and a != b for b in options)
            for f in free:  # every set a free cell covers lies inside a candidate
                assert any((s.sets[f] <= s.sets[a]).all() for a in options)


def test_a_set_whose_only_cell_is_taken_gives_way_to_its_largest_subsets():
    for t in layouts(KCOV, 200, seed=2):
        s = cover_sets(KCOV, t)
        top = candidates(s, np.zeros(len(s.cells), bool))
        lonely = [a for a in top if (s.set_of == a).sum() == 1 and s.sets[a].sum() >= 2]
        if lonely:
            break
    else:
        pytest.skip("no layout with a one-cell set of two targets")
    a = lonely[0]
    after = candidates(s, s.set_of == a)
    assert a not in after
    assert any((s.sets[b] <= s.sets[a]).all() and s.sets[b].sum() == s.sets[a].sum() - 1 for b in after)


def test_a_plan_puts_the_uavs_on_distinct_cells_that_watch_what_they_chose():
    planner = Planner(KCOV)
    rng = np.random.default_rng(3)
    batch = layouts(KCOV, 40, seed=3)

    def choose(features):
        valid = features[..., 0] > 0.5
        return np.array([rng.choice(np.flatnonzero(row)) for row in valid])

    goals, features, choices, gains = planner.decode(batch, choose)
    assert goals.shape == (40, KCOV.n_uavs, 2) and features.shape[-1] == FEATURES
    radius_sq = engine.radius_sq_cells(KCOV.radius)
    for e, t in enumerate(batch):
        assert len({tuple(g) for g in goals[e]}) == KCOV.n_uavs
        assert (choices[e] >= 0).all()
        watched = engine.coverage(goals[e][None], np.ones((1, KCOV.n_uavs), bool), t[None], radius_sq)[0]
        assert watched.any(1).all()  # every UAV watches at least one target
        k_covered = (watched.sum(0) >= KCOV.k).sum()  # the plan's gains add up to its static k-coverage
        assert gains[e].sum() == pytest.approx(k_covered / KCOV.n_targets) and (gains[e] >= 0).all()


def test_one_network_plays_any_team_size_and_grid():
    """Even untrained, whatever its initial weights, the plan flies UAVs to cover sets: on each size it
    k-covers more at the end than staying at the base and scanning does."""
    for sc in (KCOV, KCOV.replace(n_uavs=12, k=3, n_targets=15, width=32, height=32, max_steps=50)):
        layouts = heldout.heldout_layouts(sc, 8, 0)
        staying = heldout.run(sc, ScanInPlacePolicy(), layouts).metrics["k_coverage"]
        for seed in range(5):
            torch.manual_seed(seed)
            net = CandidateQNetwork(32)
            planned = heldout.run(sc, AssignmentPolicy(net, sc, pilot="planned"), layouts).metrics["k_coverage"]
            assert planned.shape == (8,)
            assert planned.mean() >= staying.mean() + 0.02, seed


def test_the_assign_learner_takes_no_teacher_and_no_per_uav_settings():
    with pytest.raises(ConfigError, match=r"train\.teacher"):
        config.build(preset="paper-kcov", overrides=["train.learner=assign", "train.teacher=placement"])
    with pytest.raises(ConfigError, match="agents"):
        config.build(
            preset="paper-kcov", overrides=["train.learner=assign", "train.teacher=none", "agents.uav_1.lr=0.01"]
        )


def test_learning_where_to_go_beats_the_untrained_plan_on_held_out_layouts():
    sc = KCOV.replace(width=14, height=14, n_targets=4, n_uavs=3, max_steps=20, objective="k_coverage")
    cfg = config.build(
        preset="paper-kcov",
        overrides=[
            "train.learner=assign",
            "train.teacher=none",
            "train.episodes=1200",
            "train.num_envs=32",
            "train.updates_per_step=1",
            "train.learning_starts=600",
            "train.eval_every=0",
            "agent.epsilon_decay_episodes=600",
            "agent.epsilon_end=0.05",
            "agent.lr=0.0005",
            "agent.loss=huber",
            "agent.hidden=[64]",
        ],
    )
    cfg = dataclasses.replace(cfg, scenario=sc)
    test = heldout.heldout_layouts(sc, 200, 2026)
    torch.manual_seed(0)
    before = heldout.run(sc, AssignmentPolicy(CandidateQNetwork(64), sc), test).k_coverage_ratio.mean()
    result = train(cfg, progress=False)
    after = heldout.run(sc, result.learner.policy(), test).k_coverage_ratio.mean()
    assert after >= 0.9 and after >= before + 0.1, (before, after)


TASKS = [
    "train.learner=assign",
    "train.teacher=none",
    "scenario.layout=random",
    "tasks.n_uavs=[2,8]",
    "tasks.k=[1,3]",
    "tasks.n_targets=[3,10]",
    "tasks.size=[16,28]",
]


def test_tasks_are_drawn_from_their_ranges_with_k_never_above_n():
    cfg = config.build(preset="paper-kcov", overrides=TASKS)
    rng = np.random.default_rng(0)
    drawn = [config.draw_task(cfg, rng)[1] for _ in range(300)]
    assert all(2 <= s.n_uavs <= 8 and 1 <= s.k <= min(3, s.n_uavs) and 3 <= s.n_targets <= 10 for s in drawn)
    assert all(16 <= s.width == s.height <= 28 and s.base_cell == (s.width // 2, s.width // 2) for s in drawn)
    assert {s.n_uavs for s in drawn} == set(range(2, 9)) and {s.k for s in drawn} == {1, 2, 3}
    assert all(s.max_steps == cfg.scenario.max_steps for s in drawn)  # not given: the scenario's
    assert "[tasks]" in cfg.to_toml() and "[tasks]" not in config.build(preset="paper-kcov").to_toml()


@pytest.mark.parametrize(
    ("extra", "key", "words"),
    [
        (["tasks.n_uavs=[2,3]", "tasks.k=[4,5]"], "tasks.k", "more UAVs than the most tasks have"),
        (["tasks.n_targets=[300,400]", "tasks.size=[10,12]"], "tasks.n_targets", "no task of the distribution"),
        (["tasks.n_uavs=[50,60]", "tasks.size=[4,6]"], "tasks.n_uavs", "no task of the distribution"),
        (["tasks.size=[9,3]"], "tasks.size", "low <= high"),
        (["tasks.size=[3]"], "tasks.size", "low <= high"),
        (["train.learner=shared"], "tasks", "only the assign learner"),
        (["scenario.layout=fixed"], "tasks", "layout = 'random'"),
        (["scenario.terminate_on_full_coverage=true"], "tasks", "ends together"),
    ],
)
def test_a_task_distribution_that_cannot_be_met_is_refused_by_name(extra, key, words):
    with pytest.raises(ConfigError, match=words) as caught:
        config.build(preset="paper-kcov", overrides=[*TASKS, *extra])
    assert caught.value.key == key


def test_training_over_tasks_logs_each_episodes_task_and_plays_the_base_scenario(tmp_path):
    overrides = [
        *TASKS,
        "tasks.size=[12,16]",
        "tasks.max_steps=[10,14]",
        "train.episodes=96",
        "train.num_envs=8",
        "train.learning_starts=40",
        "train.eval_every=0",
        "train.eval_episodes=4",
        "train.updates_per_step=1",
        "agent.hidden=[16]",
        "agent.batch_size=16",
    ]
    cfg = config.build(preset="paper-kcov", overrides=overrides)
    train(cfg, out=tmp_path / "run", progress=False)
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert header[header.index("loss") + 1 : header.index("loss") + 6] == [
        "task/n_uavs",
        "task/k",
        "task/n_targets",
        "task/size",
        "task/max_steps",
    ]
    assert sum(c.endswith("/blocked_moves") for c in header) == 8  # the largest team's columns
    tasks = [dict(zip(header, r.split(","))) for r in rows[1:]]
    for t in tasks:
        n, steps = int(t["task/n_uavs"]), int(t["task/max_steps"])
        assert int(t["steps"]) == steps and 10 <= steps <= 14
        assert t[f"uav_{n - 1}/return"] != "" and (n == 8 or t[f"uav_{n}/return"] == "")
    assert len({t["task/n_uavs"] for t in tasks}) > 1


def test_cover_set_tables_match_their_plain_formulas() -> None:
    """The subset table and the nearest free cell of each candidate, computed the fast way, equal the
    plain (sets x sets x targets) and (cells x candidates) formulas on random layouts and claims."""
    from dqtcp.learn.assignment import cover_sets, nearest_free

    rng = np.random.default_rng(3)
    for n, m, size in ((4, 5, 20), (12, 15, 32), (8, 40, 24)):
        sc = Scenario(n_uavs=n, k=2, n_targets=m, width=size, height=size, layout="random")
        for layout in heldout.heldout_layouts(sc, 3, int(rng.integers(1 << 30))):
            s = cover_sets(sc, layout)
            plain = (s.sets[:, None] <= s.sets[None]).all(-1) & (s.sets[:, None] != s.sets[None]).any(-1)
            assert (s.inside == plain).all()
            distance = rng.integers(0, 50, size=(n, len(s.cells)))
            taken = rng.random(len(s.cells)) < 0.3
            options = rng.permutation(len(s.sets))[: max(1, len(s.sets) // 2)]
            free, reach = nearest_free(s, taken, distance, options, 10**9)
            realises = (s.set_of[:, None] == options[None]) & ~taken[:, None]
            assert (free == realises.sum(0)).all()
            assert (reach == np.where(realises[None], distance[:, :, None], 10**9).min(1)).all()


def test_sampled_plans_fly_the_one_that_k_covers_most():
    """With plan_samples the policy flies, on every layout, a plan that k-covers at least as many targets
    with the UAVs on their cells as the greedy plan, and more on some layouts; play stays deterministic."""
    torch.manual_seed(0)
    net = CandidateQNetwork(32)
    sc = KCOV.replace(n_uavs=12, k=3, n_targets=15, width=32, height=32, max_steps=50, layout="random")
    layouts = heldout.heldout_layouts(sc, 12, 0)
    radius_sq = engine.radius_sq_cells(sc.radius)

    def k_covered(goals):
        watched = engine.coverage(goals, np.ones(goals.shape[:2], bool), layouts, radius_sq)
        return (watched.sum(1) >= sc.k).sum(-1)

    greedy = k_covered(AssignmentPolicy(net, sc).goals(layouts))
    sampled = AssignmentPolicy(net, sc, samples=8, temperature=0.05)
    best = k_covered(sampled.goals(layouts))
    assert (best >= greedy).all() and (best > greedy).any()
    assert (k_covered(AssignmentPolicy(net, sc, samples=8, temperature=0.05).goals(layouts)) == best).all()


def test_plan_settings_are_checked_by_name():
    assign = ["train.learner=assign", "train.teacher=none"]
    for key, value in (("plan_samples", 0), ("plan_temperature", 0), ("plan_credit", -1)):
        with pytest.raises(ConfigError, match=rf"agent\.{key}"):
            config.build(preset="paper-kcov", overrides=[*assign, f"agent.{key}={value}"])
    for key, value in (("plan_samples", 4), ("plan_temperature", 0.1), ("plan_credit", 1.0), ("plan_search", "true")):
        with pytest.raises(ConfigError, match=rf"agent\.{key}.*assign learner"):  # a setting that would do nothing
            config.build(preset="paper-kcov", overrides=[f"agent.{key}={value}"])
    with pytest.raises(ConfigError, match=r"train\.pilot"):
        config.build(preset="paper-kcov", overrides=["train.pilot=planned", "train.teacher=none"])
    config.build(preset="paper-kcov", overrides=["train.pilot=planned", "train.teacher=placement"])


def test_decisions_keep_their_own_rewards_and_the_last_the_return():
    from dqtcp.learn.decisions import DecisionReplay

    replay = DecisionReplay(8, 4)
    features = np.zeros((3, 4, FEATURES), np.float32)
    replay.add(features, np.array([0, 1, 2]), 5.0, own=np.array([0.5, 0.0, 0.25], np.float32))
    replay.add(features[:2], np.array([1, 1]), -1.0)
    assert replay.rewards[:5].tolist() == [0.5, 0.0, 5.25, 0.0, -1.0]
    assert replay.last[:5].tolist() == [False, False, True, False, True]

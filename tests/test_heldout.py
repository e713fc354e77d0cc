"""Held-out layouts: disjoint from training by construction, reproducible, and scored per layout."""

import json

import numpy as np
import pytest

from dqtcp.cli import main
from dqtcp.errors import ConfigError, DqtcpError
from dqtcp.judge import heldout
from dqtcp.world import engine
from dqtcp.world.layouts import draw_targets, is_heldout
from dqtcp.world.scenario import Scenario

RANDOM = Scenario(width=8, height=8, n_targets=3, radius=2.0, max_steps=12, layout="random", holdout=0.1)


def keys(layouts: np.ndarray) -> set[frozenset]:
    return {frozenset(map(tuple, layout.tolist())) for layout in layouts}


def test_training_and_heldout_layouts_never_meet():
    world = engine.World(RANDOM, batch=64, seed=0)
    seen = keys(world.target_pos)
    for _ in range(60):
        world.reset()
        seen |= keys(world.target_pos)
    held = keys(heldout.heldout_layouts(RANDOM, 3000, seed=1))
    assert len(seen) > 3000 and len(held) > 2000
    assert not seen & held
    # The split is a property of the cells, whatever their order.
    layout = heldout.heldout_layouts(RANDOM, 1, seed=2)
    assert is_heldout(layout, RANDOM).all() and is_heldout(layout[:, ::-1], RANDOM).all()
    share = is_heldout(draw_targets(RANDOM, np.random.default_rng(3), 20000), RANDOM).mean()
    assert share == pytest.approx(0.1, abs=0.01)


def test_heldout_layouts_are_the_same_for_a_seed_and_differ_across_seeds():
    a, b = (heldout.heldout_layouts(RANDOM, 50, seed=5) for _ in range(2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, heldout.heldout_layouts(RANDOM, 50, seed=6))


def test_no_heldout_layouts_without_a_reserved_share():
    with pytest.raises(DqtcpError, match="holdout = 0"):
        heldout.heldout_layouts(RANDOM.replace(holdout=0.0), 3, seed=0)


def test_layouts_file_is_checked_target_by_target(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("layouts = [[[0, 0], [7, 7], [1, 6]], [[2, 2], [3, 3], [5, 1]]]\n")
    np.testing.assert_array_equal(heldout.read_layouts(path, RANDOM)[1], [[2, 2], [3, 3], [5, 1]])
    path.write_text("layouts = [[[0, 0], [7, 7]]]\n")
    with pytest.raises(ConfigError, match="has 2 targets; the run's network was trained for 3"):
        heldout.read_layouts(path, RANDOM)
    path.write_text("layouts = [[[0, 0], [9, 7], [1, 1]]]\n")
    with pytest.raises(ConfigError, match=r"target \[9, 7\] lies outside the grid"):
        heldout.read_layouts(path, RANDOM)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ConfigError, match="expected a list of layouts"):
        heldout.read_layouts(tmp_path / "bad.json", RANDOM)


def test_scores_summary_counts_layouts_at_the_optimum():
    summary = heldout.summarize(np.array([1.0, 0.995, 0.5, 0.9]))
    assert summary["at_least_0.99"] == 0.5 and summary["median"] == pytest.approx(0.9475)
    assert summary["mean"] == pytest.approx(0.84875) and summary["layouts"] == 4


def test_evaluate_heldout_writes_a_histogram_and_per_layout_scores(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["--set", "layout='random'", "--set", "width=8", "--set", "height=8", "--set", "base=[4, 4]"]
    args += ["--set", "n_targets=3", "--set", "max_steps=12"]
    assert main(["train", *args, "--episodes", "16", "--out", str(run), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--layouts", "heldout", "--count", "40", "--layout-seed", "3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["score"] == "optimality" and report["layouts"] == 40
    assert report["p5"] <= report["median"] <= 1.0 and 0 <= report["at_least_0.99"] <= 1
    rows = (run / "heldout.csv").read_text().splitlines()
    assert len(rows) == 41 and (run / "heldout.png").stat().st_size > 0
    assert main(["evaluate", str(run), "--layouts", "heldout", "--count", "40", "--layout-seed", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == report


def test_grid_observation_shows_what_the_vector_shows():
    from dqtcp.world.observation import decode, obs_bounds, observe

    vector = RANDOM.replace(n_uavs=2, k=2)
    grid = vector.replace(observation="grid")
    a, b = engine.World(vector, batch=5, seed=4), engine.World(grid, batch=5, seed=4)
    rng = np.random.default_rng(0)
    for _ in range(6):
        actions = rng.integers(0, engine.N_ACTIONS, size=(5, 2))
        a.step(actions)
        b.step(actions)
        ov, og = observe(a), observe(b)
        low, high = obs_bounds(grid)
        assert og.shape == (5, 2, *low.shape) and ((og >= low) & (og <= high)).all()
        own_v, targets_v, left_v = decode(ov, vector)
        own_g, targets_g, left_g = decode(og, grid)
        np.testing.assert_array_equal(own_v, own_g)
        np.testing.assert_allclose(left_v, left_g)
        assert [keys(t[None]) for t in targets_v] == [keys(t[None]) for t in targets_g]
        covered = og[:, 0, 3][og[:, 0, 2] == 1].sum()
        assert covered == pytest.approx(b.degree.sum() / 2)


def test_a_world_too_small_to_hold_layouts_out_says_so():
    # Three free cells and three targets: one layout, which is either held out or not.
    tiny = Scenario(width=2, height=2, n_targets=3, layout="random", holdout=0.5, max_steps=3)
    only = draw_targets(tiny, np.random.default_rng(0), 1)
    if is_heldout(only, tiny).all():
        make = lambda: engine.World(tiny, batch=4, seed=0)  # noqa: E731
    else:
        make = lambda: heldout.heldout_layouts(tiny, 5, seed=0)  # noqa: E731
    with pytest.raises(DqtcpError, match="too few distinct target layouts"):
        make()


@pytest.mark.slow
def test_a_policy_trained_on_random_layouts_beats_the_baselines_on_heldout_layouts():
    import dataclasses

    from dqtcp import config
    from dqtcp.learn.train import train
    from dqtcp.policies.baselines import RandomPolicy, ScanInPlacePolicy

    overrides = [
        "train.episodes=3000",
        "train.num_envs=16",
        "train.updates_per_step=2",
        "train.eval_every=0",
        "agent.epsilon_decay_episodes=1500",
        "agent.epsilon_end=0.05",
        "train.learning_starts=500",
    ]
    cfg = dataclasses.replace(config.build(overrides=overrides), scenario=RANDOM)
    result = train(cfg, progress=False)
    layouts = heldout.heldout_layouts(RANDOM, 300, seed=11)

    def mean(policy) -> float:
        return heldout.summarize(heldout.scores(heldout.run(RANDOM, policy, layouts))[1])["mean"]

    learned, in_place, random = mean(result.learner.policy()), mean(ScanInPlacePolicy()), mean(RandomPolicy(0))
    assert learned >= 0.8 and learned >= in_place + 0.2 and learned >= random + 0.4, (learned, in_place, random)

import numpy as np
import pytest
from benchmarks.reference import ReferenceWorld

from dqtcp.world.engine import World
from dqtcp.world.scenario import Scenario


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(("n", "k", "sensing"), [(1, 1, "scan"), (4, 2, "scan"), (6, 3, "always"), (24, 3, "scan")])
def test_a_second_reading_of_the_rules_agrees_with_the_engine(seed, n, k, sensing):
    sc = Scenario(
        width=7, height=6, n_uavs=n, k=k, n_targets=5, radius=2.3, max_steps=40, layout="random", sensing=sensing
    )
    world = World(sc, batch=1, seed=seed)
    ref = ReferenceWorld(sc, [tuple(c) for c in world.target_pos[0].tolist()])
    rng = np.random.default_rng(seed)
    for _ in range(sc.max_steps):
        actions = rng.integers(0, 6, size=(1, n))
        res = world.step(actions)
        reward, degree, blocked, done = ref.step(actions[0].tolist())
        assert [tuple(c) for c in world.uav_pos[0].tolist()] == ref.uavs
        assert res.reward[0] == reward and res.degree[0].tolist() == degree
        assert res.blocked[0].tolist() == blocked and bool(res.done[0]) == done


def test_throughput_benchmark_runs_on_a_tiny_budget(tmp_path, monkeypatch):
    import sys

    from benchmarks import engine_throughput

    monkeypatch.setattr(sys, "argv", ["engine_throughput", "--seconds", "0.005", "--out", str(tmp_path)])
    engine_throughput.main()
    table = (tmp_path / "engine.md").read_text()
    assert "engine step + observations, n = 4" in table and (tmp_path / "engine.png").stat().st_size > 0


def test_scaling_benchmark_runs_on_a_tiny_budget(tmp_path, monkeypatch):
    import sys

    from benchmarks import scaling

    monkeypatch.setattr(sys, "argv", ["scaling", "--seconds", "0.001", "--out", str(tmp_path)])
    scaling.main()
    table = (tmp_path / "scaling.md").read_text()
    assert "growth order" in table and "placement oracle" in table.lower()


def test_team_sizes_groups_run_folders_into_recipes_by_their_seed_suffix():
    from pathlib import Path

    from benchmarks.team_sizes import recipe_of

    assert recipe_of(Path("runs/ts/random-kcov-assign-3")) == "random-kcov-assign"
    assert recipe_of(Path("runs/ts/random-tasks-assign-12")) == "random-tasks-assign"
    assert recipe_of(Path("runs/my-run")) == "my-run"  # no seed suffix: a recipe of its own


def test_energy_benchmark_keeps_the_runs_a_call_did_not_measure_and_replaces_those_it_did(tmp_path, monkeypatch):
    import json

    from benchmarks import energy

    def run(name, is_energy, seed, minutes):
        return {"name": name, "energy": is_energy, "seed": seed, "folder": f"f{seed}", "minutes": minutes}

    def row(name, policy, seed, value):
        return {"preset": name, "policy": policy, "seed": seed, **dict.fromkeys(energy.KEYS, value)}

    monkeypatch.setattr(energy, "SAVED", tmp_path / "energy.json")
    blind, seen = energy.PLAYED[False]
    first = [run("energy-kcov", False, 0, 40.0), run("energy-kcov", True, 0, 41.0)]
    energy._with_saved(
        first,
        [
            row("energy-kcov", blind, 0, 0.9),
            row("energy-kcov", seen, 0, 0.5),
            row("energy-kcov", "energy learner", 0, 0.7),
        ],
    )
    again = [run("energy-kcov", False, 0, 45.0), run("energy-kcov", False, 1, 44.0)]
    runs, rows = energy._with_saved(
        again,
        [
            row("energy-kcov", blind, 0, 0.8),
            row("energy-kcov", seen, 0, 0.4),
            row("energy-kcov", blind, 1, 0.95),
            row("energy-kcov", seen, 1, 0.6),
        ],
    )
    assert [(r["energy"], r["seed"], r["minutes"]) for r in runs] == [
        (True, 0, 41.0),
        (False, 0, 45.0),
        (False, 1, 44.0),
    ]
    measured = {(r["policy"], r["seed"]): r["mean_k_coverage"] for r in rows}
    assert measured == {("energy learner", 0): 0.7, (blind, 0): 0.8, (seen, 0): 0.4, (blind, 1): 0.95, (seen, 1): 0.6}
    assert json.loads((tmp_path / "energy.json").read_text()) == {"runs": runs, "rows": rows, "assigned": []}
    assign = [row("energy-kcov", "assign learner (swarm-kcov), zero-shot", 3, 0.85)]
    _, with_assign = energy._with_saved([], [], assign)
    _, kept = energy._with_saved([], [])  # a call without --assign keeps the assign rows measured before
    assert assign[0] in with_assign and assign[0] in kept and len(kept) == len(rows) + 1


@pytest.mark.parametrize("layout", ["random", "fixed"])
def test_the_plain_reference_env_observes_and_rewards_as_the_engines_env(layout):
    """The throughput benchmark's bar for one env at a time computes what dqtcp's env computes."""
    import gymnasium as gym
    from benchmarks.reference import ReferenceEnv

    import dqtcp

    sc = dqtcp.preset("paper-single").replace(layout=layout)
    ours, plain = gym.make(dqtcp.ENV_ID, scenario=sc), ReferenceEnv(sc)
    rng = np.random.default_rng(3)
    for episode in range(3):
        obs, info = ours.reset(seed=episode)
        plain.reset(seed=episode)
        plain.world.targets = [tuple(c) for c in info["target_positions"].tolist()]  # the same layout
        expected = plain._obs()
        for _ in range(sc.max_steps):
            np.testing.assert_array_equal(obs, expected)
            action = int(rng.integers(6))
            obs, reward, terminated, truncated, info = ours.step(action)
            expected, plain_reward, plain_done, _, plain_info = plain.step(action)
            assert (reward, terminated, truncated) == (plain_reward, plain_done, False)
            np.testing.assert_array_equal(info["coverage_degree"], plain_info["coverage_degree"])
            np.testing.assert_array_equal(info["uav_positions"], plain_info["uav_positions"])
        assert terminated
        for key, value in plain_info["metrics"].items():
            assert info["metrics"][key] == pytest.approx(value)


def test_swarm_engine_times_parts_exclusively_and_measures_a_rung():
    from benchmarks import swarm_engine

    now = [0.0]

    class Work:
        def outer(self):
            now[0] += 1.0
            self.inner()
            now[0] += 2.0

        def inner(self):
            now[0] += 4.0

    parts = swarm_engine.Parts(clock=lambda: now[0])
    parts.wrap(Work, "outer", "outer")
    parts.wrap(Work, "inner", "inner")
    Work().outer()
    Work().inner()
    assert parts.seconds == {"outer": 3.0, "inner": 8.0}  # the inner call's time counted once, for inner
    row = swarm_engine.engine_case(8, 4, 8, 0.01)
    assert row["rate"] > 0 and 0 < row["step_share"] < 1 and row["obs_size"] == 2 + 2 * 7 + 4 * 8 + 1


@pytest.mark.slow
def test_swarm_engine_trains_a_rung_in_a_child_and_shares_add_up():
    from benchmarks import swarm_engine

    row = swarm_engine.run("training", 4, 256)
    assert row["episodes"] == 256 and row["decisions"] > 0
    shares = [row[f"share {p}"] for p in swarm_engine.PARTS]
    assert all(s > 0 for s in shares) and sum(shares) <= 1

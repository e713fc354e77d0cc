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
    assert json.loads((tmp_path / "energy.json").read_text()) == {"runs": runs, "rows": rows}

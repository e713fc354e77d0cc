import csv
import dataclasses

import pytest
import torch

from dqtcp import config
from dqtcp.experiments.training import train
from dqtcp.judge.evaluate import run_episodes
from dqtcp.policies.baselines import RandomPolicy, ScanInPlacePolicy

QUICK = ["train.episodes=240", "agent.epsilon_decay_episodes=120", "train.learning_starts=300", "train.eval_every=16"]


def quick(scenario, *overrides):
    return dataclasses.replace(config.build(overrides=[*QUICK, *overrides]), scenario=scenario)


def test_agent_learns_the_optimum_of_a_small_world(small):
    result = train(quick(small, "train.seed=0"), progress=False)
    random = run_episodes(small, RandomPolicy(0), 50).summary()["optimality"]
    in_place = run_episodes(small, ScanInPlacePolicy(), 1).summary()["optimality"]
    assert random < 0.5 and in_place < 0.9
    # The greedy policy ends at the oracle's optimum (240 on this layout), not at a nearer trap.
    assert result.final["optimality"] >= 0.99
    assert result.final["return"] == result.final["optimum"] == 240


def test_the_loop_alone_learns_the_same_and_only_the_judge_adds_the_optimum(small):
    from dqtcp.learn import train as loop

    cfg = quick(small, "train.seed=2", "train.episodes=64")
    plain, judged = loop.train(cfg, progress=False), train(cfg, progress=False)
    assert "optimality" not in plain.final and "k_coverage_ratio" not in plain.final
    assert judged.final["optimum"] == 240 and 0 <= judged.final["optimality"] <= 1
    for key in ("return", "k_coverage", "episodes"):  # the same run: the judge only reads what was played
        assert plain.final[key] == judged.final[key]
    assert [e["return"] for e in plain.evaluations] == [e["return"] for e in judged.evaluations]


def test_same_seed_same_run_bit_for_bit(small, tmp_path):
    runs = []
    for name in ("a", "b"):
        cfg = quick(small, "train.seed=3", "train.episodes=64")
        result = train(cfg, out=tmp_path / name, progress=False)
        runs.append((result, (tmp_path / name / "metrics.csv").read_text()))
    (ra, ma), (rb, mb) = runs
    assert ma == mb and ra.evaluations[-1]["return"] == rb.evaluations[-1]["return"]
    for pa, pb in zip(ra.learner.agents[0].online.parameters(), rb.learner.agents[0].online.parameters()):
        assert torch.equal(pa, pb)
    other = train(quick(small, "train.seed=4", "train.episodes=64"), progress=False)
    assert any(
        not torch.equal(pa, pb)
        for pa, pb in zip(ra.learner.agents[0].online.parameters(), other.learner.agents[0].online.parameters())
    )


def test_run_folder_holds_what_later_tools_read(small, tmp_path):
    train(quick(small, "train.episodes=32"), out=tmp_path / "run", progress=False)
    names = {p.name for p in (tmp_path / "run").iterdir()}
    assert {
        "config.toml",
        "metrics.csv",
        "eval.csv",
        "checkpoint.pt",
        "summary.json",
        "reward.png",
        "kcoverage.png",
    } <= names
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("episode,return,k_coverage,mean_k_coverage") and len(rows) == 33
    assert config.load(tmp_path / "run" / "config.toml").scenario == small


def test_a_run_records_where_it_came_from(small, tmp_path):
    import json

    from dqtcp.version import __version__

    train(quick(small, "train.episodes=8", "train.seed=11"), out=tmp_path / "run", progress=False)
    record = json.loads((tmp_path / "run" / "provenance.json").read_text())
    assert record["dqtcp"] == __version__ and record["seed"] == 11
    assert record["torch"] == torch.__version__ and record["python"].count(".") == 2
    assert isinstance(record["command"], list)


def test_the_logs_carry_every_metric_of_the_vocabulary(small, tmp_path):
    from dqtcp.world import metrics

    train(quick(small, "train.episodes=32"), out=tmp_path / "run", progress=False)
    with (tmp_path / "run" / "metrics.csv").open(newline="") as fh:
        episode_columns = next(csv.reader(fh))
    with (tmp_path / "run" / "eval.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        evaluation = list(reader)
    assert set(metrics.EPISODE) <= set(episode_columns)
    assert set(metrics.EVALUATION) <= set(reader.fieldnames or ())
    last = evaluation[-1]  # steps and coverage_per_energy once never reached eval.csv
    assert float(last["steps"]) == small.max_steps and float(last["energy"]) > 0
    per_energy = float(last["mean_k_coverage"]) * float(last["steps"]) / float(last["energy"])
    assert float(last["coverage_per_energy"]) == pytest.approx(per_energy, rel=1e-4)


def test_several_uavs_train_as_independent_learners():
    sc = config.build(preset="paper-kcov").scenario.replace(
        width=8, height=8, base=(4, 4), targets=[[1, 1], [6, 6], [2, 6]], radius=2.0, max_steps=10
    )
    result = train(quick(sc, "train.episodes=16"), progress=False)
    assert len(result.learner.agents) == 4 and result.episodes == 16
    assert all(a.online is not result.learner.agents[0].online for a in result.learner.agents[1:])
    assert "optimality" not in result.final  # no single-UAV oracle applies


@pytest.mark.slow
def test_paper_single_finds_the_three_target_cell():
    cfg = config.build(preset="paper-single", overrides=["train.seed=0", "train.eval_every=20"])
    result = train(cfg, progress=False)
    first = result.first_reaching("optimality", 0.99)
    assert first is not None and first["episode"] <= 600
    assert result.final["optimality"] >= 0.99


def test_keep_best_returns_the_best_evaluated_policy(small, tmp_path):
    result = train(quick(small, "train.episodes=96", "train.keep_best=true"), out=tmp_path / "run", progress=False)
    during = result.evaluations[:-1]
    assert result.final["return"] == max(e["return"] for e in during)
    assert result.final["kept_from"] in [e["episode"] for e in during]
    assert "kept_from" in (tmp_path / "run" / "eval.csv").read_text().splitlines()[0]


def test_keep_best_under_the_k_coverage_objective_keeps_the_most_k_coverage(tmp_path):
    cfg = config.build(
        preset="paper-kcov",
        overrides=[
            *QUICK,
            "train.episodes=128",
            "train.num_envs=16",
            "train.eval_episodes=4",
            "train.keep_best=true",
            "layout=random",
            "objective=k_coverage",
        ],
    )
    result = train(cfg, out=tmp_path / "run", progress=False)
    during = result.evaluations[:-1]
    best = max((e["k_coverage"], e["return"]) for e in during)
    assert (result.final["k_coverage"], result.final["return"]) == best
    assert result.final["kept_from"] in [e["episode"] for e in during if (e["k_coverage"], e["return"]) == best]


def test_a_wall_clock_budget_ends_training_with_a_last_evaluation(small, tmp_path):
    cfg = quick(small, "train.episodes=10000000", "train.minutes=0.002", "train.eval_every=0")
    result = train(cfg, out=tmp_path / "run", progress=False)
    assert 0 < result.episodes < 10_000_000
    assert [e["episode"] for e in result.evaluations] == [result.episodes]
    assert (tmp_path / "run" / "summary.json").exists()


@pytest.mark.parametrize("preset", ["paper-single", "paper-kcov"])
def test_the_fast_paths_change_no_number_of_a_run(preset, monkeypatch):
    """Speed-ups keep the numbers: the same seed trained with every fast path of the engine (tables for a
    world of one, slices for large batches, sort-based blocking) and with none gives the same evaluations
    and weights, bit for bit (equal weights: the same transitions were learned from). The fused Adam step
    is torch's fused Adam bit for bit (tests/test_optimizer.py); the fallback for a torch without its
    kernels rounds differently (2e-6 here), so it is no fast path to toggle."""
    from dqtcp.world import kernels, table

    cfg = config.build(
        preset=preset,
        overrides=["train.episodes=48", "train.eval_every=16", "train.learning_starts=200", "train.teacher=none"],
    )
    assert table.tabulates(cfg.scenario) == (preset == "paper-single")  # its greedy evaluations read tables
    runs = []
    for fast in (True, False):
        monkeypatch.setattr(table, "TABLE_ENTRIES", table.TABLE_ENTRIES if fast else 0)
        monkeypatch.setattr(kernels, "SLICES_FROM", 1 if fast else 1 << 62)
        monkeypatch.setattr(kernels, "PAIRWISE_UP_TO", 0 if fast else 16)
        runs.append(train(cfg, progress=False))
    quick_run, plain_run = runs

    def played(run):
        return [{k: v for k, v in e.items() if k != "wall_time"} for e in run.evaluations]

    assert quick_run.episodes == plain_run.episodes and played(quick_run) == played(plain_run)
    quick_state, plain_state = quick_run.learner.state_dict(), plain_run.learner.state_dict()
    flat = list(_tensors(quick_state))
    assert flat and flat == list(_tensors(plain_state))


def _tensors(state, prefix=""):
    """Every tensor of a nested state dict as (path, bytes), in order."""
    if isinstance(state, torch.Tensor):
        yield prefix, state.numpy().tobytes()
    elif isinstance(state, dict):
        for key, value in state.items():
            yield from _tensors(value, f"{prefix}/{key}")
    elif isinstance(state, list | tuple):
        for i, value in enumerate(state):
            yield from _tensors(value, f"{prefix}/{i}")

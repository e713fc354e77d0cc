"""dqtcp evaluate across scenarios: a run's weights on another team, grid or k, and baselines by name."""

from __future__ import annotations

import json

import pytest

from dqtcp.cli import main

BIGGER = ["--set", "n_uavs=6", "--set", "k=3", "--set", "n_targets=8", "--set", "width=24", "--set", "height=24"]


@pytest.fixture(scope="module")
def assign_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "assign"
    argv = [
        "train",
        "--preset",
        "paper-kcov",
        "--learner",
        "assign",
        "--set",
        "layout=random",
        "--set",
        "train.teacher=none",
    ]
    argv += ["--set", "train.learning_starts=64", "--set", "train.eval_every=0", "--episodes", "64", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def independent_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "independent"
    assert main(["train", "--preset", "paper-kcov", "--episodes", "16", "--quiet", "--out", str(out)]) == 0
    return out


def evaluate_json(capsys, *argv: str) -> dict:
    capsys.readouterr()
    assert main(["evaluate", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_a_run_plays_another_team_size_zero_shot(assign_run, capsys, tmp_path):
    played = [str(assign_run), "--layouts", "heldout", "--count", "6", *BIGGER, "--out", str(tmp_path)]
    report = evaluate_json(capsys, *played)
    assert report["scenario"] == {"n_uavs": 6, "k": 3, "n_targets": 8, "width": 24, "height": 24, "max_steps": 30}
    assert report["layouts"] == 6
    for key in ("k_coverage_ratio", "return"):
        assert set(report[key]) == {"mean", "ci95"}
    assert 0 < report["k_coverage_ratio"]["mean"] <= 1  # an untrained plan still k-covers something
    again = evaluate_json(capsys, *played, "--pilot", "planned")
    assert again["scenario"] == report["scenario"]
    assert again["k_coverage_ratio"]["mean"] >= report["k_coverage_ratio"]["mean"]  # nothing blocked on the way
    searched = evaluate_json(capsys, *played, "--pilot", "planned", "--plan-search")
    assert searched["k_coverage_ratio"]["mean"] >= again["k_coverage_ratio"]["mean"]  # the search only adds
    assert searched["k_coverage_ratio"]["mean"] > 0.9


def test_a_run_plays_a_preset_with_batteries_and_its_pilot_recharges(assign_run, capsys):
    report = evaluate_json(capsys, str(assign_run), "--preset", "energy-kcov", "--episodes", "1", "--plan-search")
    assert report["scenario"]["max_steps"] == 120  # the preset's, not the run's 30
    assert report["uavs_lost"] == 0 and report["energy"] > 0
    assert report["mean_k_coverage"] > 0.5  # every UAV flies home once in 120 steps and comes back


def test_baselines_are_scored_by_name_on_any_scenario(capsys, tmp_path):
    base = ["--preset", "paper-kcov", "--set", "objective=k_coverage", "--layouts", "heldout", "--count", "8"]
    scores = {
        policy: evaluate_json(capsys, "--policy", policy, *base, *BIGGER, "--out", str(tmp_path))
        for policy in ("placement", "scan", "random")
    }
    assert scores["placement"]["run"] == "policy:placement"
    assert scores["placement"]["k_coverage_ratio"]["mean"] > 0.9
    assert scores["placement"]["k_coverage_ratio"]["mean"] > scores["scan"]["k_coverage_ratio"]["mean"]
    assert scores["scan"]["return"]["mean"] > scores["random"]["return"]["mean"]
    planned = evaluate_json(
        capsys, "--policy", "placement", "--pilot", "planned", *base, *BIGGER, "--out", str(tmp_path)
    )
    assert planned["k_coverage_ratio"]["mean"] == 1.0
    fixed = evaluate_json(capsys, "--policy", "placement", "--preset", "paper-kcov", "--episodes", "1")
    assert fixed["k_coverage"] == 1.0 and fixed["scenario"]["n_uavs"] == 4


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--set", "n_uavs=6"], "cannot play this scenario"),
        (["--set", "agent.lr=0.1"], "changes the scenario only"),
        (["--pilot", "planned"], "is for the assign learner's plans"),
        (["--plan-search"], "is for the assign learner's plans"),
        (["--policy", "scan"], "brings its own policy"),
        (["--preset", "paper-single"], "cannot play this scenario"),
        (["--set", "k=9"], "config key 'k'"),
    ],
)
def test_what_a_run_cannot_play_is_refused_in_one_line(independent_run, capsys, extra, words):
    capsys.readouterr()
    assert main(["evaluate", str(independent_run), *extra]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("flag", [["--plan-search"], ["--plan-samples", "4"]])
def test_plan_settings_with_a_baseline_are_refused_by_name(capsys, flag):
    assert main(["evaluate", "--policy", "placement", "--preset", "paper-kcov", *flag]) == 2
    err = capsys.readouterr().err
    assert flag[0] in err and "assign run" in err and len(err.strip().splitlines()) == 1, err


def test_evaluate_needs_a_run_or_a_baseline(capsys):
    assert main(["evaluate"]) == 2
    assert "--policy" in capsys.readouterr().err


def test_a_swarm_too_large_for_memory_is_refused_before_it_is_played(capsys):
    huge = ["--set", "n_uavs=1000", "--set", "k=1", "--set", "width=2000", "--set", "height=2000"]
    huge += ["--set", "n_targets=1000", "--episodes", "100000", "--layouts", "random"]
    assert main(["evaluate", "--policy", "random", "--preset", "paper-kcov", *huge]) == 2
    err = capsys.readouterr().err
    assert "'--episodes'" in err and "GiB" in err and len(err.strip().splitlines()) == 1


def test_the_play_estimate_grows_with_the_team_and_refuses_by_name():
    from dqtcp.errors import ConfigError
    from dqtcp.learn.memory import check_play_memory, play_memory
    from dqtcp.world.scenario import Scenario

    small, large = Scenario(n_uavs=4, k=2), Scenario(n_uavs=64, k=3, n_targets=120, width=64, height=64)
    assert play_memory(large, 50) > 100 * play_memory(small, 50)
    check_play_memory(large, 50, available=2**34)
    with pytest.raises(ConfigError, match="--episodes"):
        check_play_memory(large, 50, available=play_memory(large, 50))

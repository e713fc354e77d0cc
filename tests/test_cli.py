import json

import pytest

from dqtcp.cli import main

SMALL = [
    "--set",
    "width=9",
    "--set",
    "height=9",
    "--set",
    "base=[4, 4]",
    "--set",
    "targets=[[7, 7], [8, 5], [1, 1]]",
    "--set",
    "radius=2.0",
    "--set",
    "max_steps=16",
]


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    assert main(["train", *SMALL, "--episodes", "24", "--quiet", "--out", str(out)]) == 0
    return out


def test_train_no_plots_saves_the_run_and_leaves_the_figures_to_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", *SMALL, "--episodes", "16", "--quiet", "--no-plots", "--out", str(out)]) == 0
    assert f"dqtcp plot {out}" in capsys.readouterr().out
    assert (out / "checkpoint.pt").is_file() and (out / "summary.json").is_file()
    assert not list(out.glob("*.png"))
    assert main(["plot", str(out)]) == 0
    assert {"reward.png", "kcoverage.png", "heatmap.png"} <= {p.name for p in out.glob("*.png")}


def test_train_then_evaluate_json(run_dir, capsys):
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--json", "--episodes", "3"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["optimum"] == 240 and report["episodes"] == 3
    assert 0 <= report["k_coverage"] <= 1 and "optimality" in report and "blocked_moves" in report
    assert main(["evaluate", str(run_dir), "--layouts", "random", "--episodes", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["layouts"] == "random" and report["episodes"] == 5


def test_existing_run_folder_is_not_overwritten_without_force(run_dir, capsys):
    before = (run_dir / "metrics.csv").read_bytes()
    assert main(["train", *SMALL, "--episodes", "8", "--quiet", "--out", str(run_dir)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (run_dir / "metrics.csv").read_bytes() == before


def test_oracle_json(capsys):
    assert main(["oracle", "--preset", "paper-single", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["single"]["value"] == 660 and report["single"]["cells"][-1] == [12, 6]
    assert report["placement"]["cells"] == [[12, 6]] and report["placement"]["step_reward"] == 40
    assert main(["oracle", "--preset", "paper-kcov", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["k_coverage_max"] == 1.0 and report["placement"]["step_reward"] == 100 and "single" not in report


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["train", "--set", "raduis=3", "--quiet"], "raduis"),
        (["train", "--set", "radius=0", "--quiet"], "radius"),
        (["train", "--preset", "nope", "--quiet"], "unknown preset"),
        (["oracle", "--set", "k=2"], "k"),
        (["evaluate", "no/such/run"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_naming_the_problem(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and "Traceback" not in err


class _Evil:
    """A pickle that would run a command when loaded without ``weights_only``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("damage", ["truncate", "garbage", "foreign", "malicious"])
def test_damaged_checkpoint_is_refused_and_left_as_it_was(run_dir, damage, capsys):
    import torch

    ckpt = run_dir / "checkpoint.pt"
    data = ckpt.read_bytes()
    if damage == "truncate":
        ckpt.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        ckpt.write_bytes(b"\x00not a checkpoint" * 10)
    elif damage == "foreign":
        torch.save({"weights": torch.zeros(3)}, ckpt)
    else:
        torch.save({"format": "dqtcp-checkpoint", "agents": [_Evil(run_dir.parent / "pwned")]}, ckpt)
    before = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    assert main(["evaluate", str(run_dir)]) == 2
    assert "checkpoint" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == before
    assert not (run_dir.parent / "pwned").exists()


def test_presets_lists_both(capsys):
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    assert "paper-single" in out and "paper-kcov" in out


def test_evaluate_states_the_spread_of_its_means(run_dir, capsys):
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--json", "--episodes", "6", "--layouts", "random", "--seed", "4"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["seed"] == 4 and report["std"]["return"] >= 0 and report["ci95"]["return"] >= 0
    assert report["ci95"]["return"] == pytest.approx(2.5706 * report["std"]["return"] / 6**0.5, rel=1e-4)  # t(0.975, 5)
    assert main(["evaluate", str(run_dir), "--episodes", "6", "--layouts", "random"]) == 0
    assert "±" in capsys.readouterr().out
    assert main(["evaluate", str(run_dir), "--json", "--episodes", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["std"]["return"] is None  # strict JSON, no NaN


def test_oracle_plans_a_teams_whole_episode(capsys):
    small = ["--preset", "paper-kcov", "--set", "width=6", "--set", "height=6", "--set", "layout=fixed"]
    small += ["--set", "n_targets=2", "--set", "max_steps=5", "--set", "radius=1.5", "--set", "base=[0, 0]"]
    assert main(["oracle", *small, "--episode", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    best, most = report["episode"], report["episode_k_coverage"]
    assert best["optimal"] and best["value"] <= report["return_bound_reach"] <= report["return_bound"]
    assert best["value"] <= report["return_bound_paths"] + 1e-9 and report["return_bound_paths_converged"]
    assert len(best["actions"]) == 5 and len(best["actions"][0]) == 4
    assert most["value"] <= report["k_coverage_placement"]["k_covered"]
    assert main(["oracle", *small, "--episode"]) == 0
    text = capsys.readouterr().out
    assert "best episode return, travel included" in text and "uav_3:" in text
    assert "the way out included" in text and "along paths" in text


def test_evaluate_scores_a_team_against_its_episode_optimum(tmp_path, capsys):
    team = ["--preset", "paper-kcov", "--set", "width=7", "--set", "height=7", "--set", "base=[3, 3]"]
    team += ["--set", "n_uavs=3", "--set", "targets=[[0, 0], [6, 6], [0, 6]]", "--set", "n_targets=3"]
    team += ["--set", "radius=2.0", "--set", "max_steps=8", "--set", "train.learning_starts=50"]
    out = tmp_path / "team"
    assert main(["train", *team, "--episodes", "16", "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--episode-optimum", "--episodes", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["episode_proven"] == 1.0 and report["return"] <= report["episode_optimum"]
    assert 0.0 <= report["episode_optimality"] <= 1.0 and 0.0 <= report["k_coverage_over_reachable"] <= 1.0
    assert report["episodes_proven"] == 2  # every layout proven: the three scores agree
    assert report["episode_optimality_proven"] == report["episode_optimality"] == report["episode_optimality_bound"]
    assert main(["evaluate", str(out), "--episode-optimum", "--layouts", "heldout", "--episodes", "3", "--json"]) == 0
    held = json.loads(capsys.readouterr().out)
    assert held["proven"] == [True, True, True] and held["episodes_proven"] == 3
    header = (out / "heldout.csv").read_text().splitlines()[0]
    assert header.endswith("episode_optimum,episode_bound,k_coverage_reachable,episode_proven,targets")


def test_evaluate_refuses_a_team_oracle_for_one_uav_and_a_bad_time_limit(run_dir, capsys):
    assert main(["evaluate", str(run_dir), "--episode-optimum"]) == 2
    assert "--episode-optimum" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", str(run_dir), "--episode-optimum", "--time-limit", "nan"])
    assert "--time-limit" in capsys.readouterr().err


def test_evaluate_plays_a_run_symmetrically_when_asked_without_retraining(run_dir, capsys):
    from dqtcp.learn.symmetry import MirroredQ
    from dqtcp.learn.train import load_learner

    assert not isinstance(load_learner(run_dir)[1].policy().q_functions[0], MirroredQ)
    assert isinstance(load_learner(run_dir, symmetric_play=True)[1].policy().q_functions[0], MirroredQ)
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["symmetric_play"] is False
    assert main(["evaluate", str(run_dir), "--symmetric-play", "--episodes", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["symmetric_play"] is True and report["episodes"] == 2
    out = ["--out", str(run_dir.parent / "heldout")]
    (run_dir.parent / "heldout").mkdir()
    assert main(["evaluate", str(run_dir), "--symmetric-play", "--layouts", "heldout", "--count", "3", *out]) == 0
    assert "optimality of the greedy policy (symmetric play)" in capsys.readouterr().out

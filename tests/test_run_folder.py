"""A run folder has one writer, and --force deletes nothing but a dqtcp run folder."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from dqtcp import config
from dqtcp.cli import main
from dqtcp.errors import RunError
from dqtcp.experiments.training import resume, train
from dqtcp.rundir.lock import WriterLock, held_elsewhere
from test_cli import SMALL

TRAIN = ["train", *SMALL, "--episodes", "8", "--quiet", "--set", "train.eval_every=0"]


def snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    return out


def test_force_replaces_a_finished_run(run_dir, capsys):
    assert main([*TRAIN, "--seed", "3", "--out", str(run_dir), "--force"]) == 0
    assert config.load(run_dir / "config.toml").train.seed == 3


def test_force_deletes_nothing_that_is_not_a_run_folder(tmp_path, capsys):
    thesis = tmp_path / "thesis"
    (thesis / "data").mkdir(parents=True)
    (thesis / "thesis.tex").write_text("\\documentclass{article}")
    (thesis / "data" / "results.csv").write_text("1,2\n")
    before = snapshot(thesis)
    assert main([*TRAIN, "--out", str(thesis), "--force"]) != 0
    err = capsys.readouterr().err
    assert "not one" in err and "thesis.tex" in err and "nothing was deleted" in err and "Traceback" not in err
    assert snapshot(thesis) == before


def test_force_keeps_a_run_folder_holding_a_users_own_file(run_dir, capsys):
    (run_dir / "notes.md").write_text("what I saw")
    before = snapshot(run_dir)
    assert main([*TRAIN, "--out", str(run_dir), "--force"]) != 0
    assert "notes.md" in capsys.readouterr().err
    assert snapshot(run_dir) == before


def test_force_never_deletes_the_working_directory_or_a_parent(run_dir, monkeypatch, capsys):
    before = snapshot(run_dir)
    monkeypatch.chdir(run_dir)
    assert main([*TRAIN, "--out", ".", "--force"]) != 0
    assert "working directory" in capsys.readouterr().err
    (run_dir / "inner").mkdir()
    monkeypatch.chdir(run_dir / "inner")
    assert main([*TRAIN, "--out", "..", "--force"]) != 0
    (run_dir / "inner").rmdir()
    assert snapshot(run_dir) == before


def test_a_foreign_config_toml_is_not_a_run(tmp_path, capsys):
    other = tmp_path / "project"
    other.mkdir()
    (other / "config.toml").write_text("[tool.black]\nline-length = 88\n")
    assert main([*TRAIN, "--out", str(other), "--force"]) != 0
    assert "not a dqtcp config" in capsys.readouterr().err
    assert (other / "config.toml").is_file()


def unfinished_run(folder: Path) -> Path:
    """A run stopped mid-way with a checkpoint to resume from, as a killed one leaves it."""
    cfg = config.load(run_folder_config(folder))
    calls = []

    def crash(result: object) -> bool:
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("the machine went down")
        return False

    with pytest.raises(RuntimeError):
        train(cfg, out=folder.parent / "unfinished", progress=False, stop=crash)
    return folder.parent / "unfinished"


def run_folder_config(folder: Path) -> Path:
    text = (folder / "config.toml").read_text().replace("episodes = 8", "episodes = 64")
    text = text.replace("eval_every = 0", "eval_every = 8").replace("checkpoint_every = 100", "checkpoint_every = 8")
    (folder.parent / "unfinished.toml").write_text(text)
    return folder.parent / "unfinished.toml"


def test_a_second_writer_is_refused_and_changes_nothing(run_dir, capsys):
    unfinished = unfinished_run(run_dir)
    lock = WriterLock(run_dir).acquire()  # stands for a training that is still running
    other = WriterLock(unfinished).acquire()
    try:
        assert held_elsewhere(run_dir)
        before, before_unfinished = snapshot(run_dir), snapshot(unfinished)
        with pytest.raises(RunError, match=r"is being written by process \d+"):
            train(config.load(run_dir / "config.toml"), out=run_dir, progress=False)
        with pytest.raises(RunError, match="is being written"):
            resume(unfinished, progress=False)
        assert main([*TRAIN, "--out", str(run_dir), "--force"]) != 0
        assert "is being written" in capsys.readouterr().err
        assert snapshot(run_dir) == before and snapshot(unfinished) == before_unfinished
    finally:
        lock.release()
        other.release()
    assert not held_elsewhere(run_dir)
    assert resume(unfinished, progress=False).episodes == 64
    assert main([*TRAIN, "--out", str(run_dir), "--force"]) == 0  # free again once the writer is gone


def test_readers_refuse_a_checkpoint_of_another_run_or_with_nan_weights(run_dir, tmp_path, capsys):
    import shutil

    import torch

    other = tmp_path / "other"
    assert main([*TRAIN, "--seed", "9", "--set", "radius=3.0", "--out", str(other)]) == 0
    shutil.copy(other / "checkpoint.pt", run_dir / "checkpoint.pt")
    capsys.readouterr()
    for command in (
        ["evaluate", str(run_dir), "--episodes", "2"],
        ["render", str(run_dir), "--out", str(tmp_path / "x.gif")],
    ):
        assert main(command) == 2
        assert "another configuration" in capsys.readouterr().err
    payload = torch.load(other / "checkpoint.pt", weights_only=True)
    payload["config"] = (run_dir / "config.toml").read_text()
    weights = payload["state"]["agents"][0]["online"]
    next(iter(weights.values())).fill_(float("nan"))
    torch.save(payload, run_dir / "checkpoint.pt")
    assert main(["evaluate", str(run_dir), "--episodes", "2"]) == 2
    assert "NaN or infinite weights" in capsys.readouterr().err


def test_plot_averages_seeds_of_one_setting_only(run_dir, tmp_path, capsys):
    other = tmp_path / "other"
    assert main([*TRAIN, "--set", "radius=3.0", "--out", str(other)]) == 0
    capsys.readouterr()
    assert main(["plot", str(run_dir), str(other), "--out", str(tmp_path / "plots")]) == 2
    assert "differ in scenario.radius" in capsys.readouterr().err
    again = tmp_path / "again"
    assert main([*TRAIN, "--out", str(again)]) == 0
    capsys.readouterr()
    assert main(["plot", str(run_dir), str(again), "--out", str(tmp_path / "plots")]) == 0
    assert "share seeds" in capsys.readouterr().err


def test_resume_refuses_a_finished_run_whose_checkpoint_was_deleted(run_dir):
    (run_dir / "checkpoint.pt").unlink()
    before = snapshot(run_dir)
    with pytest.raises(RunError, match="has finished but its checkpoint is gone"):
        resume(run_dir, progress=False)
    assert snapshot(run_dir) == before


def test_force_replaces_a_run_that_later_commands_wrote_into(run_dir, capsys):
    assert main(["evaluate", str(run_dir), "--layouts", "heldout", "--count", "3"]) == 0
    assert main(["render", str(run_dir)]) == 0
    assert {"heldout.png", "heldout.csv", "episode.gif"} <= {p.name for p in run_dir.iterdir()}
    assert main([*TRAIN, "--out", str(run_dir), "--force"]) == 0


def test_readers_of_a_live_run_take_its_whole_rows_only(run_dir, tmp_path, capsys):
    """A live run appends to metrics.csv as it trains: plot then reads the rows written so far and
    ignores a row the writer is half-way through."""
    from dqtcp.rundir.runs import read_csv

    metrics = run_dir / "metrics.csv"
    rows = len(read_csv(metrics)["episode"])
    whole = metrics.read_text()
    metrics.write_text(whole + whole.splitlines()[-1][: len(whole.splitlines()[-1]) // 2])
    assert len(read_csv(metrics)["episode"]) == rows
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "plots")]) == 0


def test_the_plots_oracle_lines_are_the_runs_own_or_the_oracles_before_it_has_a_summary(run_dir, monkeypatch):
    """The oracle lines of a run's plots come from its summary (no second solve at the end of every
    run) and, while a fixed-layout run has none yet, from the oracle on request: the same values."""
    import json

    from dqtcp.judge import oracle
    from dqtcp.judge.plot_lines import solved_values
    from dqtcp.rundir.plots import recorded
    from dqtcp.rundir.runs import load_config

    final = json.loads((run_dir / "summary.json").read_text())["final"]
    scenario = load_config(run_dir).scenario
    assert final["optimum"] == oracle.optimal_return(scenario)
    with monkeypatch.context() as patch:
        for name in ("optimal_return", "best_placement"):
            patch.setattr(oracle, name, lambda *a, **k: pytest.fail("solved again"))
        assert recorded([run_dir], "optimum") == final["optimum"]
        assert recorded([run_dir], "k_coverage_max") == final["k_coverage_max"]
        assert not {"optimum", "k_max"} & set(solved_values(scenario, {"optimum", "k_coverage_max"}))
    (run_dir / "summary.json").unlink()
    assert recorded([run_dir], "optimum") is None
    solved = solved_values(scenario)
    assert solved["optimum"] == final["optimum"]
    assert solved["k_max"] == pytest.approx(final["k_coverage_max"])

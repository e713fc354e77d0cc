"""Nothing lost in odd folders: links, files from other runs, FIFOs, full disks, cut-short deletes, odd
terminals and odd arguments. Each case is refused with one line naming the file, and changes nothing."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import io
import json
import os
import shutil
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from conftest import SMALL
from dqtcp import config
from dqtcp.cli import main
from dqtcp.envs.pettingzoo_env import parallel_env
from dqtcp.envs.vector_env import TargetCoverageVectorEnv
from dqtcp.errors import DqtcpError
from dqtcp.learn.train import train
from dqtcp.rundir import checkpoints, runs
from dqtcp.world import engine
from test_resume import QUICK, assert_equal_state
from test_run_folder import TRAIN, snapshot


class Killed(BaseException):
    """Stands for a SIGKILL: nothing in dqtcp catches it, so the folder is left as a kill leaves it."""


@contextlib.contextmanager
def killed_at_step(count: int) -> Iterator[None]:
    step = engine.World.step
    calls = [0]

    def killing(self, actions):
        calls[0] += 1
        if calls[0] == count:
            raise Killed
        return step(self, actions)

    engine.World.step = killing  # type: ignore[method-assign]
    try:
        yield
    finally:
        engine.World.step = step  # type: ignore[method-assign]


def small_config(seed: int) -> config.RunConfig:
    return dataclasses.replace(config.build(overrides=[*QUICK, f"train.seed={seed}"]), scenario=SMALL)


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> dict[int, Path]:
    """Two runs of one config with seeds 0 and 1, each stopped mid-run after some checkpoints."""
    root = tmp_path_factory.mktemp("odd")
    folders = {}
    for seed in (0, 1):
        folders[seed] = root / f"seed{seed}"
        with killed_at_step(150), pytest.raises(Killed):
            train(small_config(seed), out=folders[seed], progress=False)
        assert checkpoints.load(folders[seed] / checkpoints.NAME)["training"] is not None
    return folders


def copy(folder: Path, to: Path) -> Path:
    return Path(shutil.copytree(folder, to, symlinks=True))


def resume_fails(run: Path, capsys, *words: str) -> str:
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dqtcp: error:") and err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    return err


@contextlib.contextmanager
def deadline(seconds: int = 60) -> Iterator[None]:
    """Fail instead of hanging the test run (a FIFO read blocks forever)."""

    def expire(signum, frame):
        raise AssertionError(f"no answer within {seconds} s: it hangs")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# --- Links inside a run folder --------------------------------------------------------------------------


def test_resume_refuses_a_replay_folder_linked_to_a_users_folder_and_deletes_nothing_there(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    elsewhere = tmp_path / "bigdisk"
    shutil.move(run / "replay", elsewhere)
    (elsewhere / "thesis.tex").write_text("\\documentclass{article}")
    (run / "replay").symlink_to(elsewhere, target_is_directory=True)
    before, theirs = snapshot(run), snapshot(elsewhere)
    resume_fails(run, capsys, "replay", "link")
    assert snapshot(run) == before and snapshot(elsewhere) == theirs


def test_resume_refuses_a_log_linked_to_a_file_outside_the_run(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    outside = tmp_path / "my-metrics.csv"
    shutil.move(run / "metrics.csv", outside)
    (run / "metrics.csv").symlink_to(outside)
    kept = outside.read_bytes()
    resume_fails(run, capsys, "metrics.csv", "link")
    assert outside.read_bytes() == kept


def test_force_refuses_a_run_folder_with_links_in_it(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    outside = tmp_path / "my-metrics.csv"
    shutil.move(run / "metrics.csv", outside)
    (run / "metrics.csv").symlink_to(outside)
    before = snapshot(run)
    assert main([*TRAIN, "--out", str(run), "--force"]) == 2
    assert "link" in capsys.readouterr().err
    assert snapshot(run) == before and outside.exists()


def test_a_users_file_in_the_replay_folder_survives_resume_and_stops_force(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    (run / "replay" / "notes.txt").write_text("mine")
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert (run / "replay" / "notes.txt").read_text() == "mine"
    assert not any(runs.CHUNK_NAME.fullmatch(p.name) for p in (run / "replay").iterdir())
    assert main([*TRAIN, "--out", str(run), "--force"]) == 2
    assert "replay/notes.txt" in capsys.readouterr().err
    assert (run / "replay" / "notes.txt").read_text() == "mine"


def test_a_link_to_a_whole_run_folder_resumes_and_force_keeps_the_link(killed, tmp_path, capsys):
    real = copy(killed[0], tmp_path / "disk" / "run")
    link = tmp_path / "run"
    link.symlink_to(real, target_is_directory=True)
    assert main(["train", "--resume", str(link), "--quiet"]) == 0
    assert json.loads((real / "summary.json").read_text())["episodes"] == 200
    assert main([*TRAIN, "--out", str(link), "--force"]) == 0
    assert link.is_symlink() and (real / "summary.json").is_file()


def test_plots_replace_a_link_and_leave_the_file_it_pointed_to(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    figure = tmp_path / "paper-figure.png"
    figure.write_bytes(b"my figure")
    (run / "reward.png").unlink(missing_ok=True)
    (run / "reward.png").symlink_to(figure)
    assert main(["plot", str(run)]) == 0
    assert figure.read_bytes() == b"my figure"
    assert not (run / "reward.png").is_symlink() and (run / "reward.png").read_bytes().startswith(b"\x89PNG")


# --- Files from another run, or edited -------------------------------------------------------------------


@pytest.mark.parametrize("with_provenance", [False, True])
def test_another_runs_checkpoint_and_config_are_refused_by_name(killed, tmp_path, capsys, with_provenance):
    run = copy(killed[0], tmp_path / "run")
    names = ["checkpoint.pt", "config.toml"] + (["provenance.json"] if with_provenance else [])
    for name in names:
        shutil.copy(killed[1] / name, run / name)
    before = snapshot(run)
    resume_fails(run, capsys, *(["metrics.csv", "copied from another run"] if with_provenance else ["provenance.json"]))
    assert snapshot(run) == before


def test_another_runs_replay_chunks_are_refused_by_name(killed, tmp_path, capsys):
    run = copy(killed[0], tmp_path / "run")
    mine, theirs = (sorted(p.name for p in (f / "replay").iterdir()) for f in (run, killed[1]))
    shared = set(mine) & set(theirs)
    assert shared, "chunk names follow from counts, so two runs of one config share them"
    for name in shared:
        shutil.copy(killed[1] / "replay" / name, run / "replay" / name)
    before = snapshot(run)
    resume_fails(run, capsys, "replay chunk", "not the one its checkpoint names")
    assert snapshot(run) == before


@pytest.mark.parametrize("log", ["metrics.csv", "eval.csv"])
def test_a_log_edited_before_the_checkpoints_offset_is_refused(killed, tmp_path, capsys, log):
    run = copy(killed[0], tmp_path / "run")
    offset = checkpoints.load(run / checkpoints.NAME)["training"]["files"][log]
    data = bytearray((run / log).read_bytes())
    data[offset - 2] = ord("7") if data[offset - 2] != ord("7") else ord("8")
    (run / log).write_bytes(bytes(data))
    before = snapshot(run)
    resume_fails(run, capsys, log, "differ")
    assert snapshot(run) == before


def test_an_untouched_killed_run_still_resumes_to_the_uninterrupted_one(killed, tmp_path):
    whole = tmp_path / "whole"
    train(small_config(0), out=whole, progress=False)
    run = copy(killed[0], tmp_path / "run")
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert (run / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
    assert_equal_state(
        checkpoints.load(run / checkpoints.NAME)["state"], checkpoints.load(whole / checkpoints.NAME)["state"]
    )


# --- Input files that are not plain files ----------------------------------------------------------------


def fifo(path: Path) -> Path:
    path.unlink(missing_ok=True)
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("odd", ["fifo", "dev-zero"])
def test_a_checkpoint_that_is_a_fifo_or_dev_zero_is_refused_at_once(killed, tmp_path, capsys, odd):
    run = copy(killed[0], tmp_path / "run")
    ckpt = run / checkpoints.NAME
    if odd == "fifo":
        fifo(ckpt)
    else:
        ckpt.unlink()
        ckpt.symlink_to("/dev/zero")
    for argv in (["evaluate", str(run)], ["render", str(run), "--out", str(tmp_path / "x.gif")]):
        with deadline():
            assert main(argv) == 2
        err = capsys.readouterr().err
        assert "checkpoint" in err and ("FIFO" if odd == "fifo" else "device") in err, err


@pytest.mark.parametrize("flag", ["--config", "--layouts-file"])
def test_a_fifo_as_config_or_layouts_file_is_refused_at_once(killed, tmp_path, capsys, flag):
    pipe = fifo(tmp_path / "input.toml")
    argv = ["train", "--config", str(pipe)] if flag == "--config" else ["evaluate", str(killed[0]), flag, str(pipe)]
    with deadline():
        assert main(argv) == 2
    assert "FIFO" in capsys.readouterr().err


def test_a_layouts_file_refuses_booleans_and_more_layouts_than_an_evaluation_takes(killed, tmp_path, capsys):
    bools = tmp_path / "bools.json"
    bools.write_text(json.dumps([[[True, False], [7, 7], [1, 6]]]))
    assert main(["evaluate", str(killed[0]), "--layouts-file", str(bools)]) == 2
    assert "integer cells" in capsys.readouterr().err
    many = tmp_path / "many.json"
    many.write_text(json.dumps([[[0, 0], [7, 7], [1, 6]]] * 100_001))
    assert main(["evaluate", str(killed[0]), "--layouts-file", str(many)]) == 2
    assert "at most 100000" in capsys.readouterr().err


# --- A folder a failed start or a cut-short delete left ---------------------------------------------------


def test_a_full_disk_at_the_start_leaves_a_folder_that_train_reuses(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(runs, "atomic_write", full)
    assert main([*TRAIN, "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [".writer.lock"]
    monkeypatch.undo()
    assert main([*TRAIN, "--out", str(out)]) == 0
    assert (out / "summary.json").is_file()


def test_a_full_disk_after_the_config_leaves_a_folder_that_force_clears(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    def full(self, values):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(runs._Log, "row", full)
    assert main([*TRAIN, "--out", str(out)]) == 2
    assert (out / "config.toml").is_file() and not (out / checkpoints.NAME).exists()
    monkeypatch.undo()
    assert main([*TRAIN, "--out", str(out)]) == 2  # a run folder: --force is still asked for
    assert main([*TRAIN, "--out", str(out), "--force"]) == 0


def cut_short(real, calls: list[int], at: int):
    """``real`` (os.unlink or os.rmdir), interrupted at the ``at``-th of all counted calls."""

    def call(*args, **kwargs):
        calls[0] += 1
        if calls[0] == at:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    return call


def test_a_force_cut_short_at_any_file_can_be_forced_again(tmp_path, monkeypatch, capsys):
    template = tmp_path / "template"
    assert main([*TRAIN, "--out", str(template), "--set", "train.checkpoint_every=2"]) == 0
    entries = sum(1 for _ in template.rglob("*")) + 2
    handler = signal.getsignal(signal.SIGINT)  # the CLI ignores Ctrl-C once interrupted; give it back after
    for cut in range(1, entries + 1):
        run = copy(template, tmp_path / f"run{cut}")
        calls = [0]
        monkeypatch.setattr(os, "unlink", cut_short(os.unlink, calls, cut))
        monkeypatch.setattr(os, "rmdir", cut_short(os.rmdir, calls, cut))
        code = main([*TRAIN, "--out", str(run), "--force"])
        monkeypatch.undo()
        if code == 0:  # the cut came after the last delete
            continue
        assert code == 130
        signal.signal(signal.SIGINT, handler)
        capsys.readouterr()
        assert main([*TRAIN, "--out", str(run), "--force"]) == 0, capsys.readouterr().err
        assert (run / "summary.json").is_file()


# --- Terminals and arguments -----------------------------------------------------------------------------


def test_a_non_ascii_folder_on_an_ascii_terminal_is_saved_and_reported(tmp_path, monkeypatch):
    out = tmp_path / "résultats-ü"
    terminal = io.TextIOWrapper(io.BytesIO(), encoding="ascii")
    monkeypatch.setattr(sys, "stdout", terminal)
    assert main([*TRAIN, "--out", str(out)]) == 0
    terminal.flush()
    printed = terminal.buffer.getvalue().decode("ascii")  # type: ignore[attr-defined]
    assert "trained 8 episodes" in printed and "r\\xe9sultats-\\xfc" in printed
    assert (out / "summary.json").is_file()


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        ([*TRAIN, "--out", "runs/a\0b"], "--out: 'runs/a\\x00b' holds a NUL character"),
        (["evaluate", "runs/a\0b"], "run: 'runs/a\\x00b' holds a NUL character"),
        (["train", "--config", "x\0.toml"], "--config: 'x\\x00.toml' holds a NUL character"),
        (["sweep", "examples/sweep-radius.toml", "--workers", "0"], "--workers: must be in [1, 4,096], got 0"),
    ],
    ids=["NUL in --out", "NUL in a run folder", "NUL in --config", "sweep --workers 0"],
)
def test_arguments_no_system_can_take_are_refused_by_the_parser(argv, named, capsys):
    with pytest.raises(SystemExit) as exit:
        main(argv)
    assert exit.value.code == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err, err


def test_envs_name_the_argument_they_refuse():
    vector = TargetCoverageVectorEnv(num_envs=3)
    vector.reset(seed=0)
    for actions in (np.array(["a", "b", "c"]), np.array([1.0, 2.0, 3.0]), np.array([1, 2])):
        with pytest.raises(DqtcpError, match="actions must be 3 integers"):
            vector.step(actions)
    vector.step(np.array([1, 2, 3]))
    env = parallel_env(SMALL.replace(n_uavs=2, k=1, base=None))
    for seed in (-1, "x", 1.5):
        for reset in (env.reset, vector.reset):
            with pytest.raises(DqtcpError, match="seed must be a whole number"):
                reset(seed=seed)
    env.reset(seed=0)
    with pytest.raises(DqtcpError, match="actions must be a dict"):
        env.step(None)  # type: ignore[arg-type]
    for space in (env.observation_space, env.action_space):
        with pytest.raises(DqtcpError, match="unknown agent 'uav_99'"):
            space("uav_99")
    assert env.observation_space("uav_0") is env.observation_space("uav_1")
    with pytest.raises(DqtcpError, match="outside the action space"):
        env.step({"uav_0": 2.0, "uav_1": 1})


# --- Resume: exact where it can be, said where it cannot -------------------------------------------------


def test_a_budgeted_run_names_its_last_episode_and_a_rerun_with_it_is_the_same_run(tmp_path, capsys):
    budget = tmp_path / "budget"
    assert main([*TRAIN, "--episodes", "10000000", "--set", "train.minutes=0.01", "--out", str(budget)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((budget / "summary.json").read_text())
    assert summary["ended_by"] == "minutes" and 0 < summary["episodes"] < 10_000_000
    assert f"--episodes {summary['episodes']} --set train.minutes=0" in printed
    again = tmp_path / "again"
    config_file = budget / "config.toml"
    argv = ["train", "--config", str(config_file), "--episodes", str(summary["episodes"]), "--quiet"]
    assert main([*argv, "--set", "train.minutes=0", "--out", str(again)]) == 0
    assert json.loads((again / "summary.json").read_text())["ended_by"] == "episodes"
    assert (again / "metrics.csv").read_bytes() == (budget / "metrics.csv").read_bytes()
    assert_equal_state(
        checkpoints.load(again / checkpoints.NAME)["state"], checkpoints.load(budget / checkpoints.NAME)["state"]
    )


def test_each_shipped_example_that_resumes_inexactly_says_so():
    shipped = Path(config.__file__).parent / "examples"
    for path in sorted(shipped.glob("*.toml")):
        if path.name.startswith("sweep-"):
            continue
        cfg = config.load(path)
        text = path.read_text()
        if not cfg.train.checkpoint_replay:
            assert "resumed run is close, not identical" in text, path.name
        if cfg.train.minutes:
            assert "--episodes" in text and "train.minutes=0" in text, path.name

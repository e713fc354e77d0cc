"""Exact resume: a run SIGKILLed anywhere and resumed equals the run that was never stopped."""

import csv
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import SMALL
from dqtcp import config
from dqtcp.cli import main
from dqtcp.errors import CheckpointError, RunError, TrainingDiverged
from dqtcp.learn.train import resume, train
from dqtcp.rundir import checkpoints
from dqtcp.world.scenario import Scenario

# Runs dqtcp's CLI in a fresh process that SIGKILLs itself at a chosen point:
#   step:N    before the N-th step of the engine batch
#   write:N   in the N-th atomic write (checkpoint or summary), with the temporary file half written
RUNNER = """
import os, signal, sys
from dqtcp.rundir import checkpoints, runs
from dqtcp import cli
from dqtcp.world import engine

mode, count = sys.argv[1].split(":")
count = int(count)
calls = [0]

def due():
    calls[0] += 1
    return calls[0] == count

if mode == "step":
    step = engine.World.step
    def killing_step(self, actions):
        if due():
            os.kill(os.getpid(), signal.SIGKILL)
        return step(self, actions)
    engine.World.step = killing_step
elif mode == "write":
    write = runs.atomic_write
    def killing_write(path, data):
        if due():
            with open(path.parent / (runs.TEMPORARY_PREFIX + path.name + ".cut"), "wb") as fh:
                fh.write(data[: len(data) // 2])
            os.kill(os.getpid(), signal.SIGKILL)
        write(path, data)
    checkpoints.atomic_write = runs.atomic_write = killing_write
raise SystemExit(cli.main(sys.argv[2:]))
"""

TWO = dataclasses.replace(SMALL, n_uavs=2, k=2)
QUICK = [
    "train.episodes=200",
    "agent.epsilon_decay_episodes=100",
    "train.learning_starts=200",
    "train.eval_every=16",
    "train.checkpoint_every=40",
]


def write_config(path: Path, scenario: Scenario, *overrides: str) -> Path:
    cfg = dataclasses.replace(config.build(overrides=[*QUICK, *overrides]), scenario=scenario)
    path.write_text(cfg.to_toml(), encoding="utf-8")
    return path


def dqtcp(kill: str, *args: object) -> int:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-c", RUNNER, kill, *map(str, args), "--quiet"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    print(kill, *args, "->", done.returncode, done.stderr[-2000:])
    return done.returncode


def eval_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "eval.csv").open(newline="") as fh:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(fh)]


def assert_same_run(a: Path, b: Path) -> None:
    assert (a / "metrics.csv").read_text() == (b / "metrics.csv").read_text()
    assert eval_rows(a) == eval_rows(b)
    sa, sb = (checkpoints.load(f / checkpoints.NAME) for f in (a, b))
    assert sa["complete"] and sb["complete"]
    assert_equal_state(sa["state"], sb["state"])
    assert not list(b.glob(".tmp-*")), "a cut write was left behind"


def assert_equal_state(x: object, y: object) -> None:
    if isinstance(x, torch.Tensor):
        assert isinstance(y, torch.Tensor) and torch.equal(x, y)
    elif isinstance(x, dict):
        assert isinstance(y, dict) and x.keys() == y.keys()
        for key in x:
            assert_equal_state(x[key], y[key])
    elif isinstance(x, list):
        assert isinstance(y, list) and len(x) == len(y)
        for u, v in zip(x, y):
            assert_equal_state(u, v)
    else:
        assert x == y


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """The config of a small one-UAV run, and that run trained without interruption."""
    root = tmp_path_factory.mktemp("single")
    cfg = write_config(root / "run.toml", SMALL)
    assert dqtcp("none:0", "train", "--config", cfg, "--out", root / "whole") == 0
    return cfg, root / "whole"


# One chain of kills (the run has 400 steps, a checkpoint every 80): before the first checkpoint, mid-run,
# inside a checkpoint write, at once after resuming, inside the summary's write and inside the final
# checkpoint's write.
CHAIN = ["step:30", "step:250", "write:2", "step:1", "write:2", "write:2"]


def test_killed_at_many_points_and_resumed_equals_the_uninterrupted_run(single, tmp_path):
    cfg, whole = single
    run = tmp_path / "run"
    assert dqtcp(CHAIN[0], "train", "--config", cfg, "--out", run) == -signal.SIGKILL
    for kill in CHAIN[1:]:
        assert dqtcp(kill, "train", "--resume", run) == -signal.SIGKILL
    assert dqtcp("none:0", "train", "--resume", run) == 0
    assert_same_run(whole, run)


def test_killed_from_outside_at_an_unplanned_moment_still_resumes_exactly(single, tmp_path):
    cfg, whole = single
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "dqtcp.cli", "train", "--config", str(cfg), "--out", str(run), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (run / checkpoints.NAME).exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.15)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert_same_run(whole, run)


def ctrl_c(cfg: Path, run: Path, gaps: tuple[float, ...]) -> tuple[int, str]:
    """Train in a subprocess, press Ctrl-C once its first checkpoint exists and again after each gap;
    its exit code and stderr."""
    cmd = [sys.executable, "-m", "dqtcp.cli", "train", "--config", str(cfg), "--out", str(run), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (run / checkpoints.NAME).exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    for gap in gaps:
        time.sleep(gap)
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.parametrize("gaps", [(), (0.0,), (0.05,)], ids=["once", "twice at once", "twice 50 ms apart"])
def test_ctrl_c_checkpoints_says_how_to_go_on_and_a_second_one_prints_no_traceback(single, tmp_path, gaps):
    # A second press lands in the checkpoint's write or in the shutdown after it.
    cfg, whole = single
    run = tmp_path / "run"
    code, err = ctrl_c(cfg, run, gaps)
    assert code == 130 and "Traceback" not in err and f"dqtcp train --resume {run}" in err, err
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert_same_run(whole, run)


TEACHER = ("train.teacher=placement", "train.teacher_share=0.5", "train.teacher_episodes=100")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("learner", "extra"),
    [
        ("independent", ()),
        ("shared", ()),
        ("vdn", ()),
        ("shared", TEACHER),
        ("vdn", TEACHER),
        ("vdn", (*TEACHER, "train.teacher_advice=true")),
        ("assign", ("train.learning_starts=40",)),
        ("assign", ("train.learning_starts=40", "train.pilot=planned", "agent.plan_credit=1.0")),
    ],
)
def test_multi_uav_learners_resume_exactly(learner, extra, tmp_path):
    cfg = write_config(tmp_path / "run.toml", TWO, f"train.learner={learner}", "train.episodes=120", *extra)
    assert dqtcp("none:0", "train", "--config", cfg, "--out", tmp_path / "whole") == 0
    run = tmp_path / "run"
    assert dqtcp("step:200", "train", "--config", cfg, "--out", run) == -signal.SIGKILL
    assert dqtcp("write:1", "train", "--resume", run) == -signal.SIGKILL
    assert dqtcp("none:0", "train", "--resume", run) == 0
    assert_same_run(tmp_path / "whole", run)


@pytest.mark.slow
def test_training_over_a_distribution_of_tasks_resumes_exactly(tmp_path):
    """Every round of episodes draws a new task (team size, targets, grid, length); a resumed run
    draws the same ones and plays each on the same world."""
    tasks = ("tasks.n_uavs=[2,3]", "tasks.n_targets=[1,3]", "tasks.size=[5,7]", "tasks.max_steps=[8,12]")
    cfg = write_config(
        tmp_path / "run.toml",
        TWO.replace(layout="random"),
        "train.learner=assign",
        "train.episodes=120",
        "train.learning_starts=40",
        "scenario.layout=random",
        *tasks,
    )
    assert dqtcp("none:0", "train", "--config", cfg, "--out", tmp_path / "whole") == 0
    rows = (tmp_path / "whole" / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    drawn = {
        tuple(r.split(",")[header.index(f"task/{key}")] for key in ("n_uavs", "n_targets", "size")) for r in rows[1:]
    }
    assert len(drawn) > 3  # the tasks really change
    run = tmp_path / "run"
    assert dqtcp("step:150", "train", "--config", cfg, "--out", run) == -signal.SIGKILL
    assert dqtcp("write:1", "train", "--resume", run) == -signal.SIGKILL
    assert dqtcp("none:0", "train", "--resume", run) == 0
    assert_same_run(tmp_path / "whole", run)


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """A run folder SIGKILLed mid-run, after some checkpoints (tests copy it before changing it)."""
    root = tmp_path_factory.mktemp("killed")
    run = root / "run"
    assert dqtcp("step:150", "train", "--config", write_config(root / "c.toml", SMALL), "--out", run) == -signal.SIGKILL
    assert (run / checkpoints.NAME).exists()
    return run


def interrupted_run(killed: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(killed, tmp_path / "run"))


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_without_replay_checkpoints_are_smaller_and_the_run_still_completes(killed, tmp_path):
    cfg = write_config(tmp_path / "c.toml", SMALL, "train.checkpoint_replay=false")
    run = tmp_path / "lean"
    assert dqtcp("step:150", "train", "--config", cfg, "--out", run) == -signal.SIGKILL
    assert checkpoints.load(run / checkpoints.NAME)["training"]["replay"] is None
    assert not (run / "replay").exists() and any((killed / "replay").iterdir())
    assert resume(run, progress=False).episodes == 200
    rows = (run / "metrics.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(1, 201))


def _evil_pickle(path: Path, marker: Path) -> None:
    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"format": "dqtcp-checkpoint", "version": 2, "state": Evil()}, path)


@pytest.mark.parametrize(
    "damage", ["truncate", "garbage", "pickle", "version", "foreign", "chunk-gone", "chunk-garbage", "chunk-name"]
)
def test_a_bad_checkpoint_is_refused_and_the_run_folder_is_left_as_it_was(killed, tmp_path, damage, capsys):
    run = interrupted_run(killed, tmp_path)
    ckpt = run / checkpoints.NAME
    payload = checkpoints.load(ckpt)
    if damage == "truncate":
        ckpt.write_bytes(ckpt.read_bytes()[:5000])
    elif damage == "garbage":
        data = bytearray(ckpt.read_bytes())
        data[100:4000] = os.urandom(3900)
        ckpt.write_bytes(bytes(data))
    elif damage == "pickle":
        _evil_pickle(ckpt, tmp_path / "pwned")
    elif damage == "version":
        torch.save({**payload, "version": 99}, ckpt)
    elif damage.startswith("chunk"):
        chunk = run / "replay" / payload["training"]["replay"][0]["chunks"][0]
        if damage == "chunk-gone":
            chunk.unlink()
        elif damage == "chunk-garbage":
            chunk.write_bytes(os.urandom(chunk.stat().st_size))
        else:
            payload["training"]["replay"][0]["chunks"][0] = "../config.toml"
            torch.save(payload, ckpt)
    else:
        torch.save({**payload, "config": payload["config"].replace("radius = 2.0", "radius = 3.0")}, ckpt)
    before = snapshot(run)
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dqtcp: error:") and "checkpoint" in err and "Traceback" not in err
    assert snapshot(run) == before
    assert not (tmp_path / "pwned").exists()


def test_resume_refuses_settings_and_finished_runs(killed, tmp_path, capsys):
    run = interrupted_run(killed, tmp_path)
    assert main(["train", "--resume", str(run), "--set", "radius=3"]) == 2
    assert "drop --set" in capsys.readouterr().err
    resume(run, progress=False)
    with pytest.raises(RunError, match="finished"):
        resume(run, progress=False)


def test_non_finite_loss_stops_training_and_keeps_the_last_good_checkpoint(tmp_path):
    # Rewards scaled past float32's range make the TD target infinite at the first gradient step,
    # which comes after the first checkpoint (800 transitions are 50 episodes; the checkpoint is at 40).
    cfg = config.load(write_config(tmp_path / "c.toml", SMALL, "agent.reward_scale=1e39", "train.learning_starts=800"))
    with pytest.raises(TrainingDiverged, match=r"TD loss is (inf|nan).*last good checkpoint"):
        train(cfg, out=tmp_path / "run", progress=False)
    payload = checkpoints.load(tmp_path / "run" / checkpoints.NAME)
    assert not payload["complete"] and checkpoints.finite(payload["state"])
    assert payload["training"]["loop"]["episodes"] >= 40


def test_checkpoints_hold_only_data(tmp_path):
    cfg = config.load(write_config(tmp_path / "c.toml", SMALL, "train.episodes=48"))
    train(cfg, out=tmp_path / "run", progress=False)
    torch.load(tmp_path / "run" / checkpoints.NAME, weights_only=True)
    with pytest.raises(CheckpointError, match="not a dqtcp checkpoint"):
        torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
        checkpoints.load(tmp_path / "other.pt")
    # The same archive with its entries deflated (how a small file could unpack to gigabytes) is refused
    # before torch reads it.
    import zipfile

    with zipfile.ZipFile(tmp_path / "run" / checkpoints.NAME) as plain:
        entries = [(info, plain.read(info)) for info in plain.infolist()]
    with zipfile.ZipFile(tmp_path / "packed.pt", "w", compression=zipfile.ZIP_DEFLATED) as packed:
        for info, data in entries:
            packed.writestr(info.filename, data)
    with pytest.raises(CheckpointError, match="compressed entries"):
        checkpoints.load(tmp_path / "packed.pt")
    with pytest.raises(CheckpointError, match="is a folder"):
        checkpoints.load(tmp_path)


def test_a_press_during_the_switch_to_ignore_is_not_reported_as_an_error():
    """CPython reports a Ctrl-C that lands while the handler becomes "ignore" as an ignored OSError;
    after training stopped, dqtcp keeps that one quiet and every other ignored error as it was."""
    code = (
        "from dqtcp.cli import _exiting\n"
        "class Raises:\n"
        "    def __init__(self, exc): self.exc = exc\n"
        "    def __del__(self): raise self.exc\n"
        "_exiting()\n"
        "Raises(OSError('Signal 2 ignored due to race condition'))\n"
        "Raises(ValueError('this one is shown'))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    assert "race condition" not in done.stderr and "this one is shown" in done.stderr

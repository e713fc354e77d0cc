"""Sweeps: checked before they start, the same on both backends, resumable, and reported."""

import contextlib
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import SMALL
from dqtcp import config
from dqtcp.cli import main
from dqtcp.errors import ConfigError, DqtcpError
from dqtcp.experiments import sweep, sweep_report

TINY = ["train.episodes=48", "train.eval_every=16", "train.learning_starts=100", "agent.epsilon_decay_episodes=24"]


def sweep_file(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    base = dataclasses.replace(config.build(overrides=TINY), scenario=SMALL)
    (tmp_path / "base.toml").write_text(base.to_toml(), encoding="utf-8")
    path = tmp_path / name
    path.write_text('config = "base.toml"\n' + body, encoding="utf-8")
    return path


GRID = "seeds = [0, 1]\n[grid]\nradius = [1.5, 2.0]\n"


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("sedes = [0]\n", "'sedes': no such key in a sweep file"),
        ("seeds = []\n", "'seeds': expected a non-empty list"),
        ("[grid]\nradius = 3.0\n", "'grid.radius': expected a non-empty list"),
        (
            "[grid]\nradius = [2.0, -1.0]\n",
            "'radius': must be a finite number > 0, got -1.0 (trial radius=-1.0,seed=0)",
        ),
        ('[grid]\n"agent.lrr" = [0.1]\n', "agent.lrr"),
        ('[set]\n"train.seed" = 3\n', "seeds are given by the sweep's 'seeds' list"),
        ("seeds = [0, 1\n", "cannot be read as TOML"),
        # A rule across tables, refused for the second trial before the first one starts.
        (
            '[set]\nobservation = "grid"\n[grid]\n"agent.network" = ["auto", "set"]\n',
            "'agent.network': 'set' reads the vector observation",
        ),
    ],
)
def test_an_invalid_sweep_file_is_refused_before_any_trial_starts(tmp_path, body, message, capsys):
    path = sweep_file(tmp_path, body)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dqtcp: error:") and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_grid_times_seeds_gives_one_ordinary_run_per_trial(tmp_path):
    plan = sweep.load(sweep_file(tmp_path, GRID + '"agent.lr" = [0.001]\n'), out=tmp_path / "out")
    assert [t.name for t in plan.trials] == [
        "radius=1.5,agent.lr=0.001,seed=0",
        "radius=1.5,agent.lr=0.001,seed=1",
        "radius=2.0,agent.lr=0.001,seed=0",
        "radius=2.0,agent.lr=0.001,seed=1",
    ]
    t = plan.trials[3]
    assert t.config.scenario.radius == 2.0 and t.config.train.seed == 1 and t.config.train.episodes == 48


def test_a_grid_too_long_for_a_file_name_gets_short_distinct_trial_folders(tmp_path):
    keys = ("gamma", "tau", "epsilon_start", "epsilon_end", "lr_end", "grad_clip", "reward_scale")
    grid = "".join(f'"agent.{key}" = [0.{"3" * 16}]\n' for key in keys)
    path = sweep_file(tmp_path, f'seeds = [0]\n[grid]\n"agent.lr" = [0.0011111111111111, 0.0011111111111112]\n{grid}')
    plan = sweep.load(path, out=tmp_path / "out")
    names = [t.name for t in plan.trials]
    assert len(set(names)) == 2 and all(len(n.encode()) <= sweep.NAME_BYTES for n in names)
    assert all(n.startswith("agent.lr=0.00111111") and n.endswith(",seed=0") for n in names)
    assert [t.name for t in sweep.load(path, out=tmp_path / "out").trials] == names  # a rerun finds them
    for trial in plan.trials:
        plan.trial_folder(trial).mkdir(parents=True)  # the file system takes the name


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """A four-trial sweep run with the local backend and two workers."""
    root = tmp_path_factory.mktemp("local")
    path = sweep_file(root, GRID)
    outcomes = sweep.run(sweep.load(path, out=root / "out"), "local", workers=2)
    assert [o.status for o in outcomes] == ["done"] * 4
    return path, root / "out"


def metrics(folder: Path) -> dict[str, str]:
    return {p.name: (p / "metrics.csv").read_text() for p in sorted((folder / "trials").iterdir())}


@pytest.mark.slow
def test_ray_backend_gives_the_same_trials_as_the_local_one(local_sweep, tmp_path):
    pytest.importorskip("ray")
    path, local = local_sweep
    outcomes = sweep.run(sweep.load(path, out=tmp_path / "ray"), "ray", workers=2)
    assert [o.status for o in outcomes] == ["done"] * 4
    assert metrics(tmp_path / "ray") == metrics(local)


def test_a_killed_driver_is_rerun_to_completion_without_redoing_finished_trials(local_sweep, tmp_path):
    path, local = local_sweep
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dqtcp.cli", "sweep", str(path), "--workers", "1", "--out", str(out)]
    driver = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and driver.poll() is None:
        if sum(sweep.status(p) == "done" for p in (out / "trials").glob("*")) >= 1:
            break
        time.sleep(0.05)
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    done = {
        p.name: (p / "checkpoint.pt").stat().st_mtime_ns
        for p in (out / "trials").glob("*")
        if sweep.status(p) == "done"
    }
    assert 1 <= len(done) < 4, "the driver was to be killed mid-sweep"
    time.sleep(0.5)  # the worker dies with its driver; give it the moment
    outcomes = sweep.run(sweep.load(path, out=out), "local", workers=2)
    assert {o.trial for o in outcomes if o.status == "skipped"} == set(done)
    assert all(o.status in ("done", "skipped") for o in outcomes)
    assert {n: (out / "trials" / n / "checkpoint.pt").stat().st_mtime_ns for n in done} == done
    assert metrics(out) == metrics(local)


def _workers(pid: int) -> list[int]:
    """The pool's worker processes of a driver (Linux /proc), not its resource tracker."""
    children = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        children += [int(c) for c in (task / "children").read_text().split()]
    out = []
    for child in children:
        with contextlib.suppress(OSError):
            line = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"spawn_main" in line and b"resource_tracker" not in line:
                out.append(child)
    return out


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="finds the workers through /proc")
def test_a_killed_worker_costs_no_trial_and_nothing_finished_runs_twice(local_sweep, tmp_path):
    path, local = local_sweep
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dqtcp.cli", "sweep", str(path), "--workers", "2", "--out", str(out)]
    driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline, victim = time.monotonic() + 120, None
    while time.monotonic() < deadline and driver.poll() is None and victim is None:
        started = list((out / "trials").glob("*/metrics.csv")) if (out / "trials").is_dir() else []
        workers = _workers(driver.pid)
        if started and workers:
            victim = workers[0]
            os.kill(victim, signal.SIGKILL)
        time.sleep(0.02)
    text, _ = driver.communicate(timeout=300)
    assert victim is not None, "the sweep ended before a worker could be killed"
    assert driver.returncode == 0, text
    assert "4 trained, 0 already finished, 0 failed" in text, text
    assert all(sweep.status(p) == "done" for p in (out / "trials").glob("*"))
    assert metrics(out) == metrics(local)


@pytest.mark.slow
def test_two_drivers_on_one_sweep_folder_train_each_trial_once(local_sweep, tmp_path):
    path, local = local_sweep
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dqtcp.cli", "sweep", str(path), "--workers", "1", "--out", str(out)]
    drivers = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)]
    texts = [d.communicate(timeout=300)[0] for d in drivers]
    assert [d.returncode for d in drivers] == [0, 0], texts
    trained = [int(re.search(r"(\d+) trained, (\d+) already finished, 0 failed", t).group(1)) for t in texts]
    assert sum(trained) == 4, texts
    assert metrics(out) == metrics(local)


def test_a_finished_trial_that_lost_its_summary_is_trained_again_to_the_same_result(local_sweep, tmp_path):
    path, local = local_sweep
    out = tmp_path / "out"
    shutil.copytree(local, out)
    lost = sorted((out / "trials").iterdir())[1]

    def final() -> dict[str, float]:
        return {k: v for k, v in json.loads((lost / "summary.json").read_text())["final"].items() if k != "wall_time"}

    before = final()

    def rerun(retry: bool) -> None:
        outcomes = sweep.run(sweep.load(path, out=out), "local", workers=1, retry=retry)
        assert {o.trial: o.status for o in outcomes if o.status != "skipped"} == {lost.name: "done"}
        assert final() == before
        assert metrics(out) == metrics(local)

    (lost / "summary.json").unlink()
    rerun(retry=False)
    (lost / "summary.json").unlink()  # and as a rerun before this fix left it: failed, waiting for --retry
    (lost / sweep.ERROR_FILE).write_text("RunError: run has finished; there is nothing to resume\n")
    rerun(retry=True)


def test_failed_trials_are_reported_kept_and_retried_on_request(tmp_path, capsys):
    path = sweep_file(tmp_path, '[grid]\n"agent.reward_scale" = [0.0, 1e39]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 1
    text = capsys.readouterr().out
    assert "1 trained, 0 already finished, 1 failed" in text and "TrainingDiverged" in text
    assert "agent.reward_scale=1e+39,seed=0" in text and "--retry" in text
    assert main(["sweep", str(path), "--out", str(out)]) == 1
    assert "0 trained, 1 already finished, 1 failed" in capsys.readouterr().out
    assert main(["sweep", str(path), "--out", str(out), "--retry"]) == 1
    assert "0 trained, 1 already finished, 1 failed" in capsys.readouterr().out
    error = (out / "trials" / "agent.reward_scale=1e+39,seed=0" / sweep.ERROR_FILE).read_text()
    assert error.startswith("TrainingDiverged: training diverged")


def test_report_gives_each_setting_its_mean_and_interval(local_sweep, tmp_path, capsys):
    _, local = local_sweep
    assert main(["sweep-report", str(local), "--out", str(tmp_path)]) == 0
    grid, rows = sweep_report.collect(local)
    assert grid == {"radius": [1.5, 2.0]} and [r["radius"] for r in rows] == [1.5, 2.0]
    finals = [
        json.loads((local / "trials" / f"radius=1.5,seed={s}" / "summary.json").read_text())["final"] for s in (0, 1)
    ]
    assert rows[0]["seeds"] == "2/2" and rows[0]["return"] == pytest.approx(sum(f["return"] for f in finals) / 2)
    assert {"report.md", "report.csv", "sweep.png"} <= {p.name for p in tmp_path.iterdir()}
    assert "| radius | seeds | return |" in capsys.readouterr().out


def test_report_of_a_folder_that_is_no_sweep_says_so(tmp_path):
    with pytest.raises(DqtcpError, match="not a sweep folder"):
        sweep_report.collect(tmp_path)
    with pytest.raises(ConfigError):
        sweep.load(sweep_file(tmp_path, "preset = 3\n"))

"""dqtcp as a user of the wheel meets it: installed away from the repository, with its examples."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_examples_are_listed_and_copied_without_overwriting(tmp_path, capsys):
    from dqtcp.cli import main

    assert main(["examples"]) == 0
    listing = capsys.readouterr().out
    assert "random-kcov-teacher" in listing and "sweep-radius" in listing
    assert main(["examples", "random-kcov", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "random-kcov.toml").read_text() == (ROOT / "examples" / "random-kcov.toml").read_text()
    assert main(["examples", "random-kcov", "--out", str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["examples", "nothing-like-it"]) == 2
    assert "no example named 'nothing-like-it'" in capsys.readouterr().err


@pytest.mark.slow
def test_the_built_wheel_trains_from_a_shipped_example_outside_the_repository(tmp_path):
    wheels, site, user = tmp_path / "wheels", tmp_path / "site", tmp_path / "user"
    user.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    offline = ["--no-build-isolation"] if importlib.util.find_spec("setuptools") else []
    subprocess.run([*pip, "wheel", "--no-deps", *offline, "-w", str(wheels), str(ROOT)], check=True)
    (wheel,) = wheels.glob("dqtcp-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    env = {**os.environ, "PYTHONPATH": str(site), "MPLBACKEND": "Agg"}

    def dqtcp(*args: str) -> str:
        done = subprocess.run(
            [sys.executable, "-m", "dqtcp.cli", *args], cwd=user, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        return done.stdout

    where = subprocess.run(
        [sys.executable, "-c", "import dqtcp; print(dqtcp.__file__)"], cwd=user, env=env, capture_output=True, text=True
    )
    assert where.stdout.strip().startswith(str(site)), where.stdout
    dqtcp("examples", "paper-kcov")
    episodes = ["--episodes", "4", "--set", "train.eval_every=0", "--set", "train.eval_episodes=2", "--quiet"]
    out = dqtcp("train", "--config", "paper-kcov.toml", *episodes, "--out", "run")
    assert re.search(r"trained \d+ episodes", out), out
    assert (user / "run" / "config.toml").is_file() and (user / "run" / "summary.json").is_file()

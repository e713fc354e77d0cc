"""Hostile and mistaken invocations: each ends in one line on stderr and a non-zero exit, no traceback,
and the run folder exactly as it was."""

from __future__ import annotations

import pytest

from dqtcp.cli import main
from test_run_folder import TRAIN, snapshot


def run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's refusals
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile")
    assert main([*TRAIN, "--out", str(root / "run")]) == 0
    (root / "a-folder").mkdir()
    (root / "a-file").write_text("mine")
    (root / "layouts.toml").write_text("layouts = " + "[" * 2000 + "]" * 2000 + "\n")
    return root


CASES = {
    "render --out a folder": ["render", "{run}", "--out", "{root}/a-folder"],
    "render --out in a missing folder": ["render", "{run}", "--out", "{root}/missing/x.gif"],
    "render --out not a gif": ["render", "{run}", "--out", "{root}/x.png"],
    "render --fps nan": ["render", "{run}", "--fps", "nan", "--out", "{root}/x.gif"],
    "render --fps 1e-300": ["render", "{run}", "--fps", "1e-300", "--out", "{root}/x.gif"],
    "render too many episodes": ["render", "{run}", "--episodes", "100000", "--out", "{root}/x.gif"],
    "evaluate --layouts-file a folder": ["evaluate", "{run}", "--layouts-file", "{root}/a-folder"],
    "evaluate --layouts-file nested arrays": ["evaluate", "{run}", "--layouts-file", "{root}/layouts.toml"],
    "evaluate heldout --out a file": [
        "evaluate",
        "{run}",
        "--layouts",
        "heldout",
        "--count",
        "3",
        "--out",
        "{root}/a-file",
    ],
    "evaluate a billion episodes": ["evaluate", "{run}", "--episodes", "1000000000"],
    "evaluate --episode-optimum for one UAV": ["evaluate", "{run}", "--episode-optimum"],
    "evaluate --time-limit -1": ["evaluate", "{run}", "--episode-optimum", "--time-limit", "-1"],
    "oracle --time-limit nan": ["oracle", "--preset", "paper-kcov", "--episode", "--time-limit", "nan"],
    "evaluate 1e8 held-out layouts": ["evaluate", "{run}", "--layouts", "heldout", "--count", "100000000"],
    "plot --out a file": ["plot", "{run}", "--out", "{root}/a-file"],
    "train a huge replay": ["train", "--set", "train.buffer_size=100000000000", "--out", "{root}/big"],
    "train --force over a file": ["train", "--out", "{root}/a-file", "--force"],
    "train --force a replay no machine holds": [
        "train",
        "--set",
        "train.buffer_size=3000000000",
        "--out",
        "{run}",
        "--force",
    ],
    "train a 50 MB value": ["train", "--set", "radius=" + "9" * 50_000_000, "--out", "{root}/r"],
    "train --config /dev/zero": ["train", "--config", "/dev/zero", "--out", "{root}/z"],
    "evaluate --layouts-file /dev/zero": ["evaluate", "{run}", "--layouts-file", "/dev/zero"],
    "train a huge batch of huge grid worlds": [
        "train",
        "--set",
        "observation=grid",
        "--set",
        "width=4096",
        "--set",
        "height=4096",
        "--set",
        "train.num_envs=65536",
        "--out",
        "{root}/huge",
    ],
    "train a billion targets": ["train", "--set", "n_targets=1000000000", "--out", "{root}/t"],
}


@pytest.mark.parametrize("name", CASES)
def test_a_hostile_invocation_gets_one_line_and_changes_nothing(name, folder, capsys):
    before = snapshot(folder)
    argv = [a.format(run=folder / "run", root=folder) for a in CASES[name]]
    capsys.readouterr()
    assert run(argv) != 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err[:500]
    assert err.strip() and len(err) < 2000
    assert snapshot(folder) == before

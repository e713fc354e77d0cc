"""A run is a folder: its resolved config, per-episode metrics, evaluations, checkpoint and plots.

Every tool after training (``evaluate``, ``plot``, ...) reads only these files::

    config.toml     the resolved configuration, every value explicit
    metrics.csv     one row per training episode
    eval.csv        one row per greedy evaluation during training
    checkpoint.pt   weights, and while training the whole state to resume from (dqtcp.rundir.checkpoints)
    summary.json    the final evaluation, the wall time, the episodes run and what ended them
    provenance.json the dqtcp version and git commit, Python, torch and numpy, the command line, the seed
    visits.npy      how often a UAV stood on each cell during training, shape (W, H)
    reward.png      per-episode return, its moving average and the optimum (the paper's Fig. 5)
    kcoverage.png   k-coverage achievement per episode and the oracle's maximum (the paper's Fig. 6)
    heatmap.png     where the UAVs spent their time
    replay/         while training, the checkpoint's replay buffers in chunks (dqtcp.rundir.replay_files)
    tb/             TensorBoard event files (with train.tensorboard)
    .writer.lock    held by the one process writing the folder (dqtcp.rundir.lock)
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from dqtcp import config as config_mod
from dqtcp.config import TASK_KEYS, RunConfig
from dqtcp.errors import CheckpointError, DqtcpError, RunError
from dqtcp.files import FILE_MODE, TEMPORARY_PREFIX, FileRefused, atomic_save, atomic_write, read_bytes
from dqtcp.rundir.lock import LOCK_NAME, WriterLock, held_elsewhere, writing
from dqtcp.world import metrics
from dqtcp.world.scenario import Scenario

EPISODE_COLUMNS = ("episode", *metrics.EPISODE, "epsilon", "loss")
AGENT_COLUMNS = ("return", "blocked_moves", "epsilon", "loss")
EVAL_COLUMNS = ("episode", "wall_time", *metrics.EVALUATION, "kept_from")


RUN_FILES = frozenset(
    {
        "config.toml",
        "metrics.csv",
        "eval.csv",
        "checkpoint.pt",
        "summary.json",
        "visits.npy",
        "error.txt",
        "provenance.json",
        "heldout.png",
        "heldout.csv",
        "episode.gif",
        ".lock",
        LOCK_NAME,
        *(f"{name}.{fmt}" for name in ("reward", "kcoverage", "heatmap") for fmt in ("png", "svg")),
    }
)
"""Every name dqtcp writes in a run folder, training or later (``evaluate --layouts heldout``, ``render``,
``plot``; sweep trials add ``error.txt`` and ``.lock``), apart from the RUN_FOLDERS."""
REPLAY_FOLDER = "replay"
RUN_FOLDERS = frozenset({"tb", REPLAY_FOLDER})
"""The folders dqtcp writes in a run folder: TensorBoard's events and the checkpoint's replay chunks."""
CHUNK_NAME = re.compile(r"b\d+-\d{6}-\d+-\d+\.pt")
"""The name of a replay chunk (dqtcp.rundir.replay_files): its buffer, chunk, rows added and rows per chunk."""
EVENTS_PREFIX = "events.out.tfevents."


PROVENANCE = "provenance.json"


def provenance(config: RunConfig) -> dict[str, Any]:
    """Where a run came from: the software that wrote it, the command line and the seed."""
    import platform
    import subprocess
    import sys

    import torch

    from dqtcp.version import __version__

    source = Path(__file__).resolve().parents[1]
    commit = None
    try:
        git = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=False
        )
        if git.returncode == 0:
            dirty = subprocess.run(
                ["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
            ).stdout.strip()
            commit = git.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "dqtcp": __version__,
        "commit": commit,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "command": sys.argv,
        "seed": config.train.seed,
    }


def replace_run_folder(folder: Path) -> None:
    """Delete the run folder ``folder`` for ``--force``, or a RunError and nothing deleted.

    Only a folder dqtcp wrote goes: nothing in it but a run's own files, no links, no live writer, and a
    run's ``config.toml`` or else no checkpoint (a run that stopped before writing its config, or a
    delete cut short). It is never the working directory or one above it. A link to a run folder stays,
    with its folder emptied.
    """
    folder = Path(folder)
    if not folder.exists():
        return
    where = folder.resolve()
    if not folder.is_dir():
        raise RunError(f"--out {str(folder)!r} is a file, not a run folder; nothing was deleted")
    if where == Path.cwd().resolve() or where in Path.cwd().resolve().parents:
        raise RunError(f"--force will not delete {str(folder)!r}: it is the working directory or holds it")
    WriterLock(folder).check()  # a RunError naming the PID while another process trains into it
    strangers = _strangers(folder)
    if strangers:
        shown = ", ".join(strangers[:5]) + (", ..." if len(strangers) > 5 else "")
        raise RunError(
            f"--force deletes only a dqtcp run folder, and {str(folder)!r} is not one: it holds files a run "
            f"does not write ({shown}); nothing was deleted"
        )
    check_no_links(folder)
    config = folder / "config.toml"
    if config.is_file():
        try:
            config_mod.load(config)
        except DqtcpError:
            raise RunError(
                f"--force deletes only a dqtcp run folder; {str(config)!r} is not a dqtcp config, "
                "so nothing was deleted"
            ) from None
    elif (folder / "checkpoint.pt").exists():
        raise RunError(
            f"--force deletes only a dqtcp run folder, and {str(folder)!r} holds a checkpoint but no "
            "config.toml; nothing was deleted"
        )
    with writing(folder):  # refuses while another process trains into it
        _clear(folder)


def reusable(folder: Path) -> bool:
    """Whether ``train --out`` may write into the existing ``folder`` as it is: a folder holding nothing
    but dqtcp's lock and unfinished writes (what a run that failed at its start leaves), and no writer."""
    folder = Path(folder)
    if not folder.is_dir() or held_elsewhere(folder):
        return False
    return all(p.name == LOCK_NAME or (p.name.startswith(TEMPORARY_PREFIX) and p.is_file()) for p in folder.iterdir())


def _strangers(folder: Path) -> list[str]:
    """What in a run folder dqtcp did not write: names a run never writes, in it or in its folders."""
    found = []
    for path in sorted(folder.iterdir()):
        name = path.name
        if name.startswith(TEMPORARY_PREFIX) or (name in RUN_FILES and not path.is_dir()):
            continue
        if name in RUN_FOLDERS and path.is_dir() and not path.is_symlink():
            ours = CHUNK_NAME.fullmatch if name == REPLAY_FOLDER else lambda n: n.startswith(EVENTS_PREFIX)
            found += [
                f"{name}/{p.name}"
                for p in sorted(path.iterdir())
                if not (p.is_file() and (ours(p.name) or p.name.startswith(TEMPORARY_PREFIX)))
            ]
        elif name not in RUN_FOLDERS:
            found.append(name)
    return found


def _clear(folder: Path) -> None:
    """Delete a run folder's files, its config second to last and its lock last, so that a delete cut
    short leaves a folder that ``--force`` recognises and clears again."""
    last = (folder / "config.toml", folder / LOCK_NAME)
    for path in sorted(folder.iterdir()):
        if path in last:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
    for path in last:
        path.unlink(missing_ok=True)
    if not folder.is_symlink():
        folder.rmdir()


def remove_temporaries(folder: Path) -> None:
    """Delete what a write cut short by a crash left behind (the files it was replacing are whole)."""
    for pattern in (f"{TEMPORARY_PREFIX}*", f"{REPLAY_FOLDER}/{TEMPORARY_PREFIX}*"):
        for leftover in Path(folder).glob(pattern):
            leftover.unlink(missing_ok=True)


LOGS = ("metrics.csv", "eval.csv")
"""The logs a run appends to; a checkpoint holds their lengths and digests at its moment."""


class _Log:
    """One CSV log of a run, appended row by row, with the SHA-256 of every byte written so far.

    Opened without following a link: a log is cut back on resume, and that must never reach a user's file.
    """

    def __init__(self, path: Path, resume_at: int | None) -> None:
        flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        fd = os.open(path, flags | (os.O_TRUNC if resume_at is None else 0), FILE_MODE)
        self._fh = os.fdopen(fd, "wb")
        self._hash = hashlib.sha256()
        if resume_at is not None:
            self._fh.truncate(resume_at)
            self._fh.seek(resume_at)
            self._hash = _prefix_hash(path, resume_at)

    def row(self, values: list[str]) -> None:
        text = io.StringIO(newline="")
        csv.writer(text).writerow(values)
        data = text.getvalue().encode("utf-8")
        self._fh.write(data)
        self._hash.update(data)

    def flush(self) -> None:
        self._fh.flush()

    def sync(self) -> tuple[int, str]:
        """Put the rows on disk; the log's length and digest."""
        self._fh.flush()
        os.fsync(self._fh.fileno())
        return self._fh.tell(), self._hash.hexdigest()

    def close(self) -> None:
        self._fh.close()


def _prefix_hash(path: Path, length: int) -> Any:
    """The SHA-256 of the first ``length`` bytes of ``path``, read without following a link."""
    digest = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as fh:
        left = length
        while left > 0:
            piece = fh.read(min(left, 1 << 24))
            if not piece:
                break
            digest.update(piece)
            left -= len(piece)
    return digest


def check_logs(folder: Path, files: dict[str, Any], digests: bool) -> None:
    """A CheckpointError naming the first log of ``folder`` that is not, up to the checkpoint's length,
    what the run wrote (shorter, or, when the checkpoint holds ``digests``, other bytes)."""
    folder = Path(folder)
    for name in LOGS:
        path = folder / name
        length = files.get(name)
        have = path.stat().st_size if path.is_file() and not path.is_symlink() else -1
        if not isinstance(length, int) or have < length:
            raise CheckpointError(
                f"{name} in {str(folder)!r} is shorter than its checkpoint says; it was changed by hand, "
                "so the run was not resumed and nothing was changed"
            )
        if digests and _prefix_hash(path, length).hexdigest() != files.get("sha256", {}).get(name):
            raise CheckpointError(
                f"{name} in {str(folder)!r} is not the one its checkpoint was written with (its first "
                f"{length} bytes differ: edited, or copied from another run), so the run was not resumed "
                "and nothing was changed"
            )


def check_run_id(folder: Path, run_id: str | None) -> None:
    """A CheckpointError if the checkpoint's run id is not the one in the folder's provenance.json."""
    if run_id is None:  # a run begun before runs had ids
        return
    path = Path(folder) / PROVENANCE
    try:
        theirs = json.loads(read_bytes(path, 2**20)).get("run")
    except (FileRefused, ValueError, AttributeError):
        theirs = None
    if theirs != run_id:
        raise CheckpointError(
            f"the checkpoint in {str(folder)!r} belongs to run {run_id}, and {PROVENANCE} "
            + (f"to run {theirs}" if isinstance(theirs, str) else "names no run")
            + ": its files come from different runs, so the run was not resumed and nothing was changed"
        )


def check_no_links(folder: Path) -> None:
    """A RunError naming the first entry of a run folder that is a link: dqtcp cuts, rewrites and deletes
    only files it made, and never through a link. (A link to a whole run folder is fine.)"""
    folder = Path(folder)
    entries = [folder / name for name in sorted(RUN_FILES | RUN_FOLDERS)]
    for sub in sorted(RUN_FOLDERS):
        inner = folder / sub
        if inner.is_dir() and not inner.is_symlink():
            entries += sorted(inner.iterdir())
    for path in entries:
        if path.is_symlink():
            raise RunError(
                f"{str(path)!r} is a link; dqtcp never writes, cuts or deletes through a link, so the run "
                "folder was left as it was. Put the file itself there, or link the whole run folder instead"
            )


class RunWriter:
    """Writes a run folder while training goes on.

    ``resume_from`` holds the logs' lengths saved in a checkpoint: the logs are cut back to them and
    appended to, so rows written after that checkpoint (and a half-written last row) go. ``run_id`` is
    written into a new run's provenance.json, and checkpoints carry it too.
    """

    FILES = LOGS

    def __init__(
        self, folder: Path, config: RunConfig, resume_from: dict[str, Any] | None = None, run_id: str | None = None
    ) -> None:
        self.folder = Path(folder)
        self.config = config
        self.folder.mkdir(parents=True, exist_ok=True)
        if resume_from is None:
            atomic_write(self.folder / "config.toml", config.to_toml().encode())
            record = {"run": run_id, **provenance(config)}
            atomic_write(self.folder / PROVENANCE, (json.dumps(record, indent=2) + "\n").encode())
        self._metrics = _Log(self.folder / "metrics.csv", None if resume_from is None else resume_from["metrics.csv"])
        self._eval = _Log(self.folder / "eval.csv", None if resume_from is None else resume_from["eval.csv"])
        # Over a distribution of tasks a row has as many UAV columns as the largest team, empty beyond its own.
        self.n_uavs = config.max_uavs
        self.task_columns = [f"task/{key}" for key in TASK_KEYS] if config.tasks.active else []
        if resume_from is None:
            per_uav = [f"uav_{i}/{c}" for i in range(self.n_uavs) for c in AGENT_COLUMNS]
            self._metrics.row([*EPISODE_COLUMNS, *self.task_columns, *per_uav])
            self._eval.row(list(EVAL_COLUMNS))
        self._tb: Any = None
        if config.train.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                raise DqtcpError(
                    "train.tensorboard needs the tensorboard package: pip install tensorboard (from a clone: "
                    "pip install -e '.[tensorboard]' torch==2.13.0)"
                ) from None
            # purge_step hides events a killed run logged after the checkpoint it resumes from.
            purge = int(resume_from["episode"]) + 1 if resume_from is not None else None
            self._tb = SummaryWriter(log_dir=str(self.folder / "tb"), purge_step=purge)

    def episode(
        self,
        episode: int,
        row: dict[str, float],
        uavs: dict[str, list[float]],
        epsilons: list[float],
        losses: list[float],
        task: Scenario | None = None,
    ) -> None:
        """Append one training episode's metrics, the team's, its task's (columns ``task/...``, over a
        distribution of tasks) and each UAV's (columns ``uav_i/...``)."""
        values = {**row, "episode": episode, "epsilon": float(np.mean(epsilons)), "loss": float(np.mean(losses))}
        own = [
            _fmt(v)
            for i in range(self.n_uavs)
            for v in (
                (uavs["return"][i], uavs["blocked_moves"][i], epsilons[i], losses[i])
                if i < len(uavs["return"])
                else (math.nan,) * len(AGENT_COLUMNS)
            )
        ]
        drawn = [str(task.width if key == "size" else getattr(task, key)) if task else "" for key in TASK_KEYS]
        self._metrics.row(
            [_fmt(values.get(c, math.nan)) for c in EPISODE_COLUMNS] + (drawn if self.task_columns else []) + own
        )
        if self._tb is not None:
            for name in (*metrics.EPISODE, "epsilon"):
                self._tb.add_scalar(f"charts/{name}", values[name], episode)
            if math.isfinite(values["loss"]):
                self._tb.add_scalar("losses/td_loss", values["loss"], episode)

    def evaluation(self, report: dict[str, float]) -> None:
        """Append one greedy evaluation."""
        self._eval.row([_fmt(report.get(c, math.nan)) for c in EVAL_COLUMNS])
        if self._tb is not None:
            for name in metrics.HEADLINE:
                if name in report:
                    self._tb.add_scalar(f"eval/{name}", report[name], int(report["episode"]))
            self._tb.add_scalar("charts/wall_time", report["wall_time"], int(report["episode"]))
        self._eval.flush()
        self._metrics.flush()

    def sync(self, episode: int) -> dict[str, Any]:
        """Put every row written so far on disk; the logs' lengths and digests, for a checkpoint to hold."""
        lengths: dict[str, Any] = {"episode": episode, "sha256": {}}
        for name, log in zip(LOGS, (self._metrics, self._eval)):
            lengths[name], lengths["sha256"][name] = log.sync()
        if self._tb is not None:
            self._tb.flush()
        return lengths

    def close(self) -> None:
        """Close the logs (what was written stays)."""
        self._metrics.close()
        self._eval.close()
        if self._tb is not None:
            self._tb.close()

    def finish(
        self,
        evaluations: list[dict[str, float]],
        wall_time: float,
        visits: np.ndarray,
        episodes: int,
        ended_by: str = "episodes",
    ) -> None:
        """Close the logs and write the summary and the visit counts (the plots are drawn from these files).
        The summary says how many episodes ran and what ended them (``episodes``, ``minutes`` or ``stop``)."""
        self.close()
        atomic_save(self.folder / "visits.npy", lambda fh: np.save(fh, visits))
        summary: dict[str, Any] = {
            "wall_time": wall_time,
            "episodes": episodes,
            "ended_by": ended_by,
            "final": evaluations[-1] if evaluations else {},
        }
        atomic_write(self.folder / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())


def _fmt(value: float | int) -> str:
    if isinstance(value, int):
        return str(value)
    return "" if math.isnan(value) else f"{value:.6g}"


def load_config(folder: Path) -> RunConfig:
    """The resolved configuration of a run folder."""
    folder = require_run(folder)
    return config_mod.load(folder / "config.toml")


def require_run(folder: Path) -> Path:
    """``folder`` if it is a run folder, else a RunError saying what is missing."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunError(f"run folder {str(folder)!r} does not exist; train one with: dqtcp train --out {folder}")
    if not (folder / "config.toml").is_file():
        raise RunError(f"{str(folder)!r} is not a dqtcp run folder (no config.toml)")
    return folder


RUN_FILE_LIMIT = 4 * 2**30
"""Largest log a tool reads from a run folder (bytes); a run's metrics.csv grows about 1 kB an episode."""


def read_run_file(path: Path, limit: int = RUN_FILE_LIMIT) -> bytes:
    """The bytes of a file in a run folder, or a RunError if it is not a regular file below ``limit``."""
    try:
        return read_bytes(path, limit)
    except FileRefused as exc:
        raise RunError(f"{str(path)!r} {exc.reason}") from None


def read_csv(path: Path) -> dict[str, list[float]]:
    """A metrics CSV as columns of floats (empty cells are NaN). Only whole rows are read: a live run
    appends as it trains, and a reader must not take a half-written row for a number."""
    text = read_run_file(path).decode("utf-8", errors="replace")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(io.StringIO(text, newline="")))
    if not rows:
        return {}
    return {key: [float(r[key]) if r[key] != "" else math.nan for r in rows] for key in rows[0]}

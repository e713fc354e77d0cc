"""A run is a folder: its resolved config, per-episode metrics, evaluations, checkpoint and plots.

Every tool after training (``evaluate``, ``plot``, ...) reads only these files::

    config.toml     the resolved configuration, every value explicit
    metrics.csv     one row per training episode
    eval.csv        one row per greedy evaluation during training
    checkpoint.pt   weights, and while training the whole state to resume from (dqtcp.rundir.checkpoints)
    summary.json    the final evaluation, the oracle's optimum and the wall time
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
import io
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from dqtcp import config as config_mod
from dqtcp.config import TASK_KEYS, RunConfig
from dqtcp.errors import DqtcpError, RunError
from dqtcp.rundir.lock import LOCK_NAME, WriterLock, writing
from dqtcp.world import metrics
from dqtcp.world.scenario import Scenario

EPISODE_COLUMNS = ("episode", *metrics.EPISODE, "epsilon", "loss")
TEMPORARY_PREFIX = ".tmp-"
AGENT_COLUMNS = ("return", "blocked_moves", "epsilon", "loss")
EVAL_COLUMNS = ("episode", "wall_time", *metrics.EVALUATION, "kept_from")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


FILE_MODE = 0o666 & ~_umask()


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so no reader sees half a file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{TEMPORARY_PREFIX}{path.name}.")
    try:
        os.chmod(tmp, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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

    Only a folder dqtcp wrote goes: it must hold a run's ``config.toml``, nothing but a run's own
    files, and no live writer; and it is never the working directory or one above it.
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
    strangers = sorted(
        p.name
        for p in folder.iterdir()
        if not (p.name in RUN_FILES or p.name.startswith(TEMPORARY_PREFIX) or (p.name in RUN_FOLDERS and p.is_dir()))
    )
    if not (folder / "config.toml").is_file() or strangers:
        shown = ", ".join(strangers[:5]) + (", ..." if len(strangers) > 5 else "")
        why = f"it holds files a run does not write ({shown})" if strangers else "it has no config.toml"
        raise RunError(
            f"--force deletes only a dqtcp run folder, and {str(folder)!r} is not one: {why}; nothing was deleted"
        )
    try:
        config_mod.load(folder / "config.toml")
    except DqtcpError:
        raise RunError(
            f"--force deletes only a dqtcp run folder; {str(folder / 'config.toml')!r} is not a dqtcp config, "
            "so nothing was deleted"
        ) from None
    with writing(folder):  # refuses while another process trains into it
        shutil.rmtree(folder)


def remove_temporaries(folder: Path) -> None:
    """Delete what a write cut short by a crash left behind (the files it was replacing are whole)."""
    for pattern in (f"{TEMPORARY_PREFIX}*", f"{REPLAY_FOLDER}/{TEMPORARY_PREFIX}*"):
        for leftover in Path(folder).glob(pattern):
            leftover.unlink(missing_ok=True)


class RunWriter:
    """Writes a run folder while training goes on.

    ``resume_from`` holds the metrics files' lengths saved in a checkpoint: the files are cut back to
    them and appended to, so rows written after that checkpoint (and a half-written last row) go.
    """

    FILES = ("metrics.csv", "eval.csv")

    def __init__(self, folder: Path, config: RunConfig, resume_from: dict[str, int] | None = None) -> None:
        self.folder = Path(folder)
        self.config = config
        self.folder.mkdir(parents=True, exist_ok=True)
        if resume_from is None:
            atomic_write(self.folder / "config.toml", config.to_toml().encode())
            atomic_write(self.folder / PROVENANCE, (json.dumps(provenance(config), indent=2) + "\n").encode())
        else:
            for name in self.FILES:
                with (self.folder / name).open("r+b") as fh:
                    fh.truncate(int(resume_from[name]))
        mode = "w" if resume_from is None else "a"
        self._metrics = (self.folder / "metrics.csv").open(mode, newline="", encoding="utf-8")
        self._metrics_csv = csv.writer(self._metrics)
        self._eval = (self.folder / "eval.csv").open(mode, newline="", encoding="utf-8")
        self._eval_csv = csv.writer(self._eval)
        # Over a distribution of tasks a row has as many UAV columns as the largest team, empty beyond its own.
        self.n_uavs = config.max_uavs
        self.task_columns = [f"task/{key}" for key in TASK_KEYS] if config.tasks.active else []
        if resume_from is None:
            per_uav = [f"uav_{i}/{c}" for i in range(self.n_uavs) for c in AGENT_COLUMNS]
            self._metrics_csv.writerow([*EPISODE_COLUMNS, *self.task_columns, *per_uav])
            self._eval_csv.writerow(EVAL_COLUMNS)
        self._tb: Any = None
        if config.train.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                raise DqtcpError(
                    "train.tensorboard needs the tensorboard package: pip install 'dqtcp[tensorboard]'"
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
        self._metrics_csv.writerow(
            [_fmt(values.get(c, math.nan)) for c in EPISODE_COLUMNS] + (drawn if self.task_columns else []) + own
        )
        if self._tb is not None:
            for name in (*metrics.EPISODE, "epsilon"):
                self._tb.add_scalar(f"charts/{name}", values[name], episode)
            if math.isfinite(values["loss"]):
                self._tb.add_scalar("losses/td_loss", values["loss"], episode)

    def evaluation(self, report: dict[str, float]) -> None:
        """Append one greedy evaluation."""
        self._eval_csv.writerow([_fmt(report.get(c, math.nan)) for c in EVAL_COLUMNS])
        if self._tb is not None:
            for name in metrics.HEADLINE:
                if name in report:
                    self._tb.add_scalar(f"eval/{name}", report[name], int(report["episode"]))
            self._tb.add_scalar("charts/wall_time", report["wall_time"], int(report["episode"]))
        self._eval.flush()
        self._metrics.flush()

    def sync(self, episode: int) -> dict[str, int]:
        """Put every row written so far on disk; the files' lengths, for a checkpoint to hold."""
        lengths: dict[str, int] = {"episode": episode}
        for name, fh in zip(self.FILES, (self._metrics, self._eval)):
            fh.flush()
            os.fsync(fh.fileno())
            lengths[name] = os.fstat(fh.fileno()).st_size
        if self._tb is not None:
            self._tb.flush()
        return lengths

    def close(self) -> None:
        """Close the logs (what was written stays)."""
        self._metrics.close()
        self._eval.close()
        if self._tb is not None:
            self._tb.close()

    def finish(self, evaluations: list[dict[str, float]], wall_time: float, visits: np.ndarray) -> None:
        """Close the logs and write the summary and the visit counts (the plots are drawn from these files)."""
        self.close()
        np.save(self.folder / "visits.npy", visits)
        summary: dict[str, Any] = {"wall_time": wall_time, "final": evaluations[-1] if evaluations else {}}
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


def read_csv(path: Path) -> dict[str, list[float]]:
    """A metrics CSV as columns of floats (empty cells are NaN). Only whole rows are read: a live run
    appends as it trains, and a reader must not take a half-written row for a number."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(io.StringIO(text, newline="")))
    if not rows:
        return {}
    return {key: [float(r[key]) if r[key] != "" else math.nan for r in rows] for key in rows[0]}

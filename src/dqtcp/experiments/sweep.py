"""Sweeps: many runs from one file, over seeds, scenarios and learning parameters.

A sweep file is TOML::

    preset = "paper-single"            # the base: a preset, and/or
    config = "my.toml"                 # a config file (relative to the sweep file)
    seeds = [0, 1, 2]                  # train.seed of each trial (default [0])
    [set]                              # fixed for every trial, as --set would
    "train.episodes" = 400
    [grid]                             # every combination of these values, times every seed
    radius = [3.0, 4.0]
    "agent.lr" = [0.001, 0.0005]

Each trial is an ordinary run folder ``SWEEP/trials/NAME`` (so ``evaluate``, ``plot`` and ``render``
work on it), trained by a process pool (``local``) or by Ray tasks (``ray``). A trial is finished once
its final checkpoint is written; a rerun skips finished trials, resumes interrupted ones from their
last checkpoint, and retries failed ones only when asked. A lock per trial keeps two drivers from
writing one folder.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import itertools
import json
import os
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Literal

from dqtcp import config as config_mod
from dqtcp import settings
from dqtcp.config import RunConfig, toml_value
from dqtcp.errors import ConfigError, DqtcpError
from dqtcp.files import atomic_write
from dqtcp.learn.memory import check_memory
from dqtcp.rundir import checkpoints
from dqtcp.rundir.runs import read_run_file
from dqtcp.settings import tomllib

KEYS = ("preset", "config", "seeds", "set", "grid")
Backend = Literal["local", "ray"]


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep: its folder name, its settings and its resolved config."""

    name: str
    setting: dict[str, Any]
    """The grid's values for this trial, by key (without the seed)."""
    seed: int
    config: RunConfig

    @property
    def toml(self) -> str:
        return self.config.to_toml()


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A parsed and checked sweep: every trial's config is valid before any runs."""

    folder: Path
    source: str
    grid: dict[str, list[Any]]
    trials: tuple[Trial, ...]

    def trial_folder(self, trial: Trial) -> Path:
        return self.folder / "trials" / trial.name


@dataclasses.dataclass
class Outcome:
    """What became of one trial in one sweep run."""

    trial: str
    status: Literal["done", "skipped", "failed", "pending"]
    seconds: float = 0.0
    error: str = ""


def load(path: Path, out: Path | None = None) -> Sweep:
    """Read and check a sweep file; every trial's configuration is built here, so a bad value in any
    trial is refused (naming the trial) before the first one starts."""
    path = Path(path)
    if not path.exists():
        raise DqtcpError(f"sweep file {str(path)!r} does not exist")
    source = settings.read_text(path, "sweep file")
    try:
        data = tomllib.loads(source)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ConfigError(str(path), f"cannot be read as TOML: {exc or 'nested too deeply'}") from None
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ConfigError(unknown[0], f"no such key in a sweep file; it holds {', '.join(KEYS)}")
    preset = data.get("preset")
    if preset is not None and not isinstance(preset, str):
        raise ConfigError("preset", f"expected a preset name, got {preset!r}")
    base: Path | None = None
    if "config" in data:
        if not isinstance(data["config"], str):
            raise ConfigError("config", f"expected the path of a config file, got {data['config']!r}")
        base = (path.parent / data["config"]).resolve()
    seeds = data.get("seeds", [0])
    if not (isinstance(seeds, list) and seeds and all(isinstance(s, int) and s >= 0 for s in seeds)):
        raise ConfigError("seeds", f"expected a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError("seeds", f"lists a seed twice: {seeds}")
    fixed = _flat(data.get("set", {}), "set")
    grid = _flat(data.get("grid", {}), "grid")
    for key, values in grid.items():
        if not (isinstance(values, list) and values):
            raise ConfigError(f"grid.{key}", f"expected a non-empty list of values, got {values!r}")
        if len(set(map(repr, values))) != len(values):
            raise ConfigError(f"grid.{key}", f"lists a value twice: {values}")
    for key in (*fixed, *grid):
        if key in ("seed", "train.seed"):
            raise ConfigError(key, "seeds are given by the sweep's 'seeds' list")
    trials = []
    for combo in itertools.product(*grid.values()):
        setting = dict(zip(grid, combo))
        for seed in seeds:
            name = _name(setting, seed)
            overrides = [f"{k}={toml_value(v)}" for k, v in {**fixed, **setting}.items()] + [f"train.seed={seed}"]
            try:
                cfg = config_mod.load(base, preset=preset, overrides=overrides)
                check_memory(cfg)
            except ConfigError as exc:
                raise ConfigError(exc.key, f"{exc.problem} (trial {name})") from None
            trials.append(Trial(name=name, setting=setting, seed=seed, config=cfg))
    folder = Path(out) if out is not None else Path("sweeps") / path.stem
    sweep = Sweep(folder=folder, source=source, grid=grid, trials=tuple(trials))
    for trial in trials:
        started = sweep.trial_folder(trial) / "config.toml"
        if started.is_file() and settings.read_text(started, "trial config") != trial.toml:
            raise DqtcpError(
                f"trial {trial.name} in {str(folder)!r} was started with other settings than the sweep file now "
                "gives; restore the file, or delete that trial's folder to start it again"
            )
    return sweep


def _flat(table: Any, where: str) -> dict[str, Any]:
    """A table of --set-style keys; nested tables (``agent.lr = ...`` in TOML) become dotted keys."""
    if not isinstance(table, dict):
        raise ConfigError(where, "expected a table of settings")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update({f"{key}.{k}": v for k, v in _flat(value, f"{where}.{key}").items()})
        else:
            out[key] = value
    return out


NAME_BYTES = 200
"""The longest trial folder name: most file systems take 255 bytes, and a longer grid is shortened to
its start, a hash of the whole name and the seed (the settings are in the trial's config.toml)."""


def _name(setting: Mapping[str, Any], seed: int) -> str:
    parts = [f"{key.removeprefix('scenario.')}={_short(value)}" for key, value in setting.items()]
    name = ",".join([*parts, f"seed={seed}"])
    if len(name.encode()) <= NAME_BYTES:
        return name
    digest = hashlib.sha256(name.encode()).hexdigest()[:16]
    head = ",".join(parts).encode()[: NAME_BYTES - 40].decode(errors="ignore")
    return f"{head}...{digest},seed={seed}"


def _short(value: Any) -> str:
    text = json.dumps(value, separators=(",", ":")) if isinstance(value, list | dict) else str(value)
    return text.replace("/", "_").replace(" ", "")


def status(folder: Path) -> Literal["done", "failed", "partial", "new"]:
    """Where a trial's folder stands: finished, failed last time, started, or not begun."""
    if (folder / "summary.json").is_file() and _complete(folder):
        return "done"
    if (folder / ERROR_FILE).is_file():
        return "failed"
    return "partial" if folder.exists() else "new"


ERROR_FILE = "error.txt"


def _complete(folder: Path) -> bool:
    """The trial's checkpoint says its training finished (an unreadable one does not)."""
    if not (folder / checkpoints.NAME).is_file():
        return False
    try:
        return bool(checkpoints.load(folder / checkpoints.NAME).get("complete"))
    except DqtcpError:
        return False


def _finished_without_summary(folder: Path) -> bool:
    """A trial whose training finished but whose summary.json, which the sweep's report reads, is gone."""
    return not (folder / "summary.json").is_file() and _complete(folder)


def run_trial(folder: str, config_toml: str) -> dict[str, Any]:
    """Train (or resume) one trial in its folder; runs in a worker process, local or on Ray.

    Returns the outcome as plain data; a failure is written to the folder's ``error.txt`` as well.
    """
    from dqtcp.experiments.training import resume, train

    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with _locked(path / ".lock"):
        if status(path) == "done":
            return {"status": "skipped", "seconds": 0.0, "error": ""}
        (path / ERROR_FILE).unlink(missing_ok=True)
        try:
            if _finished_without_summary(path):  # the result is gone with its summary: train it again
                for entry in path.iterdir():
                    if entry.is_dir():
                        shutil.rmtree(entry)
                    elif entry.name != ".lock":
                        entry.unlink()
            if (path / "config.toml").is_file():
                resume(path, progress=False)
            else:
                train(config_mod.build(tomllib.loads(config_toml)), out=path, progress=False)
        except Exception as exc:  # a trial's failure is reported, not raised: the sweep goes on
            message = f"{type(exc).__name__}: {exc}"
            atomic_write(path / ERROR_FILE, (message + "\n\n" + traceback.format_exc()).encode())
            return {"status": "failed", "seconds": time.perf_counter() - start, "error": message}
    return {"status": "done", "seconds": time.perf_counter() - start, "error": ""}


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    with path.open("a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def run(
    sweep: Sweep,
    backend: Backend = "local",
    workers: int | None = None,
    address: str | None = None,
    retry: bool = False,
    report: Callable[[Outcome, int, int], None] | None = None,
) -> list[Outcome]:
    """Run every trial not yet finished (failed ones only with ``retry``); the outcomes, in trial order."""
    workers = workers if workers is not None else os.cpu_count() or 1
    if workers < 1:
        raise DqtcpError(f"--workers must be >= 1, got {workers}")
    sweep.folder.mkdir(parents=True, exist_ok=True)
    atomic_write(sweep.folder / "sweep.toml", sweep.source.encode())
    manifest = {
        "trials": [{"name": t.name, "seed": t.seed, "setting": t.setting} for t in sweep.trials],
        "grid": sweep.grid,
    }
    atomic_write(sweep.folder / "sweep.json", (json.dumps(manifest, indent=2) + "\n").encode())
    outcomes = {t.name: Outcome(t.name, "pending") for t in sweep.trials}
    todo = []
    for trial in sweep.trials:
        state = status(sweep.trial_folder(trial))
        if state == "done":
            outcomes[trial.name].status = "skipped"
        elif state == "failed" and not retry:
            error = read_run_file(sweep.trial_folder(trial) / ERROR_FILE).decode(errors="replace").splitlines()[0]
            outcomes[trial.name] = Outcome(trial.name, "failed", error=error)
        else:
            todo.append(trial)
    jobs = [(str(sweep.trial_folder(t)), t.toml, t.name) for t in todo]
    execute = _run_ray if backend == "ray" else _run_local
    for finished, (name, result) in enumerate(execute(jobs, workers, address), start=1):
        outcomes[name] = Outcome(name, result["status"], result["seconds"], result["error"])
        if report is not None:
            report(outcomes[name], finished, len(jobs))
    return [outcomes[t.name] for t in sweep.trials]


Job = tuple[str, str, str]


WORKER_DEATHS = 2
"""How many broken pools a trial may be caught in before it is reported failed: one death may be a
kill aimed elsewhere, a second in the same trial is likely its own (out of memory)."""


def _run_local(jobs: Sequence[Job], workers: int, address: str | None) -> Iterator[tuple[str, dict[str, Any]]]:
    """Run the jobs in a pool of processes. A worker that dies breaks the whole pool, and every trial
    then running is caught in it; those trials go on in a new pool from their last checkpoints (resume
    is exact), and only a trial caught WORKER_DEATHS times is reported failed, with what is true of it."""
    if address is not None:
        raise DqtcpError("--address joins a Ray cluster; use it with --backend ray")
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    queue, deaths = list(jobs), dict.fromkeys((name for *_, name in jobs), 0)
    while queue:
        broken: list[Job] = []
        with ProcessPoolExecutor(
            min(workers, len(queue)), mp_context=mp.get_context("spawn"), initializer=_worker_init
        ) as pool:
            futures: dict[Future[dict[str, Any]], Job] = {pool.submit(run_trial, job[0], job[1]): job for job in queue}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    job = futures[future]
                    try:
                        yield job[2], future.result()
                    except BrokenProcessPool:
                        broken.append(job)
                    except Exception as exc:
                        yield job[2], _died(f"{type(exc).__name__}: {exc}")
        queue = []
        for job in broken:
            deaths[job[2]] += 1
            if deaths[job[2]] >= WORKER_DEATHS:
                yield job[2], _died(f"its worker process died {deaths[job[2]]} times (killed, or out of memory)")
            else:
                queue.append(job)


def _died(why: str) -> dict[str, Any]:
    return {"status": "failed", "seconds": 0.0, "error": f"{why}; its folder keeps the last checkpoint"}


def _result(get: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """A trial's outcome, or a failure when its worker itself died (killed, out of memory)."""
    try:
        return get()
    except Exception as exc:
        return _died(f"its worker died ({type(exc).__name__}: {exc})")


def _worker_init() -> None:
    """Die with the driver (Linux), so a killed sweep leaves no trial running behind it."""
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _run_ray(jobs: Sequence[Job], workers: int, address: str | None) -> Iterator[tuple[str, dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise DqtcpError(
            "the ray backend needs Ray: pip install 'ray>=2.9' (from a clone: pip install -e '.[ray]' torch==2.13.0)"
        ) from None
    if not jobs:
        return
    started = not ray.is_initialized()
    if started:
        # A local Ray gets exactly ``workers`` CPUs; a cluster brings its own.
        ray.init(
            address=address,
            num_cpus=None if address else workers,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_trial)
        queue = list(jobs)
        running: dict[Any, str] = {}
        while queue or running:
            while queue and len(running) < workers:
                folder, toml, name = queue.pop(0)
                running[task.remote(folder, toml)] = name
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                yield running.pop(ref), _result(lambda: ray.get(ref))  # noqa: B023 (called at once)
    finally:
        if started:
            ray.shutdown()

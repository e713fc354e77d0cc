"""What the benchmark scripts share: where results go, a stopwatch, runs in a process pool, the written report."""

from __future__ import annotations

import dataclasses
import fcntl
import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).parent / "results"
"""Every benchmark writes its tables (Markdown, and JSON where a report is rebuilt from it) and pictures here."""
VALIDATION_SEED, TEST_SEED = 7, 2026
"""Held-out layouts: sweeps score settings on layouts of seed 7; the tables' test runs on those of seed 2026."""


def update_saved(path: Path, update: Callable[[Any], Any], default: Any, indent: int | None = 1) -> Any:
    """Read ``path``'s JSON (``default`` where there is none yet), pass it through ``update`` and write
    what it returns in its place, under an exclusive lock that a concurrent call waits for: a benchmark
    often runs as several processes at once, and each must add its runs to those another saved while it
    trained, not write over them. The file is replaced whole (never truncated in place)."""
    with path.with_name(path.name + ".lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = update(json.loads(path.read_text()) if path.is_file() else default)
        fresh = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        fresh.write_text(json.dumps(data, indent=indent) + ("\n" if indent is not None else ""))
        os.replace(fresh, path)
    return data


@dataclasses.dataclass
class Stopwatch:
    """Wall and CPU seconds since it was made: on a shared machine the two tell load from work."""

    wall0: float = dataclasses.field(default_factory=time.perf_counter)
    cpu0: float = dataclasses.field(default_factory=time.process_time)

    @property
    def wall(self) -> float:
        return time.perf_counter() - self.wall0

    @property
    def cpu(self) -> float:
        """CPU seconds of this process (pool workers count their own)."""
        return time.process_time() - self.cpu0


def run_jobs(
    fn: Callable[[Any], dict[str, object]],
    jobs: Sequence[Any],
    workers: int,
    describe: Callable[[dict[str, object]], str],
) -> list[dict[str, object]]:
    """Run ``fn`` on every job, ``workers`` at a time in fresh processes, printing a line per result."""
    rows: list[dict[str, object]] = []
    with mp.get_context("spawn").Pool(workers) as pool:
        for row in pool.imap_unordered(fn, jobs):
            rows.append(row)
            print(f"[{len(rows)}/{len(jobs)}] {describe(row)}", flush=True)
    return rows


def write_report(
    path: Path, header: str, table: str, per_seed_columns: Sequence[str], per_seed_rows: Sequence[Sequence[object]]
) -> str:
    """Write the Markdown report (header, summary table, then one row per run) and return it."""
    head = "| " + " | ".join(per_seed_columns) + " |\n|" + "---|" * len(per_seed_columns) + "\n"
    body = "\n".join("| " + " | ".join(str(v) for v in row) + " |" for row in per_seed_rows)
    text = f"{header}\n\n{table}\n\n## Per run\n\n{head}{body}\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
    return text


def interval(values: Sequence[float], digits: int = 3) -> str:
    """'mean ± half-width of its 95% Student-t interval' over seeds (the mean alone for one value)."""
    from dqtcp.world.metrics import mean_interval

    mean, half = mean_interval(values)
    return f"{mean:.{digits}f}" if math.isnan(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def iqm(strata: Sequence[Sequence[float]], resamples: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """The interquartile mean of every score and its 95% stratified bootstrap interval, as ``rliable``
    computes them (Agarwal et al., 2021): runs are resampled with replacement within each stratum (a task,
    a rung), and the IQM (the mean of the middle half, ``scipy.stats.trim_mean(..., 0.25)``) is taken over
    all of them; percentile intervals. One score gives no interval (nan)."""
    import numpy as np
    from scipy import stats

    groups = [np.asarray(g, dtype=np.float64) for g in strata if len(g)]
    point = float(stats.trim_mean(np.concatenate(groups), 0.25))
    varied = [g for g in groups if len(g) > 1]  # a stratum of one run is the same in every resample
    if not varied:
        return point, float("nan"), float("nan")
    fixed = np.concatenate([g for g in groups if len(g) == 1] or [np.empty(0)])

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        every = (*samples, np.broadcast_to(fixed, (*samples[0].shape[:-1], fixed.size)))
        return np.asarray(stats.trim_mean(np.concatenate(every, axis=axis), 0.25, axis=axis))

    found = stats.bootstrap(
        varied, statistic, n_resamples=resamples, method="percentile", vectorized=True, rng=np.random.default_rng(seed)
    )
    return point, float(found.confidence_interval.low), float(found.confidence_interval.high)


def iqm_text(strata: Sequence[Sequence[float]], digits: int = 3) -> str:
    """'IQM [low, high]' of :func:`iqm` (the IQM alone where there is no interval)."""
    point, low, high = iqm(strata)
    return f"{point:.{digits}f}" if math.isnan(low) else f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


Rate = tuple[float, float]
"""Steps per wall second and per CPU second."""


def best_rates(
    sizes: Sequence[int], repeats: int, timers: Callable[[int], tuple[Callable[[], Rate], Callable[[], Rate]]]
) -> list[tuple[int, Rate, Rate]]:
    """For each batch size, the best of ``repeats`` rates of two implementations (``timers(size)`` gives a
    timing call for each), timed in turn so that a load on the machine hits both alike."""
    rows = []
    for size in sizes:
        ours, theirs = timers(size)
        runs = [(ours(), theirs()) for _ in range(repeats)]
        rows.append((size, max(r[0] for r in runs), max(r[1] for r in runs)))
        print(size, rows[-1][1:], flush=True)
    return rows


def rates_table(unit: str, ours: str, theirs: str, rows: Sequence[tuple[int, Rate, Rate]]) -> str:
    """A Markdown table of two implementations' rates per batch size, with the speed-up in wall time."""
    lines = [
        f"| {unit} | {ours} steps/s | per CPU-s | {theirs} steps/s | per CPU-s | speed-up |",
        "|---|---|---|---|---|---|",
    ]
    for n, (bw, bc), (sw, sc) in rows:
        lines.append(f"| {n:,} | {bw:,.0f} | {bc:,.0f} | {sw:,.0f} | {sc:,.0f} | {bw / sw:.0f}x |")
    return "\n".join(lines)


def sized(base: Any, n: int, k: int, m: int, size: int, steps: int) -> Any:
    """``base`` with n UAVs, k, m targets on a size x size grid and episodes of ``steps``, the base at the
    grid's centre: one rung of a ladder of team sizes."""
    return base.replace(
        n_uavs=n, k=k, n_targets=m, width=size, height=size, max_steps=steps, base=(size // 2, size // 2)
    )


def read_tables(path: Path) -> list[tuple[str, list[str], list[list[str]]]]:
    """Every table of a results page: the heading above it, its header cells and its rows' cells, as
    written; so a figure can be drawn again from the page it illustrates, without measuring again."""
    tables: list[tuple[str, list[str], list[list[str]]]] = []
    heading, lines = "", path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        elif line.startswith("|") and i + 1 < len(lines) and lines[i + 1].strip().startswith("|---"):
            header = [c.strip() for c in line.strip("|").split("|")]
            rows = []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            tables.append((heading, header, rows))
            continue
        i += 1
    return tables

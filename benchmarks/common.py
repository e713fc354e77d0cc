"""What the benchmark scripts share: runs in a process pool with progress, and the written report."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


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

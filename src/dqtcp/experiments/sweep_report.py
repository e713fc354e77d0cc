"""A sweep's results in one table and one figure: each setting's final metrics over its seeds.

Reads only the sweep folder (``sweep.json`` and each trial's ``summary.json``), so it works while a
sweep is still running (on the trials finished so far) and long after.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dqtcp.errors import RunError
from dqtcp.files import atomic_write
from dqtcp.rundir.runs import read_run_file
from dqtcp.world.metrics import BY_NAME, HEADLINE, mean_interval

METRICS = HEADLINE


def collect(folder: Path) -> tuple[dict[str, list[Any]], list[dict[str, Any]]]:
    """The sweep's grid and one row per setting: its values, seeds finished, and each metric's mean and
    95% interval over those seeds."""
    folder = Path(folder)
    if not (folder / "sweep.json").exists():
        raise RunError(f"{str(folder)!r} is not a sweep folder (no sweep.json); start one with: dqtcp sweep FILE")
    manifest = json.loads(read_run_file(folder / "sweep.json"))
    groups: dict[str, dict[str, Any]] = {}
    for trial in manifest["trials"]:
        key = json.dumps(trial["setting"], sort_keys=True)
        group = groups.setdefault(key, {"setting": trial["setting"], "seeds": 0, "trials": 0, "finals": []})
        group["trials"] += 1
        summary = folder / "trials" / trial["name"] / "summary.json"
        if summary.is_file():
            group["seeds"] += 1
            group["finals"].append(json.loads(read_run_file(summary))["final"])
    rows = []
    for group in groups.values():
        row: dict[str, Any] = {**group["setting"], "seeds": f"{group['seeds']}/{group['trials']}"}
        for metric in METRICS:
            values = [f[metric] for f in group["finals"] if metric in f]
            if values:
                row[metric], row[f"{metric}_ci95"] = mean_interval(values)
        rows.append(row)
    return manifest["grid"], rows


def write(folder: Path, out: Path | None = None) -> list[Path]:
    """Write ``report.md``, ``report.csv`` and ``sweep.png`` (the first grid key on the x axis, one line
    per value of the others); the paths written."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder
    out.mkdir(parents=True, exist_ok=True)
    grid, rows = collect(folder)
    metrics = [m for m in METRICS if any(m in r for r in rows)]
    columns = [*grid, "seeds", *metrics]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = [str(row[k]) for k in (*grid, "seeds")]
        cells += [_pm(row.get(m), row.get(f"{m}_ci95")) for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    atomic_write(out / "report.md", (f"# Sweep {folder.name}: mean ± 95% interval over seeds\n\n{table}\n").encode())
    text = io.StringIO()
    writer = csv.writer(text)
    flat = [*grid, "seeds", *(c for m in metrics for c in (m, f"{m}_ci95"))]
    writer.writerow(flat)
    writer.writerows([[row.get(c, "") for c in flat] for row in rows])
    atomic_write(out / "report.csv", text.getvalue().encode())
    paths = [out / "report.md", out / "report.csv"]
    if rows and any(m in r for r in rows for m in metrics):
        paths.append(_plot(grid, rows, metrics, out / "sweep.png"))
    return paths


def table(folder: Path) -> str:
    """The Markdown table of ``report.md``, for printing."""
    return (Path(folder) / "report.md").read_text(encoding="utf-8").split("\n\n", 1)[1]


def _pm(mean: float | None, half: float | None) -> str:
    if mean is None:
        return ""
    if half is None or math.isnan(half):
        return f"{mean:.3g}"
    return f"{mean:.3g} ± {half:.2g}" if half > 1e-9 * max(1.0, abs(mean)) else f"{mean:.3g} ± 0"


def _plot(grid: dict[str, list[Any]], rows: list[dict[str, Any]], metrics: list[str], path: Path) -> Path:
    import matplotlib.pyplot as plt

    keys = list(grid)
    x_key = next((k for k in keys if all(isinstance(v, int | float) for v in grid[k])), keys[0] if keys else None)
    others = [k for k in keys if k != x_key]
    shown = [m for m in ("optimality", "k_coverage_ratio", "k_coverage", "return") if m in metrics][:2]
    fig, axes = plt.subplots(1, len(shown), figsize=(5 * len(shown), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], shown):
        lines: dict[str, list[dict[str, Any]]] = {}
        for row in rows:
            if metric in row:
                lines.setdefault(", ".join(f"{k}={row[k]}" for k in others), []).append(row)
        for label, members in lines.items():
            members.sort(key=lambda r: r[x_key] if x_key is not None else 0)
            xs = [str(r[x_key]) if x_key is not None else "all" for r in members]
            if x_key is not None and all(isinstance(r[x_key], int | float) for r in members):
                xs = [r[x_key] for r in members]
            err = np.array([0.0 if math.isnan(r[f"{metric}_ci95"]) else r[f"{metric}_ci95"] for r in members])
            means = np.array([r[metric] for r in members])
            low, high = means - err, means + err
            lo, hi = BY_NAME[metric].bounds  # an interval of a share is drawn within [0, 1]
            low, high = np.clip(low, lo, hi), np.clip(high, lo, hi)
            yerr = np.vstack([means - low, high - means])
            ax.errorbar(xs, means, yerr=yerr, marker="o", capsize=3, label=label or None)
        ax.set(xlabel=x_key or "", ylabel=metric.replace("_", " "), title=f"final {metric.replace('_', ' ')}")
        lo, hi = BY_NAME[metric].bounds
        if math.isfinite(hi):
            ax.set_ylim(lo if math.isfinite(lo) else 0.0, hi + 0.05)
        if others:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("mean and 95% interval over seeds", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

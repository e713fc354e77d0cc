"""The paper's figures from a run folder: return per episode (Fig. 5), k-coverage achievement (Fig. 6)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dqtcp import oracle
from dqtcp.runs import load_config, read_csv


def moving_average(values: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    if len(values) == 0:
        return values
    csum = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def run_optimum(folder: Path) -> float | None:
    """The oracle's optimal return for a run's layout (its mean over evaluations for random layouts)."""
    config = load_config(folder)
    if config.scenario.n_uavs != 1:
        return None
    if config.scenario.layout != "random":
        return oracle.optimal_return(config.scenario)
    summary = Path(folder) / "summary.json"
    if summary.is_file():
        value = json.loads(summary.read_text()).get("final", {}).get("optimum")
        return float(value) if value is not None else None
    return None


def run_k_max(folder: Path) -> float | None:
    """The largest fraction of targets the run's UAVs can k-cover at once (mean over layouts if random)."""
    config = load_config(folder)
    if config.scenario.layout != "random":
        return oracle.best_placement(config.scenario, objective="k_coverage").k_fraction
    summary = Path(folder) / "summary.json"
    if summary.is_file():
        value = json.loads(summary.read_text()).get("final", {}).get("k_coverage_max")
        return float(value) if value is not None else None
    return None


def plot_run(folder: Path, fmt: str = "png") -> list[Path]:
    """Write ``reward.png`` and ``kcoverage.png`` into a run folder; return their paths."""
    import matplotlib

    matplotlib.use("Agg")

    folder = Path(folder)
    config = load_config(folder)
    columns = read_csv(folder / "metrics.csv")
    if not columns:
        return []
    episode = np.asarray(columns["episode"])
    window = max(10, len(episode) // 50)
    written = []

    optimum = run_optimum(folder)
    line = (optimum, f"oracle optimum ({optimum:g})") if optimum is not None and math.isfinite(optimum) else None
    title = f"{config.preset}, seed {config.train.seed}"
    evals = read_csv(folder / "eval.csv") if (folder / "eval.csv").is_file() else {}
    eval_x = np.asarray(evals.get("episode", []))
    k_max = run_k_max(folder)
    k_line = (100 * k_max, f"oracle maximum ({100 * k_max:.0f}%)") if k_max is not None else None
    written.append(
        _curve(
            episode,
            np.asarray(columns["return"]),
            window,
            folder / f"reward.{fmt}",
            label="return per episode",
            ylabel="return (sum of team rewards)",
            title=f"Reward per episode: {title}",
            colours=("#9ab", "#136"),
            line=line,
            points=(eval_x, np.asarray(evals.get("return", []))),
        )
    )
    written.append(
        _curve(
            episode,
            100 * np.asarray(columns["k_coverage"]),
            window,
            folder / f"kcoverage.{fmt}",
            label="k-coverage at the last step",
            ylabel=f"k-coverage achievement (%), k = {config.scenario.k}",
            title=f"k-coverage achievement: {title}",
            colours=("#9b9", "#263"),
            ylim=(-2, 102),
            line=k_line,
            points=(eval_x, 100 * np.asarray(evals.get("k_coverage", []))),
        )
    )
    return written


def _curve(
    episode: NDArray[np.float64],
    values: NDArray[np.float64],
    window: int,
    path: Path,
    *,
    label: str,
    ylabel: str,
    title: str,
    colours: tuple[str, str],
    line: tuple[float, str] | None = None,
    ylim: tuple[float, float] | None = None,
    points: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Path:
    """One per-episode curve with its moving average (and a reference line), saved to ``path``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot(episode, values, color=colours[0], lw=0.6, alpha=0.6, label=label)
    ax.plot(episode, moving_average(values, window), color=colours[1], lw=1.8, label=f"moving average ({window})")
    if points is not None and len(points[0]):
        ax.plot(*points, "o", color="#e80", ms=3.5, label="greedy policy (evaluation)")
    if line is not None:
        ax.axhline(line[0], color="#c33", ls="--", lw=1.2, label=line[1])
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path

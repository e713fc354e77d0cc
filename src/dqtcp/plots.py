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


def plot_run(folder: Path, fmt: str = "png") -> list[Path]:
    """Write ``reward.png`` and ``kcoverage.png`` into a run folder; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    config = load_config(folder)
    columns = read_csv(folder / "metrics.csv")
    if not columns:
        return []
    episode = np.asarray(columns["episode"])
    window = max(10, len(episode) // 50)
    written = []

    returns = np.asarray(columns["return"])
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot(episode, returns, color="#9ab", lw=0.6, alpha=0.6, label="return per episode")
    ax.plot(episode, moving_average(returns, window), color="#136", lw=1.8, label=f"moving average ({window})")
    optimum = run_optimum(folder)
    if optimum is not None and math.isfinite(optimum):
        ax.axhline(optimum, color="#c33", ls="--", lw=1.2, label=f"oracle optimum ({optimum:g})")
    ax.set_xlabel("episode")
    ax.set_ylabel("return (sum of team rewards)")
    ax.set_title(f"Reward per episode: {config.preset}, seed {config.train.seed}")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = folder / f"reward.{fmt}"
    fig.savefig(path)
    plt.close(fig)
    written.append(path)

    kcov = 100 * np.asarray(columns["k_coverage"])
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot(episode, kcov, color="#9b9", lw=0.6, alpha=0.6, label="k-coverage at the last step")
    ax.plot(episode, moving_average(kcov, window), color="#263", lw=1.8, label=f"moving average ({window})")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"k-coverage achievement (%), k = {config.scenario.k}")
    ax.set_title(f"k-coverage achievement: {config.preset}, seed {config.train.seed}")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = folder / f"kcoverage.{fmt}"
    fig.savefig(path)
    plt.close(fig)
    written.append(path)
    return written

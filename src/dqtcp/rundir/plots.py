"""The paper's figures from a run folder: return per episode (Fig. 5), k-coverage achievement (Fig. 6)."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dqtcp.config import RunConfig
from dqtcp.errors import RunError
from dqtcp.files import atomic_save
from dqtcp.rundir.runs import load_config, read_csv, read_run_file
from dqtcp.world.layouts import fixed_layout


def moving_average(values: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    if len(values) == 0:
        return values
    csum = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def _final(folder: Path, key: str) -> float | None:
    """``key`` of the run's final evaluation, from its summary; None before the run has one."""
    summary = Path(folder) / "summary.json"
    if not summary.is_file():
        return None
    value = json.loads(read_run_file(summary)).get("final", {}).get(key)
    return float(value) if value is not None else None


def recorded(folders: list[Path], key: str) -> float | None:
    """The mean over runs of ``key`` of their final evaluations (None unless every run recorded it)."""
    values = [_final(f, key) for f in folders]
    if any(v is None or not math.isfinite(v) for v in values):
        return None
    return float(np.mean(values))  # type: ignore[arg-type]


def _reward_line(folders: list[Path], solved: Mapping[str, float | bool]) -> tuple[float, str] | None:
    optimum = recorded(folders, "optimum") if load_config(folders[0]).scenario.n_uavs == 1 else None
    if optimum is None and "optimum" in solved:
        optimum = float(solved["optimum"])
    if optimum is not None:
        return optimum, f"oracle optimum ({optimum:g})"
    if "bound" in solved:
        value = float(solved["bound"])
        return value, f"bound: the best placement every step ({value:g})"
    return None


def _k_lines(folders: list[Path], steps: int, solved: Mapping[str, float | bool]) -> list[tuple[float, str]]:
    """Fig. 6's limits: the most any one step can k-cover, and (when solved) the most a team reaches at
    the end, which takes a program of its own."""
    k_max = recorded(folders, "k_coverage_max")
    if k_max is None and "k_max" in solved:
        k_max = float(solved["k_max"])
    if k_max is None:
        return []
    static = 100 * k_max
    if "reachable" not in solved:
        return [(static, f"oracle maximum at any one step ({static:.0f}%)")]
    value, proven = 100 * float(solved["reachable"]), bool(solved["reachable_proven"])
    if proven and abs(value - static) < 1e-9:
        return [(static, f"oracle maximum, reachable at step {steps} ({static:.0f}%)")]
    reached = (
        f"reachable at step {steps} ({value:.0f}%)" if proven else f"reachable at step {steps}: at most {value:.0f}%"
    )
    return [(static, f"oracle maximum at any one step ({static:.0f}%)"), (value, reached)]


def check_comparable(folders: list[Path], configs: list[RunConfig]) -> None:
    """A RunError unless the runs differ only in their seeds (what a mean over seeds means); a warning
    for repeated seeds, whose band would be no interval at all."""
    first = configs[0]
    for folder, cfg in zip(folders[1:], configs[1:]):
        for section in ("scenario", "agent"):
            a, b = getattr(first, section), getattr(cfg, section)
            diff = [f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)]
            if diff:
                raise RunError(
                    f"{str(folder)!r} and {str(folders[0])!r} differ in {section}.{diff[0]}; "
                    "dqtcp plot averages seeds of one setting only"
                )
        if (cfg.train.learner, cfg.train.episodes) != (first.train.learner, first.train.episodes):
            raise RunError(
                f"{str(folder)!r} and {str(folders[0])!r} differ in their learner or episodes; "
                "dqtcp plot averages seeds of one setting only"
            )
    seeds = [c.train.seed for c in configs]
    if len(set(seeds)) < len(seeds):
        warnings.warn(f"runs share seeds ({sorted(seeds)}): the band over them understates the spread", stacklevel=2)


def plot_runs(
    folders: list[Path], out: Path, fmt: str = "png", solved: Mapping[str, float | bool] | None = None
) -> list[Path]:
    """Write ``reward``, ``kcoverage`` and ``heatmap`` figures for one run or several seeds into ``out``.

    One run: each episode, its moving average, the greedy evaluations and the oracle's line. Several
    runs: the mean of their moving averages with a 95% confidence band (Student's t over the runs).
    The oracle lines are those the runs recorded, and ``solved`` adds what the oracle solved for where
    they did not (:func:`dqtcp.judge.plot_lines.solved_values`, which ``dqtcp plot`` passes; the end of
    training passes none, so no program runs that the user did not ask for).
    """
    import matplotlib

    matplotlib.use("Agg")

    folders = [Path(f) for f in folders]
    configs = [load_config(f) for f in folders]
    check_comparable(folders, configs)
    columns = [read_csv(f / "metrics.csv") for f in folders]
    if not all(columns):
        empty = next(f for f, c in zip(folders, columns) if not c)
        raise RunError(f"run folder {str(empty)!r} has no training episodes in metrics.csv")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    length = min(len(c["episode"]) for c in columns)
    episode = np.asarray(columns[0]["episode"][:length])
    window = max(10, length // 50)
    config = configs[0]
    several = len(folders) > 1
    title = f"{config.preset}, {len(folders)} runs" if several else f"{config.preset}, seed {config.train.seed}"
    solved = solved or {}
    line = _reward_line(folders, solved)
    k_lines = _k_lines(folders, config.scenario.max_steps, solved)
    evals = _evaluations(folders)
    eval_x = np.asarray(evals.get("episode", []))

    def series(key: str, scale: float = 1.0) -> NDArray[np.float64]:
        return scale * np.array([c[key][:length] for c in columns])

    written = [
        _curve(
            episode,
            series("return"),
            window,
            out / f"reward.{fmt}",
            label="return per episode",
            ylabel="return (sum of team rewards)",
            title=f"Reward per episode: {title}",
            colours=("#9ab", "#136"),
            lines=[] if line is None else [line],
            points=(eval_x, np.asarray(evals.get("return", []))),
        ),
        _curve(
            episode,
            series("k_coverage", 100.0),
            window,
            out / f"kcoverage.{fmt}",
            label="k-coverage at the last step",
            ylabel=f"k-coverage achievement (%), k = {config.scenario.k}",
            title=f"k-coverage achievement: {title}",
            colours=("#9b9", "#263"),
            ylim=(-2, 102),
            clip=(0.0, 100.0),
            lines=k_lines,
            points=(eval_x, 100 * np.asarray(evals.get("k_coverage", []))),
        ),
    ]
    heat = _heatmap(folders, out / f"heatmap.{fmt}", title)
    if heat is not None:
        written.append(heat)
    return written


def _evaluations(folders: list[Path]) -> dict[str, NDArray[np.float64]]:
    """The greedy evaluations of one run (all its rows), or their mean over runs at the episodes every
    run evaluated (a run's first evaluation at an episode: the row keep_best adds at the end repeats
    the last one's episode with the kept weights, which differ from run to run)."""
    if len(folders) == 1:
        one = folders[0] / "eval.csv"
        return {k: np.asarray(v) for k, v in read_csv(one).items()} if one.is_file() else {}
    tables: list[dict[str, NDArray[np.float64]]] = []
    for folder in folders:
        if not (folder / "eval.csv").is_file():
            return {}
        rows_read = read_csv(folder / "eval.csv")
        if not rows_read:
            return {}
        _, first = np.unique(np.asarray(rows_read["episode"]), return_index=True)
        tables.append({key: np.asarray(values)[np.sort(first)] for key, values in rows_read.items()})
    if not tables:
        return {}
    shared = tables[0]["episode"]
    for other in tables[1:]:
        shared = np.intersect1d(shared, other["episode"])
    keys = [k for k in tables[0] if all(k in t for t in tables)]
    rows = [np.isin(t["episode"], shared) for t in tables]
    return {k: np.mean([t[k][r] for t, r in zip(tables, rows)], axis=0) for k in keys}


def _heatmap(folders: list[Path], path: Path, title: str) -> Path | None:
    """Where the UAVs spent their time during training (summed over runs), with the targets drawn in."""
    import matplotlib.pyplot as plt

    counts = [
        np.load(io.BytesIO(read_run_file(f / "visits.npy")), allow_pickle=False)
        for f in folders
        if (f / "visits.npy").is_file()
    ]
    if not counts:
        return None
    visits = np.sum(counts, axis=0).astype(np.float64)
    config = load_config(folders[0])
    fig, ax = plt.subplots(figsize=(5.6, 5), dpi=110)
    image = ax.imshow(np.log1p(visits.T), origin="lower", cmap="magma")
    fig.colorbar(image, ax=ax, label="log(1 + UAV-steps on the cell)")
    if config.scenario.layout != "random":
        targets = fixed_layout(config.scenario)
        ax.scatter(
            targets[:, 0], targets[:, 1], marker="s", s=40, facecolor="none", edgecolor="#3c3", lw=1.5, label="targets"
        )
        ax.legend(loc="upper right", fontsize=8)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("x (cell)")
    ax.set_ylabel("y (cell)")
    ax.set_title(f"Where the UAVs flew: {title}")
    fig.tight_layout()
    atomic_save(path, lambda fh: fig.savefig(fh, format=Path(path).suffix[1:]))
    plt.close(fig)
    return path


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
    lines: Sequence[tuple[float, str]] = (),
    ylim: tuple[float, float] | None = None,
    clip: tuple[float, float] | None = None,
    points: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Path:
    """One per-episode curve with its moving average (and reference lines), saved to ``path``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    values = np.atleast_2d(values)
    if len(values) == 1:
        ax.plot(episode, values[0], color=colours[0], lw=0.6, alpha=0.6, label=label)
        ax.plot(
            episode, moving_average(values[0], window), color=colours[1], lw=1.8, label=f"moving average ({window})"
        )
    else:
        from scipy import stats

        smooth = np.array([moving_average(v, window) for v in values])
        mean = smooth.mean(0)
        half = stats.t.ppf(0.975, len(values) - 1) * smooth.std(0, ddof=1) / np.sqrt(len(values))
        low, high = mean - half, mean + half
        if clip is not None:  # the interval of a share stays within what a share can be
            low, high = np.clip(low, *clip), np.clip(high, *clip)
        ax.fill_between(episode, low, high, color=colours[0], alpha=0.5, lw=0, label="95% interval over runs")
        ax.plot(episode, mean, color=colours[1], lw=1.8, label=f"mean of moving averages ({window})")
    if points is not None and len(points[0]):
        several = "mean over runs, " if len(values) > 1 else ""
        ax.plot(*points, "o", color="#e80", ms=3.5, label=f"greedy policy ({several}evaluation)")
    for (value, text), style in zip(lines, ("--", ":")):
        ax.axhline(value, color="#c33" if style == "--" else "#63a", ls=style, lw=1.2, label=text)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_save(path, lambda fh: fig.savefig(fh, format=Path(path).suffix[1:]))
    plt.close(fig)
    return path

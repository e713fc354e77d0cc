"""Judging a policy on layouts it never saw: held-out draws, a user's own layouts, and their scores.

The held-out layouts are a fixed share of all layouts (``scenario.holdout``, see
:func:`dqtcp.world.is_heldout`) that random-layout training never draws, so no seed can make the two
sets meet. Each layout is scored against its own oracle: the optimality score with one UAV, the
k-coverage achievement against the oracle's maximum with several.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import ConfigError
from dqtcp.files import atomic_save
from dqtcp.judge.evaluate import Episodes, run_episodes
from dqtcp.policies.protocol import Policy
from dqtcp.settings import parse_toml, read_text
from dqtcp.world.layouts import draw_targets
from dqtcp.world.metrics import mean_interval
from dqtcp.world.scenario import Scenario


def heldout_layouts(scenario: Scenario, count: int, seed: int) -> NDArray[np.int64]:
    """``count`` held-out layouts (count, m, 2), the same for the same seed."""
    return draw_targets(scenario, np.random.default_rng(seed), count, pool="heldout")


MAX_LAYOUTS = 100_000
"""Most layouts one evaluation takes, from a file or drawn (``--count``)."""


def read_layouts(path: Path, scenario: Scenario) -> NDArray[np.int64]:
    """Layouts from a file: TOML ``layouts = [[[x, y], ...], ...]`` or the same list as JSON."""
    path = Path(path)
    text = read_text(path, "layouts file")
    try:
        data: Any = parse_toml(text, str(path))["layouts"] if path.suffix == ".toml" else json.loads(text)
    except RecursionError:
        raise ConfigError(str(path), "is nested too deeply to read") from None
    except (KeyError, ValueError) as exc:
        raise ConfigError(str(path), f"expected a list of layouts, each a list of [x, y] cells ({exc})") from None
    if not isinstance(data, list) or not data:
        raise ConfigError(str(path), "expected a non-empty list of layouts")
    if len(data) > MAX_LAYOUTS:
        raise ConfigError(str(path), f"holds {len(data)} layouts; at most {MAX_LAYOUTS} are evaluated at once")
    starts = set(scenario.start_cells)
    for i, layout in enumerate(data):
        where = f"{path.name}: layout {i}"
        ok = isinstance(layout, list) and all(
            isinstance(c, list) and len(c) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in c)
            for c in layout
        )
        if not ok:
            raise ConfigError(where, "expected a list of [x, y] integer cells")
        if len(layout) != scenario.n_targets:
            raise ConfigError(
                where, f"has {len(layout)} targets; the run's network was trained for {scenario.n_targets}"
            )
        cells = [tuple(c) for c in layout]
        if len(set(cells)) != len(cells):
            raise ConfigError(where, "lists a cell twice")
        for cell in cells:
            if not scenario.in_grid(cell) or cell in starts:
                raise ConfigError(where, f"target {list(cell)} lies outside the grid or on a UAV start cell")
    return np.array(data, dtype=np.int64)


def run(
    scenario: Scenario,
    policy: Policy,
    layouts: NDArray[np.int64],
    seed: int = 0,
    team_oracle: float | None = None,
    progress: bool = False,
) -> Episodes:
    """One episode of ``policy`` on each layout, with each layout's oracle (and, given ``team_oracle``
    seconds per program, the team's episode optima)."""
    return run_episodes(
        scenario.replace(layout="random"),
        policy,
        len(layouts),
        seed=seed,
        layouts=layouts,
        team_oracle=team_oracle,
        progress=progress,
    )


def scores(episodes: Episodes) -> tuple[str, NDArray[np.float64]]:
    """Each layout's score and its name: optimality (one UAV) or k-coverage achievement (several)."""
    if episodes.optimality is not None:
        return "optimality", episodes.optimality
    ratio = episodes.k_coverage_ratio
    assert ratio is not None
    return "k_coverage_ratio", ratio


def summarize(values: NDArray[np.float64]) -> dict[str, float]:
    """Mean (with its standard deviation and 95% interval), median, 5th percentile and the share of
    layouts at >= 99% of their oracle."""
    return {
        "layouts": float(values.size),
        "mean": float(values.mean()),
        "std": float(values.std(ddof=1)) if values.size > 1 else math.nan,
        "ci95": mean_interval(values)[1],
        "median": float(np.median(values)),
        "p5": float(np.percentile(values, 5)),
        "at_least_0.99": float((values >= 0.99 - 1e-9).mean()),
    }


def histogram(values: NDArray[np.float64], name: str, path: Path, title: str) -> Path:
    """A histogram of the layouts' scores with the mean and the 0.99 line."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.hist(np.clip(values, -0.2, 1.0), bins=np.linspace(-0.2, 1.0, 49).tolist(), color="tab:blue")
    ax.axvline(values.mean(), color="black", linestyle="--", label=f"mean {values.mean():.3f}")
    ax.axvline(0.99, color="tab:green", linestyle=":", label=f"0.99: {(values >= 0.99 - 1e-9).mean():.0%} of layouts")
    ax.set(xlabel=name.replace("_", " "), ylabel="layouts", title=title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(path, lambda fh: fig.savefig(fh, format=Path(path).suffix[1:], dpi=120))
    plt.close(fig)
    return path

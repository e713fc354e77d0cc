"""The metric vocabulary: every number dqtcp reports, once, with what it means.

The engine measures the episode metrics; evaluation adds the judged ones, which need an oracle. The
training log (``metrics.csv``), the evaluation log (``eval.csv``), TensorBoard, the CLI's table and the
sweep report all take their columns from here. docs/semantics.md gives the formulas.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class Metric:
    name: str
    meaning: str
    judged: bool = False
    """Needs an oracle, so only evaluation reports it (per layout: the optimum, the k-coverage maximum)."""
    headline: bool = False
    """Shown in the CLI's table, the sweep report and TensorBoard."""
    bounds: tuple[float, float] = (-math.inf, math.inf)
    """The values it can take: plots draw intervals of a mean within them."""
    on_request: bool = False
    """Costs minutes per layout, so only ``dqtcp evaluate --episode-optimum`` reports it (not eval.csv)."""


SHARE = (0.0, 1.0)

VOCABULARY = (
    Metric("return", "the team's summed reward over the episode", headline=True),
    Metric("optimum", "the oracle's optimal return for the layout (one UAV)", judged=True, headline=True),
    Metric(
        "optimality",
        "the return scored against the optimum, 1 = optimal (one UAV)",
        judged=True,
        headline=True,
        bounds=(-math.inf, 1.0),
    ),
    Metric("k_coverage", "share of targets k-covered at the last step", headline=True, bounds=SHARE),
    Metric(
        "k_coverage_max", "the oracle's largest share of targets n UAVs can k-cover at once", judged=True, bounds=SHARE
    ),
    Metric("k_coverage_ratio", "k_coverage over k_coverage_max, per layout", judged=True, headline=True, bounds=SHARE),
    Metric(
        "mean_k_coverage", "share of targets k-covered, averaged over the episode's steps", headline=True, bounds=SHARE
    ),
    Metric("coverage_1", "share of targets covered by at least one UAV at the last step", bounds=SHARE),
    Metric("blocked_moves", "moves refused because a cell was held, off the grid or no-fly"),
    Metric("steps", "the episode's length"),
    Metric("energy", "energy the team spent"),
    Metric("uavs_lost", "UAVs whose battery ran out off a charging cell"),
    Metric("coverage_per_energy", "mean k-coverage x steps / energy"),
    Metric(
        "episode_optimum",
        "the team's best episode return for the layout, travel and blocking included (several UAVs)",
        judged=True,
        on_request=True,
    ),
    Metric("episode_bound", "the solver's bound on that optimum (equal where proven)", judged=True, on_request=True),
    Metric(
        "episode_optimality",
        "the return scored against the episode optimum, 1 = optimal (several UAVs)",
        judged=True,
        bounds=(-math.inf, 1.0),
        on_request=True,
    ),
    Metric(
        "k_coverage_reachable",
        "the largest share of targets any team can k-cover at the last step, travel included",
        judged=True,
        bounds=SHARE,
        on_request=True,
    ),
    Metric(
        "k_coverage_over_reachable",
        "k_coverage over k_coverage_reachable, per layout",
        judged=True,
        bounds=SHARE,
        on_request=True,
    ),
    Metric("episode_proven", "share of layouts whose episode optima were proven in time", judged=True, on_request=True),
    Metric(
        "episode_optimality_proven",
        "episode_optimality over the layouts whose optimum was proven only (NaN where none was)",
        judged=True,
        bounds=(-math.inf, 1.0),
        on_request=True,
    ),
    Metric(
        "episode_optimality_bound",
        "the return scored against the solver's bound, on every layout: at most the true episode optimality",
        judged=True,
        bounds=(-math.inf, 1.0),
        on_request=True,
    ),
)
BY_NAME = {m.name: m for m in VOCABULARY}
EPISODE = tuple(m.name for m in VOCABULARY if not m.judged)
"""What the engine measures for every finished episode, in the order of the logs' columns."""
EVALUATION = tuple(m.name for m in VOCABULARY if not m.on_request)
"""What a greedy evaluation reports (its means over episodes): the episode metrics and the judged ones."""
TEAM = tuple(m.name for m in VOCABULARY if m.on_request)
"""The scores against the team's episode optima, which evaluation reports only when asked."""
HEADLINE = tuple(m.name for m in VOCABULARY if m.headline)
"""The few a reader looks at first."""


def mean_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The mean and the half-width of its 95% Student-t interval (NaN for one value): the one way every
    table, report and ``evaluate`` states a spread."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size < 2:
        return float(arr.mean()), math.nan
    from scipy import stats

    return float(arr.mean()), float(stats.t.ppf(0.975, arr.size - 1) * arr.std(ddof=1) / math.sqrt(arr.size))

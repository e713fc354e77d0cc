"""What one target earns in a step by the number of UAVs sensing it, as the team programs and bounds read it.

The team reward is a sum over targets of a function g of each target's degree (docs/semantics.md). The
team relaxations replace g by the least concave function above it, its upper hull: a linear program
can hold a concave function exactly, and where g is concave already (the paper's rewards, k <= 2) the
hull is g itself at every integer degree.
"""

from __future__ import annotations

import itertools

import numpy as np

from dqtcp.errors import ConfigError
from dqtcp.policies.placement import rewards_grow_with_coverage
from dqtcp.world.rules import target_rewards
from dqtcp.world.scenario import Scenario


def reward_gains(scenario: Scenario) -> list[float]:
    """g(d), d = 0..n: what one target earns in a step, above uncovered, when d UAVs sense it."""
    earned = target_rewards(np.arange(scenario.n_uavs + 1), scenario)
    return [float(r - earned[0]) for r in earned]


def upper_hull(values: list[float]) -> list[tuple[float, float]]:
    """The lines (a, b) whose minimum a + b d is the least concave function above ``values[d]``
    (d = 0, 1, ...): every line of the upper hull, as intercept and slope."""
    hull: list[int] = []
    for d in range(len(values)):
        while len(hull) >= 2:
            d0, d1 = hull[-2], hull[-1]
            if (values[d1] - values[d0]) * (d - d0) <= (values[d] - values[d0]) * (d1 - d0):
                hull.pop()  # d1 lies on or below the chord from d0 to d
            else:
                break
        hull.append(d)
    lines = []
    for d0, d1 in itertools.pairwise(hull):
        slope = (values[d1] - values[d0]) / (d1 - d0)
        lines.append((values[d0] - slope * d0, slope))
    return lines or [(values[0], 0.0)]


def hull_values(values: list[float]) -> list[float]:
    """The upper hull at every degree d = 0 .. len(values) - 1."""
    lines = upper_hull(values)
    return [min(a + b * d for a, b in lines) for d in range(len(values))]


def need_growing_rewards(scenario: Scenario, who: str) -> None:
    """Refuse, by name, rewards under which more coverage can earn less: the team programs and bounds
    drop cells and constraints that only such rewards make safe to drop."""
    if not rewards_grow_with_coverage(scenario):
        raise ConfigError(
            "reward_partial",
            f"{who} needs rewards that grow with coverage (penalty_uncovered <= reward_partial <= reward_k)",
        )

"""Playing a policy for whole episodes, side by side: the rollout training evaluates with and the judge scores.

No oracle is asked here; :mod:`dqtcp.judge.evaluate` adds each layout's optimum to what was played.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import DqtcpError
from dqtcp.policies.protocol import Policy
from dqtcp.world import engine
from dqtcp.world.layouts import Pool
from dqtcp.world.observation import observe
from dqtcp.world.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class Played:
    """What a batch of whole episodes measured, per episode."""

    metrics: dict[str, NDArray[np.float64]]
    """Each metric of :data:`dqtcp.world.engine.METRICS`, one value per episode."""
    layouts: NDArray[np.int64]
    """(E, m, 2) the target cells of each episode."""

    def summary(self) -> dict[str, float]:
        """Each metric's mean over the episodes, and their count."""
        out = {name: float(values.mean()) for name, values in self.metrics.items()}
        out["episodes"] = float(len(self.layouts))
        return out


class Evaluator(Protocol):
    """How a greedy policy is scored during training: the plain means (:func:`summary`), or the
    judge's with each layout's optimum beside them (:func:`dqtcp.judge.evaluate.judged_summary`)."""

    def __call__(
        self, scenario: Scenario, policy: Policy, episodes: int, seed: int, pool: Pool
    ) -> dict[str, float]: ...


def play(
    scenario: Scenario,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    pool: Pool = "train",
    layouts: NDArray[np.int64] | None = None,
) -> Played:
    """Run ``episodes`` episodes of ``policy`` side by side, to their ends.

    With a random layout, each episode's targets come from ``seed`` and ``pool`` ('heldout': only
    layouts training never meets); ``layouts`` (E, m, 2) gives each episode's targets instead.
    """
    world = engine.World(scenario, batch=episodes, seed=seed, pool=pool)
    if layouts is not None:
        if layouts.shape != world.target_pos.shape:
            raise DqtcpError(f"expected {episodes} layouts of {scenario.n_targets} targets, got shape {layouts.shape}")
        world.target_pos[:] = layouts
    played = world.target_pos.copy()
    metrics = {name: np.zeros(episodes) for name in engine.METRICS}
    pending = np.ones(episodes, dtype=bool)
    obs = observe(world)
    while pending.any():
        result = world.step(policy.act(obs, world.view()))
        ended = result.done & pending
        if ended.any():
            current = world.episode_metrics()
            for name in engine.METRICS:
                metrics[name][ended] = current[name][ended]
            pending &= ~ended
        obs = observe(world)
    return Played(metrics, played)


def summary(scenario: Scenario, policy: Policy, episodes: int, seed: int, pool: Pool) -> dict[str, float]:
    """The plain :class:`Evaluator`: the means of what ``episodes`` episodes of ``policy`` measured."""
    return play(scenario, policy, episodes, seed=seed, pool=pool).summary()

"""Policies share one protocol: a batch of observations (B, n, D) in, actions (B, n) out.

Learned agents, baselines and oracles all answer it, so evaluation never asks what it runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp import engine

if TYPE_CHECKING:
    from dqtcp.dqn import DQNAgent


class Policy(Protocol):
    """Anything that picks every UAV's action in every environment of a batch."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        """Actions (B, n) for observations (B, n, D)."""
        ...


class GreedyPolicy:
    """The greedy policy of one DQN agent per UAV (a shared agent may appear several times)."""

    def __init__(self, agents: Sequence[DQNAgent]) -> None:
        self.agents = list(agents)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        return np.stack([agent.q_values(obs[:, i]).argmax(-1) for i, agent in enumerate(self.agents)], axis=1).astype(
            np.int64
        )


class RandomPolicy:
    """Uniformly random actions: the floor every learned policy must clear."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        return self.rng.integers(0, engine.N_ACTIONS, size=obs.shape[:2]).astype(np.int64)


class ScanInPlacePolicy:
    """Every UAV scans where it starts: the best policy that never moves, often a trap for learners."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        return np.full(obs.shape[:2], engine.SCAN, dtype=np.int64)

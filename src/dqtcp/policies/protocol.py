"""Policies share one protocol: a batch of observations (B, n, D) in, actions (B, n) out.

Learned agents, baselines and oracles all answer it, so evaluation never asks what it runs. Beside the
observations a policy is handed the world's read-only view (:class:`~dqtcp.world.engine.WorldView`:
cells, targets, step, batteries): learned policies ignore it, hand-written ones and pilots read it
instead of decoding floats back into cells. Called with observations alone, those decode a view from
them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp.world.engine import WorldView


class Policy(Protocol):
    """Anything that picks every UAV's action in every environment of a batch."""

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        """Actions (B, n) for observations (B, n, D) of the worlds ``world`` shows."""
        ...


class QFunction(Protocol):
    """Anything that rates every action of a batch of observations."""

    def q_values(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...


class GreedyPolicy:
    """Each UAV takes its own Q-function's best action (the same Q-function may serve several UAVs)."""

    def __init__(self, q_functions: Sequence[QFunction], index_features: bool = False) -> None:
        self.q_functions = list(q_functions)
        self.index_features = index_features

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        if self.index_features:
            obs = with_index(obs)
        return np.stack([q.q_values(obs[:, i]).argmax(-1) for i, q in enumerate(self.q_functions)], axis=1).astype(
            np.int64
        )


def with_index(obs: NDArray[np.float32]) -> NDArray[np.float32]:
    """Observations (B, n, D) with each UAV's one-hot index appended: (B, n, D + n); grid observations
    (B, n, C, W, H) get n constant planes instead: (B, n, C + n, W, H)."""
    b, n = obs.shape[:2]
    eye = np.eye(n, dtype=np.float32)
    if obs.ndim == 5:
        planes = np.broadcast_to(eye[None, :, :, None, None], (b, n, n, *obs.shape[3:]))
        return np.concatenate([obs, planes], axis=2)
    return np.concatenate([obs, np.broadcast_to(eye, (b, n, n))], axis=-1)


def index_shape(shape: tuple[int, ...], n: int) -> tuple[int, ...]:
    """The shape of one observation after :func:`with_index`."""
    return (shape[0] + n, *shape[1:])

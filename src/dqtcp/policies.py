"""Policies share one protocol: a batch of observations (B, n, D) in, actions (B, n) out.

Learned agents, baselines and oracles all answer it, so evaluation never asks what it runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp import engine
from dqtcp.observation import decode
from dqtcp.scenario import Scenario


class Policy(Protocol):
    """Anything that picks every UAV's action in every environment of a batch."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        """Actions (B, n) for observations (B, n, D)."""
        ...


class QFunction(Protocol):
    """Anything that rates every action of a batch of observations."""

    def q_values(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...


class GreedyPolicy:
    """Each UAV takes its own Q-function's best action (the same Q-function may serve several UAVs)."""

    def __init__(self, q_functions: Sequence[QFunction], index_features: bool = False) -> None:
        self.q_functions = list(q_functions)
        self.index_features = index_features

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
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


class PlacementPolicy:
    """The greedy heuristic: fly each UAV to a cell of the oracle's best static placement, then scan.

    UAVs are matched to placement cells by the shortest total Manhattan distance from their start
    cells; each then moves along x, then y, stepping aside to the other axis when another UAV holds the
    next cell, and scans once there. The placement is solved once per layout and kept.
    """

    def __init__(self, scenario: Scenario, objective: str = "reward") -> None:
        self.scenario = scenario
        self.objective = objective
        self._goals: dict[bytes, NDArray[np.int64]] = {}

    def goals(self, targets: NDArray[np.int64]) -> NDArray[np.int64]:
        """Each UAV's goal cell (n, 2) for one layout."""
        key = targets.tobytes()
        if key not in self._goals:
            from scipy.optimize import linear_sum_assignment

            from dqtcp.oracle import best_placement

            cells = np.array(best_placement(self.scenario, targets, self.objective).cells, dtype=np.int64)
            starts = np.array(self.scenario.start_cells, dtype=np.int64)
            cost = np.abs(starts[:, None, :] - cells[None, :, :]).sum(-1)
            rows, cols = linear_sum_assignment(cost)
            self._goals[key] = cells[cols[np.argsort(rows)]]
        return self._goals[key]

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        sc = self.scenario
        own, targets, _ = decode(obs, sc)
        goals = np.stack([self.goals(t) for t in targets])
        delta = goals - own
        actions = np.full(own.shape[:2], engine.SCAN, dtype=np.int64)
        held = {(b, int(x), int(y)) for b, row in enumerate(own) for x, y in row}
        for b, i in zip(*np.nonzero(np.abs(delta).sum(-1))):
            dx, dy = delta[b, i]
            options = []
            if dx:
                options.append(engine.RIGHT if dx > 0 else engine.LEFT)
            if dy:
                options.append(engine.UP if dy > 0 else engine.DOWN)
            free = [a for a in options if (b, *(own[b, i] + engine.MOVES[a]).tolist()) not in held]
            actions[b, i] = free[0] if free else engine.STAY
        return actions


class OraclePolicy:
    """One UAV following the dynamic-programming oracle's optimal plan of its layout, step by step."""

    def __init__(self, scenario: Scenario) -> None:
        from dqtcp.errors import ConfigError

        if scenario.n_uavs != 1:
            raise ConfigError("n_uavs", "the oracle's plan is for one UAV; use the placement policy for several")
        self.scenario = scenario
        self._plans: dict[bytes, tuple[int, ...]] = {}

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        from dqtcp.oracle import solve_single

        _, targets, left = decode(obs, self.scenario)
        steps = self.scenario.max_steps
        out = np.empty((len(obs), 1), dtype=np.int64)
        for b, layout in enumerate(targets):
            key = layout.tobytes()
            if key not in self._plans:
                self._plans[key] = solve_single(self.scenario, layout).actions
            t = round((1.0 - left[b]) * steps)
            plan = self._plans[key]
            out[b, 0] = plan[t] if t < len(plan) else engine.SCAN
        return out

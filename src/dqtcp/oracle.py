"""Oracles, the physical limit every learned policy is judged against.

For one UAV: the exact optimal episode return of a layout, by dynamic programming over (cell, step)
with the six actions. Moves and rewards come from the engine itself (one batch holding every
(cell, action) pair), so the oracle cannot drift from the world it judges.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from dqtcp import engine
from dqtcp.errors import ConfigError
from dqtcp.scenario import Cell, Scenario


@dataclasses.dataclass(frozen=True)
class SinglePlan:
    """An optimal episode of one UAV on one layout."""

    value: float
    """The optimal episode return R*."""
    actions: tuple[int, ...]
    """One optimal action sequence (ties go to the lowest action index)."""
    cells: tuple[Cell, ...]
    """The UAV's cell after each action."""

    def to_dict(self) -> dict[str, object]:
        """Plain data for JSON."""
        return {
            "value": self.value,
            "actions": [engine.ACTIONS[a] for a in self.actions],
            "cells": [list(c) for c in self.cells],
        }


def _transitions(
    scenario: Scenario, targets: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """For layouts (L, m, 2): next cell id (C, A), reward (L, C, A) and full-coverage flag (L, C, A)."""
    w, h = scenario.width, scenario.height
    cells = np.arange(w * h)
    pos = np.stack([cells % w, cells // w], axis=-1)  # (C, 2)
    pos = np.repeat(pos, engine.N_ACTIONS, axis=0)[:, None, :]  # (C*A, 1, 2)
    actions = np.tile(np.arange(engine.N_ACTIONS), w * h)[:, None]  # (C*A, 1)
    new_pos, _ = engine.move(pos, actions, w, h)
    sensing = engine.sensing_mask(actions, scenario)
    r2 = engine.radius_sq_cells(scenario.radius)
    layouts = targets.shape[0]
    reward = np.empty((layouts, w * h * engine.N_ACTIONS))
    full = np.empty((layouts, w * h * engine.N_ACTIONS), dtype=bool)
    for i in range(layouts):
        degree = engine.coverage(new_pos, sensing, targets[i][None], r2).sum(1)
        reward[i] = engine.target_rewards(degree, scenario).sum(-1)
        full[i] = (degree >= scenario.k).all(-1)
    nxt = (new_pos[:, 0, 0] + w * new_pos[:, 0, 1]).reshape(w * h, engine.N_ACTIONS)
    shape = (layouts, w * h, engine.N_ACTIONS)
    return nxt, reward.reshape(shape), full.reshape(shape)


def _layouts(scenario: Scenario, targets: NDArray[np.integer] | None) -> NDArray[np.int64]:
    if scenario.n_uavs != 1:
        raise ConfigError("n_uavs", f"the dynamic-programming oracle is for one UAV, got n_uavs = {scenario.n_uavs}")
    if targets is None:
        if scenario.layout == "random":
            raise ConfigError("layout", "a random layout has no single optimum; pass the targets of one episode")
        targets = engine.fixed_layout(scenario)
    arr = np.asarray(targets, dtype=np.int64)
    return arr[None] if arr.ndim == 2 else arr


def optimal_returns(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> NDArray[np.float64]:
    """The optimal episode return of one UAV for each layout; ``targets`` is (m, 2) or (L, m, 2)."""
    layouts = _layouts(scenario, targets)
    nxt, reward, full = _transitions(scenario, layouts)
    value = np.zeros(reward.shape[:2])
    for _ in range(scenario.max_steps):
        value = (reward + np.where(full & scenario.terminate_on_full_coverage, 0.0, value[:, nxt])).max(-1)
    start = scenario.start_cells[0]
    return value[:, start[0] + scenario.width * start[1]]


def optimal_return(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> float:
    """The optimal episode return R* of one UAV on the scenario's layout (or on ``targets``)."""
    return float(optimal_returns(scenario, targets)[0])


def solve_single(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> SinglePlan:
    """An optimal plan of one UAV on one layout: its value, actions and cells."""
    layouts = _layouts(scenario, targets)
    if layouts.shape[0] != 1:
        raise ValueError("solve_single takes one layout")
    nxt, reward, full = _transitions(scenario, layouts)
    reward, full = reward[0], full[0] & scenario.terminate_on_full_coverage
    steps = scenario.max_steps
    values = np.zeros((steps + 1, reward.shape[0]))
    for t in range(steps - 1, -1, -1):
        values[t] = (reward + np.where(full, 0.0, values[t + 1][nxt])).max(-1)
    w = scenario.width
    cell = scenario.start_cells[0][0] + w * scenario.start_cells[0][1]
    actions: list[int] = []
    cells: list[Cell] = []
    for t in range(steps):
        q = reward[cell] + np.where(full[cell], 0.0, values[t + 1][nxt[cell]])
        a = int(np.argmax(q))
        actions.append(a)
        ended = bool(full[cell, a])
        cell = int(nxt[cell, a])
        cells.append((cell % w, cell // w))
        if ended:
            break
    return SinglePlan(
        float(values[0][scenario.start_cells[0][0] + w * scenario.start_cells[0][1]]), tuple(actions), tuple(cells)
    )

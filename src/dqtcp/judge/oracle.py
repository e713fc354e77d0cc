"""Oracles, the physical limit every learned policy is judged against.

For one UAV: the exact optimal episode return of a layout, by dynamic programming over (cell, step)
with the six actions. Moves and rewards come from the engine itself (one batch holding every
(cell, action) pair), so the oracle cannot drift from the world it judges.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import ConfigError
from dqtcp.policies.placement import OBJECTIVES as OBJECTIVES  # the static bound: re-exported for the judge's users
from dqtcp.policies.placement import Placement as Placement
from dqtcp.policies.placement import best_placement as best_placement
from dqtcp.policies.placement import cover_matrix as cover_matrix
from dqtcp.policies.placement import exhaustive_placement as exhaustive_placement
from dqtcp.policies.placement import greedy_cells as greedy_cells
from dqtcp.policies.placement import max_k_covered as max_k_covered
from dqtcp.policies.placement import rewards_grow_with_coverage as rewards_grow_with_coverage
from dqtcp.policies.placement import useful_cells as useful_cells
from dqtcp.world import engine
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.scenario import Cell, Scenario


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


def reachable_cells(scenario: Scenario) -> NDArray[np.int64]:
    """Grid ids (x + W y), ascending, of the cells within max_steps moves of the UAV's start: all that a
    plan can visit. On a grid larger than an episode's reach this is what keeps the program small
    (61 x 61 cells at most for 30 steps, on any grid), and on a smaller one it is every cell."""
    w, h, reach = scenario.width, scenario.height, scenario.max_steps
    sx, sy = scenario.start_cells[0]
    xs = np.arange(max(0, sx - reach), min(w, sx + reach + 1))
    ys = np.arange(max(0, sy - reach), min(h, sy + reach + 1))
    gx, gy = np.meshgrid(xs, ys)
    near = np.abs(gx - sx) + np.abs(gy - sy) <= reach
    return np.sort((gx + w * gy)[near])


@dataclasses.dataclass(frozen=True)
class _Moves:
    """What each (reachable cell, action) pair does, from one engine step over all of them."""

    cells: NDArray[np.int64]
    """(C,) the reachable cells' grid ids, ascending."""
    nxt: NDArray[np.int64]
    """(C, A) index of the cell the action leads to."""
    sensing: NDArray[np.bool_]
    """(C * A, 1) whether the action senses."""
    new_pos: NDArray[np.int64]
    """(C * A, 1, 2) the cell after the action."""
    on_charger: NDArray[np.bool_]
    """(C, A) whether that cell is a charging cell."""
    energy: NDArray[np.float64]
    """(C, A) the energy the action costs there (before a battery caps it)."""


def cell_moves(scenario: Scenario, cells: NDArray[np.int64] | None = None) -> _Moves:
    """What every (cell, action) pair does, from one engine step over all of them: over ``cells`` (grid
    ids, ascending), by default those one UAV can reach from its start in an episode."""
    w, h = scenario.width, scenario.height
    cells = reachable_cells(scenario) if cells is None else np.asarray(cells, dtype=np.int64)
    pos = np.stack([cells % w, cells // w], axis=-1)  # (C, 2)
    pos = np.repeat(pos, engine.N_ACTIONS, axis=0)[:, None, :]  # (C*A, 1, 2)
    actions = np.tile(np.arange(engine.N_ACTIONS), len(cells))[:, None]  # (C*A, 1)
    new_pos, _ = engine.move(pos, actions, w, h, scenario.no_fly_mask)
    on_charger = engine.charger_mask(scenario)[new_pos[..., 0], new_pos[..., 1]]
    energy = engine.action_energy(actions, on_charger, scenario)[:, 0]
    dest = (new_pos[:, 0, 0] + w * new_pos[:, 0, 1]).reshape(len(cells), engine.N_ACTIONS)
    nxt = np.minimum(np.searchsorted(cells, dest), len(cells) - 1)
    beyond = cells[nxt] != dest
    nxt[beyond] = np.broadcast_to(np.arange(len(cells))[:, None], nxt.shape)[beyond]
    shape = (len(cells), engine.N_ACTIONS)
    return _Moves(
        cells,
        nxt,
        engine.sensing_mask(actions, scenario),
        new_pos,
        on_charger[:, 0].reshape(shape),
        energy.reshape(shape),
    )


def _transitions(
    scenario: Scenario, targets: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """For layouts (L, m, 2), over the reachable cells (C, their grid ids): the ids, the next cell's
    index (C, A), reward (L, C, A) and full-coverage flag (L, C, A). A move from a cell at the edge of
    the reach leads out of it only at a time no plan is there; it is kept in place."""
    moves = cell_moves(scenario)
    energy_cost = scenario.energy_cost * moves.energy.ravel()
    r2 = engine.radius_sq_cells(scenario.radius)
    layouts, size = targets.shape[0], moves.new_pos.shape[0]
    reward = np.empty((layouts, size))
    full = np.empty((layouts, size), dtype=bool)
    for i in range(layouts):
        degree = engine.sensed(moves.new_pos, moves.sensing, targets[i][None], r2)[1]
        reward[i] = engine.target_rewards(degree, scenario).sum(-1) - energy_cost
        full[i] = (degree >= scenario.k).all(-1)
    shape = (layouts, *moves.nxt.shape)
    return moves.cells, moves.nxt, reward.reshape(shape), full.reshape(shape)


def _layouts(scenario: Scenario, targets: NDArray[np.integer] | None) -> NDArray[np.int64]:
    if scenario.n_uavs != 1:
        raise ConfigError("n_uavs", f"the dynamic-programming oracle is for one UAV, got n_uavs = {scenario.n_uavs}")
    if targets is None:
        if scenario.layout == "random":
            raise ConfigError("layout", "a random layout has no single optimum; pass the targets of one episode")
        targets = fixed_layout(scenario)
    arr = np.asarray(targets, dtype=np.int64)
    return arr[None] if arr.ndim == 2 else arr


def optimal_returns(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> NDArray[np.float64]:
    """The optimal episode return of one UAV for each layout; ``targets`` is (m, 2) or (L, m, 2).

    Exact with no-fly zones, an energy cost and a battery (:func:`solve_battery`). Only a battery with
    ``terminate_on_full_coverage`` is not tracked: the value is then an upper bound, as a battery only
    takes plans away and a lost UAV only costs."""
    layouts = _layouts(scenario, targets)
    if tracks_battery(scenario):
        return np.array([solve_battery(scenario, layout).value for layout in layouts])
    cells, nxt, reward, full = _transitions(scenario, layouts)
    value = np.zeros(reward.shape[:2])
    for _ in range(scenario.max_steps):
        value = (reward + np.where(full & scenario.terminate_on_full_coverage, 0.0, value[:, nxt])).max(-1)
    return value[:, _start(scenario, cells)]


def _start(scenario: Scenario, cells: NDArray[np.int64]) -> int:
    x, y = scenario.start_cells[0]
    return int(np.searchsorted(cells, x + scenario.width * y))


def optimal_return(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> float:
    """The optimal episode return R* of one UAV on the scenario's layout (or on ``targets``)."""
    return float(optimal_returns(scenario, targets)[0])


def solve_single(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> SinglePlan:
    """An optimal plan of one UAV on one layout: its value, actions and cells (with a battery, the
    program that tracks the charge, :func:`solve_battery`)."""
    if tracks_battery(scenario):
        return solve_battery(scenario, targets)
    layouts = _layouts(scenario, targets)
    if layouts.shape[0] != 1:
        raise ValueError("solve_single takes one layout")
    ids, nxt, reward, full = _transitions(scenario, layouts)
    reward, full = reward[0], full[0] & scenario.terminate_on_full_coverage
    steps = scenario.max_steps
    values = np.zeros((steps + 1, reward.shape[0]))
    for t in range(steps - 1, -1, -1):
        values[t] = (reward + np.where(full, 0.0, values[t + 1][nxt])).max(-1)
    w = scenario.width
    start = cell = _start(scenario, ids)
    actions: list[int] = []
    cells: list[Cell] = []
    for t in range(steps):
        q = reward[cell] + np.where(full[cell], 0.0, values[t + 1][nxt[cell]])
        a = int(np.argmax(q))
        actions.append(a)
        ended = bool(full[cell, a])
        cell = int(nxt[cell, a])
        cells.append((int(ids[cell]) % w, int(ids[cell]) // w))
        if ended:
            break
    return SinglePlan(float(values[0][start]), tuple(actions), tuple(cells))


def tracks_battery(scenario: Scenario) -> bool:
    """Whether one UAV's optimum follows its charge exactly (a battery, and episodes of fixed length)."""
    return scenario.energy and not scenario.terminate_on_full_coverage


ENERGY_UNITS = (1, 2, 4, 5, 10, 20, 25, 50, 100)
"""Steps of charge the battery program tries: 1/q of a unit, the coarsest that holds every amount."""


def charge_unit(scenario: Scenario) -> int:
    """The q for which the capacity, every cost and the recharge are whole multiples of 1 / q."""
    amounts = (scenario.battery, scenario.cost_move, scenario.cost_stay, scenario.cost_scan, scenario.recharge)
    for q in ENERGY_UNITS:
        if all(abs(a * q - round(a * q)) <= 1e-9 * max(1.0, a * q) for a in amounts):
            return q
    raise ConfigError(
        "battery",
        "the battery program counts charge in steps of 1/100 at the finest; the capacity, costs and recharge "
        f"({', '.join(f'{a:g}' for a in amounts)}) must be multiples of one such step",
    )


def charge_steps(
    moves: _Moves, capacity: int, recharge: int, q: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """Each (cell, action, charge level) with the charge in steps of 1 / q: what the step spends (never
    more than is left), the level after it (a charging cell recharges, up to the capacity) and whether
    it loses the UAV (empty off a charging cell). Each (C, A, L)."""
    charge = np.arange(capacity + 1)
    spent = np.minimum(np.rint(moves.energy * q).astype(np.int64)[:, :, None], charge)
    after = np.minimum(charge - spent + np.where(moves.on_charger, recharge, 0)[:, :, None], capacity)
    return spent, after, (after <= 0) & ~moves.on_charger[:, :, None]


def solve_battery(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> SinglePlan:
    """An optimal plan of one UAV with a battery: dynamic programming over (cell, charge, step).

    The charge is counted exactly in steps of 1/q (the capacity, costs and recharge must be multiples
    of one), and each step follows the engine: an empty UAV stays and senses nothing, a step never
    takes more than is left, a charging cell gives ``recharge`` up to the capacity, and a UAV that runs
    empty off a charging cell is lost, pays ``penalty_lost`` and watches nothing for the rest of the
    episode. Moves come from one engine step over every (cell, action) pair."""
    layouts = _layouts(scenario, targets)
    if layouts.shape[0] != 1:
        raise ValueError("solve_battery takes one layout")
    if not scenario.energy:
        raise ConfigError("battery", "the battery program needs a battery (battery > 0); use solve_single")
    if scenario.terminate_on_full_coverage:
        raise ConfigError("terminate_on_full_coverage", "the battery program plans episodes of max_steps steps")
    q = charge_unit(scenario)
    moves = cell_moves(scenario)
    n_cells, n_act = moves.nxt.shape
    r2 = engine.radius_sq_cells(scenario.radius)
    degree = engine.sensed(moves.new_pos, moves.sensing, layouts[0][None], r2)[1]
    coverage_reward = engine.target_rewards(degree, scenario).sum(-1).reshape(n_cells, n_act)
    idle = float(engine.target_rewards(np.zeros((1, scenario.n_targets), dtype=np.int64), scenario).sum())
    capacity, recharge = round(scenario.battery * q), round(scenario.recharge * q)
    spent, after, lost = charge_steps(moves, capacity, recharge, q)
    reward = coverage_reward[:, :, None] - scenario.energy_cost * spent / q + scenario.penalty_lost * lost
    # An empty UAV (on a charging cell; off one it is lost) stays, senses nothing and recharges.
    home = engine.charger_mask(scenario).ravel()[moves.cells]  # (C,)
    empty_after = np.minimum(np.where(home, recharge, 0), capacity)
    steps = scenario.max_steps
    later = np.zeros((n_cells, capacity + 1))  # the value of each state at the next step
    nxt = np.broadcast_to(moves.nxt[:, :, None], after.shape)
    choice = np.zeros((steps, n_cells, capacity + 1), dtype=np.int8)
    for t in range(steps - 1, -1, -1):
        forever_lost = (steps - t - 1) * idle
        q_values = reward + np.where(lost, forever_lost, later[nxt, after])  # (C, A, L)
        choice[t] = q_values.argmax(1)
        now = q_values.max(1)
        now[:, 0] = np.where(home, idle + later[np.arange(n_cells), empty_after], (steps - t) * idle)
        later = now
    w = scenario.width
    start = cell = _start(scenario, moves.cells)
    level = capacity
    actions: list[int] = []
    cells: list[Cell] = []
    for t in range(steps):
        if level == 0:  # empty on a charging cell: it can only wait
            a, level = engine.STAY, int(empty_after[cell])
        else:
            a = int(choice[t, cell, level])
            cell, level = int(moves.nxt[cell, a]), int(after[cell, a, level])
        actions.append(a)
        cells.append((int(moves.cells[cell]) % w, int(moves.cells[cell]) // w))
        if level == 0 and not home[cell]:  # lost: nothing it does matters any more
            break
    return SinglePlan(float(later[start, capacity]), tuple(actions), tuple(cells))

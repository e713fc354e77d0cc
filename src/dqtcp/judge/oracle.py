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


def _transitions(
    scenario: Scenario, targets: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """For layouts (L, m, 2): next cell id (C, A), reward (L, C, A) and full-coverage flag (L, C, A)."""
    w, h = scenario.width, scenario.height
    cells = np.arange(w * h)
    pos = np.stack([cells % w, cells // w], axis=-1)  # (C, 2)
    pos = np.repeat(pos, engine.N_ACTIONS, axis=0)[:, None, :]  # (C*A, 1, 2)
    actions = np.tile(np.arange(engine.N_ACTIONS), w * h)[:, None]  # (C*A, 1)
    new_pos, _ = engine.move(pos, actions, w, h, scenario.no_fly_mask)
    sensing = engine.sensing_mask(actions, scenario)
    on_charger = engine.charger_mask(scenario)[new_pos[..., 0], new_pos[..., 1]]
    energy_cost = scenario.energy_cost * engine.action_energy(actions, on_charger, scenario)[:, 0]
    r2 = engine.radius_sq_cells(scenario.radius)
    layouts = targets.shape[0]
    reward = np.empty((layouts, w * h * engine.N_ACTIONS))
    full = np.empty((layouts, w * h * engine.N_ACTIONS), dtype=bool)
    for i in range(layouts):
        degree = engine.coverage(new_pos, sensing, targets[i][None], r2).sum(1)
        reward[i] = engine.target_rewards(degree, scenario).sum(-1) - energy_cost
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
        targets = fixed_layout(scenario)
    arr = np.asarray(targets, dtype=np.int64)
    return arr[None] if arr.ndim == 2 else arr


def optimal_returns(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> NDArray[np.float64]:
    """The optimal episode return of one UAV for each layout; ``targets`` is (m, 2) or (L, m, 2).

    Exact with no-fly zones and an energy cost. With a battery (``scenario.energy``) the program does
    not track the charge, so its value is an upper bound: a battery only takes plans away, and a lost
    UAV only costs."""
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


@dataclasses.dataclass(frozen=True)
class Placement:
    """UAVs on distinct cells, all sensing: one static configuration and what it earns each step."""

    cells: tuple[Cell, ...]
    """One cell per UAV (UAVs that matter to no target stand anywhere out of range; listed last)."""
    step_reward: float
    """The team reward of one step with every UAV sensing from its cell."""
    degree: tuple[int, ...]
    """Each target's coverage degree."""
    k_covered: int
    """How many targets are k-covered."""

    @property
    def k_fraction(self) -> float:
        """The fraction of targets k-covered."""
        return self.k_covered / max(1, len(self.degree))

    def to_dict(self) -> dict[str, object]:
        """Plain data for JSON."""
        return {
            "cells": [list(c) for c in self.cells],
            "step_reward": self.step_reward,
            "degree": list(self.degree),
            "k_covered": self.k_covered,
            "k_fraction": self.k_fraction,
        }


def cover_matrix(scenario: Scenario, targets: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Every cell a UAV may fly to (C, 2) and whether a UAV sensing there covers each target (C, m)."""
    w, h = scenario.width, scenario.height
    ids = np.arange(w * h)
    cells = np.stack([ids % w, ids // w], axis=-1)
    if scenario.no_fly_mask is not None:
        cells = cells[~scenario.no_fly_mask[cells[:, 0], cells[:, 1]]]
    covers = engine.coverage(
        cells[:, None, :], np.ones((len(cells), 1), dtype=bool), targets[None], engine.radius_sq_cells(scenario.radius)
    )
    return cells, covers[:, 0, :]


def _placement(
    scenario: Scenario,
    targets: NDArray[np.int64],
    chosen: list[int],
    cells: NDArray[np.int64],
    covers: NDArray[np.bool_],
) -> Placement:
    degree = covers[chosen].sum(0) if chosen else np.zeros(covers.shape[1], dtype=np.int64)
    taken = set(chosen)
    idle = [c for c in range(len(cells)) if c not in taken and not covers[c].any()]
    filler = (idle + [c for c in range(len(cells)) if c not in taken and c not in idle])[
        : scenario.n_uavs - len(chosen)
    ]
    all_cells = tuple((int(cells[c][0]), int(cells[c][1])) for c in [*chosen, *filler])
    reward = float(engine.target_rewards(degree, scenario).sum())
    return Placement(all_cells, reward, tuple(int(d) for d in degree), int((degree >= scenario.k).sum()))


def _placement_layout(scenario: Scenario, targets: NDArray[np.integer] | None) -> NDArray[np.int64]:
    if targets is None:
        if scenario.layout == "random":
            raise ConfigError("layout", "a random layout has no single placement; pass the targets of one episode")
        targets = fixed_layout(scenario)
    return np.asarray(targets, dtype=np.int64).reshape(-1, 2)


def best_placement(
    scenario: Scenario, targets: NDArray[np.integer] | None = None, objective: str = "reward"
) -> Placement:
    """The exact best static placement of the scenario's n UAVs, by an integer program (HiGHS).

    ``objective`` is ``"reward"`` (the largest team reward per step) or ``"k_coverage"`` (the most
    targets k-covered at once, ties broken by reward). Either bounds what any policy can earn in a step.
    No UAV is placed in a no-fly cell. Batteries and energy costs are ignored: with them the placement
    is a bound that still holds (they only take away), not a plan that can be kept up.
    """
    from scipy.optimize import Bounds, LinearConstraint, milp

    if objective not in ("reward", "k_coverage"):
        raise ValueError(f"objective must be 'reward' or 'k_coverage', got {objective!r}")
    layout = _placement_layout(scenario, targets)
    cells, covers = cover_matrix(scenario, layout)
    n, k, m = scenario.n_uavs, scenario.k, len(layout)
    cand = np.flatnonzero(covers.any(1))
    a = covers[cand].T.astype(float)  # (m, |cand|): degree = a @ x
    nc = len(cand)
    # Variables: x (a UAV on each candidate cell), z_j = [degree_j >= 1], y_j = [degree_j >= k].
    size = nc + 2 * m
    rows: list[NDArray[np.float64]] = []
    lo: list[float] = []
    hi: list[float] = []

    def row(
        x: NDArray[np.float64] | None = None, z: dict[int, float] | None = None, y: dict[int, float] | None = None
    ) -> NDArray[np.float64]:
        r = np.zeros(size)
        if x is not None:
            r[:nc] = x
        for j, v in (z or {}).items():
            r[nc + j] = v
        for j, v in (y or {}).items():
            r[nc + m + j] = v
        return r

    idle_cells = len(cells) - nc
    rows.append(row(np.ones(nc)))
    lo.append(max(0, n - idle_cells))
    hi.append(min(n, nc))
    for j in range(m):
        reach = a[j].sum()
        rows.append(row(a[j], z={j: -1.0}))  # degree >= z
        lo.append(0.0)
        hi.append(np.inf)
        rows.append(row(a[j], z={j: -max(reach, 1.0)}))  # degree <= reach * z
        lo.append(-np.inf)
        hi.append(0.0)
        rows.append(row(a[j], y={j: -float(k)}))  # degree >= k y
        lo.append(0.0)
        hi.append(np.inf)
        rows.append(row(a[j], y={j: -max(reach - k + 1, 1.0)}))  # degree - (k - 1) <= M y
        lo.append(-np.inf)
        hi.append(k - 1.0)
    gain_partial = scenario.reward_partial - scenario.penalty_uncovered
    gain_k = scenario.reward_k - scenario.reward_partial
    reward_c = np.concatenate([np.zeros(nc), np.full(m, gain_partial), np.full(m, gain_k)])
    if objective == "reward":
        c = -reward_c
    else:
        # Lexicographic: k-covered targets first, then reward (scaled below one target's worth).
        scale = 0.5 / (m * (abs(gain_partial) + abs(gain_k)) + 1.0)
        c = -(np.concatenate([np.zeros(nc + m), np.ones(m)]) + scale * reward_c)
    res = milp(c, constraints=LinearConstraint(np.array(rows), lo, hi), integrality=np.ones(size), bounds=Bounds(0, 1))
    if not res.success:  # pragma: no cover - HiGHS solves these small programs exactly
        raise RuntimeError(f"placement program not solved: {res.message}")
    chosen = [int(cand[i]) for i in np.flatnonzero(res.x[:nc] > 0.5)]
    return _placement(scenario, layout, chosen, cells, covers)


def exhaustive_placement(
    scenario: Scenario, targets: NDArray[np.integer] | None = None, objective: str = "reward"
) -> Placement:
    """The same optimum as :func:`best_placement` by trying every set of cells (small grids only)."""
    import itertools
    import math

    layout = _placement_layout(scenario, targets)
    cells, covers = cover_matrix(scenario, layout)
    if math.comb(len(cells), scenario.n_uavs) > 2_000_000:
        raise ValueError("too many placements to enumerate; use best_placement")
    best: tuple[float, float] | None = None
    best_set: list[int] = []
    for combo in itertools.combinations(range(len(cells)), scenario.n_uavs):
        degree = covers[list(combo)].sum(0)
        reward = float(engine.target_rewards(degree, scenario).sum())
        key = (reward, 0.0) if objective == "reward" else (float((degree >= scenario.k).sum()), reward)
        if best is None or key > best:
            best, best_set = key, [c for c in combo if covers[c].any()]
    return _placement(scenario, layout, best_set, cells, covers)

"""Oracles, the physical limit every learned policy is judged against.

For one UAV: the exact optimal episode return of a layout, by dynamic programming over (cell, step)
with the six actions. Moves and rewards come from the engine itself (one batch holding every
(cell, action) pair), so the oracle cannot drift from the world it judges.
"""

from __future__ import annotations

import dataclasses
import time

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


def _moves(scenario: Scenario) -> _Moves:
    w, h = scenario.width, scenario.height
    cells = reachable_cells(scenario)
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
    moves = _moves(scenario)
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


def _charge_unit(scenario: Scenario) -> int:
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
    q = _charge_unit(scenario)
    moves = _moves(scenario)
    n_cells, n_act = moves.nxt.shape
    r2 = engine.radius_sq_cells(scenario.radius)
    degree = engine.sensed(moves.new_pos, moves.sensing, layouts[0][None], r2)[1]
    coverage_reward = engine.target_rewards(degree, scenario).sum(-1).reshape(n_cells, n_act)
    idle = float(engine.target_rewards(np.zeros((1, scenario.n_targets), dtype=np.int64), scenario).sum())
    capacity = round(scenario.battery * q)
    charge = np.arange(capacity + 1)  # (L,) charge in steps of 1 / q
    cost = np.rint(moves.energy * q).astype(np.int64)[:, :, None]  # (C, A, 1)
    spent = np.minimum(cost, charge[None, None, :])  # (C, A, L)
    recharge = round(scenario.recharge * q)
    gain = np.where(moves.on_charger, recharge, 0)[:, :, None]
    after = np.minimum(charge[None, None, :] - spent + gain, capacity)
    lost = (after <= 0) & ~moves.on_charger[:, :, None]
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
    bound: float | None = None
    """Where the program stopped at its time limit: a proven upper bound on the objective (the step
    reward, or the targets k-covered). None: the placement is proven optimal."""

    @property
    def k_fraction(self) -> float:
        """The fraction of targets k-covered."""
        return self.k_covered / max(1, len(self.degree))

    @property
    def optimal(self) -> bool:
        return self.bound is None

    def to_dict(self) -> dict[str, object]:
        """Plain data for JSON."""
        return {
            "cells": [list(c) for c in self.cells],
            "step_reward": self.step_reward,
            "degree": list(self.degree),
            "k_covered": self.k_covered,
            "k_fraction": self.k_fraction,
            "optimal": self.optimal,
            "bound": self.bound,
        }


OBJECTIVES = ("reward", "k_coverage")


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


def rewards_grow_with_coverage(scenario: Scenario) -> bool:
    """Whether more coverage never earns less (the paper's rewards): then a UAV may always move to a
    cell that covers more, which is what lets the programs below drop cells and constraints."""
    return scenario.penalty_uncovered <= scenario.reward_partial <= scenario.reward_k


def useful_cells(covers: NDArray[np.bool_], n: int) -> NDArray[np.int64]:
    """The cells an optimal placement of n UAVs needs, with monotone rewards: every cell that covers a
    target, less those that at least n others dominate (each covers all it covers; of equal ones the
    first counts as the larger). A placement on a dominated cell has a dominating cell free, as it
    holds at most n - 1 others, and moving there loses nothing; repeating ends on these cells. On
    paper-kcov this keeps about 10 of 178 cells."""
    cand = np.flatnonzero(covers.any(1))
    sub = covers[cand].astype(np.float32)
    size = sub.sum(1)
    order = np.arange(len(cand))
    keep = np.empty(len(cand), dtype=bool)
    for lo in range(0, len(cand), 1024):
        rows = slice(lo, lo + 1024)
        inside = sub[rows] @ sub.T >= size[rows, None] - 0.5  # [c, d]: c's targets all lie in d's
        same = inside & (size[rows, None] == size[None, :])
        dominated = inside & (~same | (order[None, :] < order[rows, None]))
        dominated[np.arange(dominated.shape[0]), order[rows]] = False
        keep[rows] = dominated.sum(1) < n
    return cand[keep]


def greedy_cells(scenario: Scenario, covers: NDArray[np.bool_], objective: str) -> list[int]:
    """n cells picked one at a time for the largest gain: in k-coverage progress (the sum over targets
    of min(degree, k)) then reward, or in reward. Fast, and the fallback of a program out of time."""
    degree = np.zeros(covers.shape[1], dtype=np.int64)
    chosen: list[int] = []
    for _ in range(min(scenario.n_uavs, len(covers))):
        after = degree[None, :] + covers  # (C, m)
        reward = engine.target_rewards(after, scenario).sum(-1)
        progress = np.minimum(after, scenario.k).sum(-1)
        score = progress * (4.0 * float(np.abs(reward).max()) + 1.0) + reward if objective == "k_coverage" else reward
        score[chosen] = -np.inf
        best = int(np.argmax(score))
        chosen.append(best)
        degree = after[best]
    return [c for c in chosen if covers[c].any()]


def _placement(
    scenario: Scenario,
    targets: NDArray[np.int64],
    chosen: list[int],
    cells: NDArray[np.int64],
    covers: NDArray[np.bool_],
    bound: float | None = None,
) -> Placement:
    degree = covers[chosen].sum(0) if chosen else np.zeros(covers.shape[1], dtype=np.int64)
    free = np.ones(len(cells), dtype=bool)
    free[chosen] = False
    idle = np.flatnonzero(free & ~covers.any(1))  # cells that cover nothing first, then any other free one
    busy = np.flatnonzero(free & covers.any(1))
    filler = np.concatenate([idle, busy])[: scenario.n_uavs - len(chosen)].tolist()
    all_cells = tuple((int(cells[c][0]), int(cells[c][1])) for c in [*chosen, *filler])
    reward = float(engine.target_rewards(degree, scenario).sum())
    return Placement(all_cells, reward, tuple(int(d) for d in degree), int((degree >= scenario.k).sum()), bound)


def _merit(placement: Placement, objective: str) -> tuple[float, ...]:
    if objective == "reward":
        return (placement.step_reward,)
    return (float(placement.k_covered), placement.step_reward)


def _placement_layout(scenario: Scenario, targets: NDArray[np.integer] | None) -> NDArray[np.int64]:
    if targets is None:
        if scenario.layout == "random":
            raise ConfigError("layout", "a random layout has no single placement; pass the targets of one episode")
        targets = fixed_layout(scenario)
    return np.asarray(targets, dtype=np.int64).reshape(-1, 2)


def best_placement(
    scenario: Scenario,
    targets: NDArray[np.integer] | None = None,
    objective: str = "reward",
    time_limit: float | None = None,
    useful_only: bool = False,
) -> Placement:
    """The exact best static placement of the scenario's n UAVs, by an integer program (HiGHS).

    ``objective`` is ``"reward"`` (the largest team reward per step) or ``"k_coverage"`` (the most
    targets k-covered at once, ties broken by reward). Either bounds what any policy can earn in a step.
    No UAV is placed in a no-fly cell. Batteries and energy costs are ignored: with them the placement
    is a bound that still holds (they only take away), not a plan that can be kept up.

    With ``time_limit`` (seconds, for the whole call) a program still open then answers with the better of its best
    placement so far and the greedy one, and a proven bound (:attr:`Placement.bound`): n = 32 UAVs
    on 200 targets of a 40 x 40 grid need minutes to prove. ``useful_only`` solves over
    :func:`useful_cells` alone (monotone rewards): the same optimum, sooner, though a tie may then
    land on other cells than the full program's, which the greedy baseline's paths follow.
    """
    from scipy import sparse
    from scipy.optimize import Bounds, LinearConstraint, milp

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be 'reward' or 'k_coverage', got {objective!r}")
    started = time.perf_counter()
    layout = _placement_layout(scenario, targets)
    cells, covers = cover_matrix(scenario, layout)
    n, k, m = scenario.n_uavs, scenario.k, len(layout)
    reduced = useful_only and rewards_grow_with_coverage(scenario)
    cand = useful_cells(covers, n) if reduced else np.flatnonzero(covers.any(1))
    nc = len(cand)
    # Variables: x (a UAV on each candidate cell), z_j = [degree_j >= 1], y_j = [degree_j >= k].
    # Rows: the UAV count, then per target degree >= z, degree <= reach z, degree >= k y and
    # degree - (k - 1) <= M y; with monotone rewards the maximum never needs the two upper ones.
    a = covers[cand].T  # (m, nc): degree = a @ x
    reach = np.maximum(a.sum(1), 1).astype(float)
    z, y = nc + np.arange(m), nc + m + np.arange(m)
    kinds = [(z, -np.ones(m), 0.0, np.inf), (z, -reach, -np.inf, 0.0)]
    kinds += [(y, np.full(m, -float(k)), 0.0, np.inf), (y, -np.maximum(reach - k + 1, 1.0), -np.inf, k - 1.0)]
    if reduced:
        kinds = [kinds[0], kinds[2]]
    per = len(kinds)
    tj, tc = np.nonzero(a)
    row_parts, col_parts, val_parts = [np.zeros(nc, dtype=np.int64)], [np.arange(nc)], [np.ones(nc)]
    for b, (var, coef, _, _) in enumerate(kinds):
        row_parts += [1 + per * tj + b, 1 + per * np.arange(m) + b]
        col_parts += [tc, var]
        val_parts += [np.ones(len(tj)), coef]
    matrix = sparse.csr_array(
        (np.concatenate(val_parts), (np.concatenate(row_parts), np.concatenate(col_parts))),
        shape=(1 + per * m, nc + 2 * m),
    )
    idle_cells = len(cells) - int(covers.any(1).sum())
    lo = np.r_[max(0, n - idle_cells), np.tile([low for _, _, low, _ in kinds], m)]
    hi = np.r_[min(n, nc), np.tile([high for _, _, _, high in kinds], m)]
    gain_partial = scenario.reward_partial - scenario.penalty_uncovered
    gain_k = scenario.reward_k - scenario.reward_partial
    reward_c = np.concatenate([np.zeros(nc), np.full(m, gain_partial), np.full(m, gain_k)])
    if objective == "reward":
        c = -reward_c
    else:
        # Lexicographic: k-covered targets first, then reward (scaled below one target's worth).
        scale = 0.5 / (m * (abs(gain_partial) + abs(gain_k)) + 1.0)
        c = -(np.concatenate([np.zeros(nc + m), np.ones(m)]) + scale * reward_c)
    options: dict[str, object] = {"disp": False}
    if time_limit is not None:  # the whole call's budget: building the program counts too
        options["time_limit"] = max(0.05, float(time_limit) - (time.perf_counter() - started) - 0.05)
    res = milp(
        c,
        constraints=LinearConstraint(matrix, lo, hi),
        integrality=np.ones(nc + 2 * m),
        bounds=Bounds(0, 1),
        options=options,
    )
    if res.status == 0:
        chosen = [int(cand[i]) for i in np.flatnonzero(res.x[:nc] > 0.5)]
        return _placement(scenario, layout, chosen, cells, covers)
    if time_limit is None or res.status != 1:  # pragma: no cover - HiGHS solves these programs exactly
        raise RuntimeError(f"placement program not solved: {res.message}")
    found = [_placement(scenario, layout, greedy_cells(scenario, covers, objective), cells, covers)]
    if res.x is not None:
        chosen = [int(cand[i]) for i in np.flatnonzero(res.x[:nc] > 0.5)]
        found.append(_placement(scenario, layout, chosen, cells, covers))
    best = max(found, key=lambda p: _merit(p, objective))
    dual = float(getattr(res, "mip_dual_bound", np.nan))
    if objective == "reward":
        bound = m * scenario.penalty_uncovered - dual if np.isfinite(dual) else float(m * scenario.reward_k)
    else:  # the scaled reward adds less than one target, so the count is at most the dual bound
        bound = float(np.floor(-dual + 1e-6)) if np.isfinite(dual) else float(m)
    return dataclasses.replace(best, bound=None if bound <= _merit(best, objective)[0] + 1e-9 else bound)


def max_k_covered(scenario: Scenario, targets: NDArray[np.integer]) -> int:
    """The most targets the n UAVs can k-cover at once: :func:`best_placement`'s count, without its
    program where the answer is plain (one UAV: the best single cell; a greedy placement that already
    k-covers every target)."""
    layout = _placement_layout(scenario, targets)
    _, covers = cover_matrix(scenario, layout)
    if scenario.n_uavs == 1:
        return int(covers.sum(1).max()) if len(covers) else 0
    greedy = covers[greedy_cells(scenario, covers, "k_coverage")].sum(0)
    if (greedy >= scenario.k).all():
        return len(layout)
    return best_placement(scenario, layout, "k_coverage", useful_only=True).k_covered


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

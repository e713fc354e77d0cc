"""The placement program: the best static placement of n UAVs, exactly (an integer program, HiGHS).

The greedy placement baseline flies to it, and the judge uses it as a bound, since no step of any
episode earns more than the best placement does. Which cells cover which targets
(:func:`cover_matrix`) is the one geometry every planner here reads.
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
    allowed: NDArray[np.bool_] | None = None,
    node_limit: int | None = None,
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

    ``allowed`` (C,), over :func:`cover_matrix`'s cells, is where UAVs may sense from (the others cover
    nothing): the cells a team can reach by some step, for a bound on that step. ``node_limit`` caps the
    branch-and-bound nodes, a work limit that gives the same answer on any machine; a program it stops
    answers as one stopped by ``time_limit`` does.
    """
    from scipy import sparse
    from scipy.optimize import Bounds, LinearConstraint

    from dqtcp.policies.highs import milp

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be 'reward' or 'k_coverage', got {objective!r}")
    started = time.perf_counter()
    layout = _placement_layout(scenario, targets)
    cells, covers = cover_matrix(scenario, layout)
    if allowed is not None:
        covers = covers & allowed[:, None]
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
    if node_limit is not None:
        options["node_limit"] = int(node_limit)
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
    if (time_limit is None and node_limit is None) or res.status != 1:  # pragma: no cover - HiGHS solves these exactly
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

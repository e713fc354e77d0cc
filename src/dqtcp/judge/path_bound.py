"""A tight bound on a team's episode return, from the paths UAVs can fly (column generation).

The exact team program (:mod:`dqtcp.judge.team_oracle`) is a time-expanded integer program; the reach
bound (:mod:`dqtcp.judge.episode_bound`) is quick at any size but loose, since it lets every step sit at
its best placement at once. This bound lies between: it is the linear relaxation of the team's episode
with blocking dropped, solved over whole paths.

- Each UAV flies one path from its start cell: an action a step, sensing where the path scans (every
  step with ``sensing = 'always'``).
- A target's reward in a step is g(d) above uncovered, for the d UAVs sensing it; the relaxation pays
  the least concave function above g (exact at every integer d where g is concave, as with the
  paper's rewards).
- Dropping blocking (UAVs may share a cell, pass through each other) and mixing paths only enlarge
  what a team can do, so the optimum of this relaxation bounds every team's return.
- A path pays its own energy terms; with batteries it counts its charge as the battery oracle does
  (running empty off a charging cell loses the UAV), so the bound holds with them and is tighter.

It is solved by column generation: a small linear program over the paths found so far, and a dynamic
program over (cell, charge level, step) that finds, for the prices of that program, each UAV's most
valuable new path. For any prices the Lagrangian value (each target-step's best degree at its price,
plus each UAV's best path at those prices) bounds the return, so the bound is valid at whatever round
the work limit stops it; the program's own value, the return of the best mix of the paths found,
approaches it from below.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import ConfigError
from dqtcp.judge.degree_reward import hull_values, need_growing_rewards, reward_gains, upper_hull
from dqtcp.judge.oracle import cell_moves, charge_steps, charge_unit
from dqtcp.policies.placement import cover_matrix
from dqtcp.world import engine
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.scenario import Scenario

ROUNDS = 200
"""Pricing rounds the column generation may take by default: a work limit, the same answer on any machine."""
BATTERY_ROUNDS = 40
"""The default where the charge is counted, each round a dynamic program over every (cell, charge level,
step): on energy-kcov (801 levels a cell, 120 steps) about 3 CPU-s a round."""
SMOOTHING = 0.5
"""How far each round's second prices lie towards the best bound's (Wentges's smoothing)."""
TOLERANCE = 1e-6
"""The relative gap between the Lagrangian bound and the paths' program at which it stops."""


@dataclasses.dataclass(frozen=True)
class PathBound:
    """An upper bound on the team's episode return on one layout, and the paths behind it."""

    value: float
    """The bound on the episode return (the best Lagrangian value found)."""
    relaxed: float
    """The return of the best mix of the paths found, with blocking dropped: the bound approaches it
    from above, and equals it when the column generation converged."""
    rounds: int
    converged: bool
    """The bound met the paths' program within :data:`TOLERANCE` before the work limit."""
    paths: NDArray[np.int64]
    """(n, T) each UAV's action sequence in the heaviest path of its mix, a plan to try in the engine
    (blocking may cost it there)."""


@dataclasses.dataclass
class _Flights:
    """One UAV's world as the dynamic program sees it, from one engine step over every (cell, action):
    where each action leads, whether it senses, what it costs and, with a battery, the charge after it.
    A state is a cell and a charge level (one level without a battery)."""

    nxt: NDArray[np.int64]
    """(C, A) the cell each action leads to (a blocked move keeps the cell)."""
    senses: NDArray[np.bool_]
    """(C, A) whether the action senses (scan, or every action with ``sensing = 'always'``)."""
    covers: NDArray[np.float64]
    """(C, m) whether sensing from a cell covers each target."""
    starts: NDArray[np.int64]
    """(n,) each UAV's start cell."""
    after: NDArray[np.int64]
    """(C, A, L) the charge level after the action, -1 where it loses the UAV."""
    own: NDArray[np.float64]
    """(C, A, L) what the action earns the team itself: - energy_cost x the energy it spends, and
    penalty_lost where it loses the UAV."""
    home: NDArray[np.bool_]
    """(C,) charging cells, where an empty UAV waits for the recharge instead of being lost."""
    wait: int
    """The level an empty UAV has after one step of waiting on a charging cell."""

    @property
    def full(self) -> int:
        return self.after.shape[2] - 1

    def best(self, prices: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
        """Every state's most valuable rest of the episode at ``prices`` (T, m) per sensed target-step: the
        values at the first step (C, L) and the action each state takes at each step (T, C, L)."""
        steps, cells, levels = len(prices), len(self.nxt), self.full + 1
        gains = prices @ self.covers.T  # (T, C) what sensing from each cell earns at each step
        # Where each (action, cell, level) leads in the flat values of the next step; a lost UAV leads to
        # the last entry, which stays 0. Actions first, so the best is taken across six contiguous arrays.
        index = np.where(self.after < 0, cells * levels, self.nxt[..., None] * levels + self.after)
        index, own = index.transpose(1, 0, 2).copy(), self.own.transpose(1, 0, 2).copy()
        later = np.zeros(cells * levels + 1)
        choice = np.empty((steps, cells, levels), dtype=np.int8)
        every = np.arange(cells)
        for t in range(steps - 1, -1, -1):
            sensed = np.where(self.senses, gains[t][self.nxt], 0.0).T  # (A, C)
            values = later[index] + own + sensed[..., None]  # (A, C, L)
            choice[t] = values.argmax(0)
            value = values.max(0)
            if levels > 1:  # empty: on a charging cell it waits for the recharge; off one it is lost
                value[:, 0] = np.where(self.home, later[every * levels + self.wait], 0.0)
                choice[t, :, 0] = engine.STAY
            later[:-1] = value.ravel()
        return later[:-1].reshape(cells, levels), choice

    def follow(self, choice: NDArray[np.int8], start: int) -> tuple[NDArray[np.int64], NDArray[np.bool_], float]:
        """The path from ``start`` that takes ``choice``: its actions (T,), the targets it senses (T, m) and
        what it earns the team itself."""
        steps = len(choice)
        actions = np.full(steps, engine.STAY, dtype=np.int64)
        sensed = np.zeros((steps, self.covers.shape[1]), dtype=bool)
        cell, level, own = start, self.full, 0.0
        for t in range(steps):
            if self.full and level == 0:  # empty on a charging cell: it waits
                level = self.wait
                continue
            a = int(choice[t, cell, level])
            actions[t] = a
            if self.senses[cell, a]:
                sensed[t] = self.covers[self.nxt[cell, a]] > 0
            own += float(self.own[cell, a, level])
            level, cell = int(self.after[cell, a, level]), int(self.nxt[cell, a])
            if level < 0:
                break  # lost: it acts and senses no more
        return actions, sensed, own


class _Master:
    """The linear program over the paths found so far: weights per UAV summing to one, each target-step's
    degree d (the paths' sensing, weighted) and reward w under the hull's lines. HiGHS keeps its basis
    between rounds, so a round's new paths cost a few simplex steps, not a new solve."""

    def __init__(self, pairs: int, n: int, lines: list[tuple[float, float]], top: float) -> None:
        import highspy

        self.pairs = pairs
        self.h = h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", 1)
        inf = highspy.kHighsInf
        ids = np.arange(pairs, dtype=np.int32)
        none = np.zeros(0, dtype=np.int32)
        h.addCols(pairs, np.zeros(pairs), np.zeros(pairs), np.full(pairs, float(n)), 0, none, none, np.zeros(0))
        h.addCols(pairs, np.ones(pairs), np.zeros(pairs), np.full(pairs, top), 0, none, none, np.zeros(0))
        # d[i] - sum of the paths' sensing of i = 0
        h.addRows(pairs, np.zeros(pairs), np.zeros(pairs), pairs, ids, ids, np.ones(pairs))
        # the weights of each UAV's paths sum to 1 (their entries come with the paths)
        h.addRows(n, np.ones(n), np.ones(n), 0, none, none, np.zeros(0))
        for a, b in lines:  # w - b d <= a
            entries = np.stack([pairs + ids, ids], axis=1).ravel().astype(np.int32)
            values = np.tile([1.0, -b], pairs)
            h.addRows(pairs, np.full(pairs, -inf), np.full(pairs, a), 2 * pairs, 2 * ids, entries, values)
        h.changeObjectiveSense(highspy.ObjSense.kMaximize)

    def add_path(self, uav: int, sensed: NDArray[np.int64], own: float) -> None:
        """A path of ``uav`` that senses the target-steps ``sensed`` and earns ``own`` itself (energy, loss)."""
        rows = np.r_[sensed, self.pairs + uav].astype(np.int32)
        values = np.r_[-np.ones(len(sensed)), 1.0]
        self.h.addCols(
            1, np.full(1, own), np.zeros(1), np.full(1, np.inf), len(rows), np.zeros(1, np.int32), rows, values
        )

    def solve(self) -> tuple[float, NDArray[np.float64]]:
        """The program's value and each target-step's price: what one more sensing UAV there is worth."""
        import highspy

        self.h.run()
        if self.h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            raise RuntimeError(
                f"the path bound's program failed: {self.h.modelStatusToString(self.h.getModelStatus())}"
            )
        duals = np.asarray(self.h.getSolution().row_dual[: self.pairs])
        return float(self.h.getInfo().objective_function_value), duals

    def weights(self) -> NDArray[np.float64]:
        """Each path's weight in the last solution, in the order added (paths added since have none)."""
        return np.asarray(self.h.getSolution().col_value[2 * self.pairs :])


def _flights(scenario: Scenario, layout: NDArray[np.int64]) -> _Flights:
    w = scenario.width
    cells, covers = cover_matrix(scenario, layout)  # every cell a UAV may fly to, in grid-id order
    moves = cell_moves(scenario, cells[:, 0] + w * cells[:, 1])
    shape = moves.nxt.shape
    home = engine.charger_mask(scenario)[cells[:, 0], cells[:, 1]]
    if scenario.energy:  # charge counted exactly in steps of 1 / q, as the battery oracle counts it
        q = charge_unit(scenario)
        full, recharge = round(scenario.battery * q), round(scenario.recharge * q)
        spent, after, lost = charge_steps(moves, full, recharge, q)
        own = -scenario.energy_cost * spent / q + scenario.penalty_lost * lost
        after, wait = np.where(lost, -1, after), min(recharge, full)
    else:
        after = np.zeros((*shape, 1), dtype=np.int64)
        own, wait = -scenario.energy_cost * moves.energy[..., None], 0
    ids = {(int(x), int(y)): i for i, (x, y) in enumerate(cells)}
    return _Flights(
        nxt=moves.nxt,
        senses=moves.sensing[:, 0].reshape(shape),
        covers=covers.astype(np.float64),
        starts=np.array([ids[(x, y)] for x, y in scenario.start_cells], dtype=np.int64),
        after=after,
        own=own,
        home=home,
        wait=wait,
    )


def path_bound(
    scenario: Scenario,
    targets: NDArray[np.integer] | None = None,
    rounds: int | None = None,
    progress: bool = False,
) -> PathBound:
    """The path bound on the team's episode return on ``targets`` (the scenario's own layout by default),
    after at most ``rounds`` pricing rounds (by default :data:`ROUNDS`, or :data:`BATTERY_ROUNDS` with
    batteries; ``progress``: a bar of the rounds and the bound so far)."""
    from tqdm import tqdm

    rounds = (BATTERY_ROUNDS if scenario.energy else ROUNDS) if rounds is None else rounds
    if rounds < 1:
        raise ValueError(f"the path bound needs at least one round, got {rounds}")
    need_growing_rewards(scenario, "the path bound")
    if scenario.terminate_on_full_coverage:
        raise ConfigError("terminate_on_full_coverage", "the path bound bounds episodes of max_steps steps")
    layout = np.asarray(fixed_layout(scenario) if targets is None else targets, dtype=np.int64).reshape(-1, 2)
    net = _flights(scenario, layout)
    n, m, steps = scenario.n_uavs, len(layout), scenario.max_steps
    gain = reward_gains(scenario)
    lines = [(a, b) for a, b in upper_hull(gain) if b > 0]
    hull = np.array(hull_values(gain))
    degrees = np.arange(n + 1)
    nothing = steps * m * scenario.penalty_uncovered
    pairs = steps * m

    def lagrangian(prices: NDArray[np.float64]) -> tuple[float, NDArray[np.int8]]:
        """The Lagrangian value at ``prices`` (T, m) and the action choices behind it."""
        value, choice = net.best(prices)
        targets_part = (hull[None, None, :] - prices[..., None] * degrees).max(-1).sum()
        return float(targets_part + value[net.starts, net.full].sum()), choice

    columns: list[tuple[int, NDArray[np.int64]]] = []  # (UAV, actions)
    master = _Master(pairs, n, lines, float(gain[-1]))

    def add_paths(choice: NDArray[np.int8]) -> None:
        for u, start in enumerate(net.starts):
            actions, sensed, own = net.follow(choice, int(start))
            columns.append((u, actions))
            master.add_path(u, np.flatnonzero(sensed.ravel()), own)

    # Start from the paths that price every first cover at the hull's first slope.
    first = np.full((steps, m), lines[0][1] if lines else 0.0)
    best_bound, choice = lagrangian(first)
    best_prices = first
    cap = np.inf  # the same team without batteries can do all it can, and its bound comes cheap
    if scenario.energy:
        cap = path_bound(scenario.replace(battery=0.0), layout).value - nothing
    add_paths(choice)
    relaxed, converged, done = -np.inf, False, 0
    bar = tqdm(total=rounds, desc="path bound", unit="round", disable=not progress, leave=False)
    while done < rounds:
        done += 1
        bar.update()
        relaxed, prices = master.solve()
        prices = prices.reshape(steps, m)
        # Price at the program's prices and, to damp their swings, partway to the best bound's prices
        # (Wentges's smoothing); each gives a valid bound and new paths.
        choices = []
        for trial in (prices, SMOOTHING * best_prices + (1 - SMOOTHING) * prices):
            bound, choice = lagrangian(trial)
            choices.append(choice)
            if bound < best_bound:
                best_bound, best_prices = bound, trial
        bar.set_postfix(bound=f"{nothing + min(best_bound, cap):.6g}", paths=f"{nothing + relaxed:.6g}")
        if min(best_bound, cap) - relaxed <= TOLERANCE * max(1.0, abs(relaxed)):
            converged = True
            break
        for choice in choices:
            add_paths(choice)
    bar.close()
    heaviest: dict[int, tuple[float, NDArray[np.int64]]] = {}
    for (u, actions), weight in zip(columns, master.weights()):  # every UAV has paths from the first round
        if u not in heaviest or weight > heaviest[u][0]:
            heaviest[u] = (weight, actions)
    paths = np.stack([heaviest[u][1] for u in range(n)])
    return PathBound(nothing + min(best_bound, cap), nothing + relaxed, done, converged, paths)

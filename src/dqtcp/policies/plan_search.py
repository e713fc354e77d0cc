"""Local search over a team's plan: UAVs move, one at a time or as many as a target lacks, where the plan gains.

A plan is one cell per UAV, all sensing. It is rated with the UAVs on their cells at once, by the world's
own geometry (which cells cover which targets), never by an oracle: first the targets it k-covers, then
the team's reward per step, then its progress (the sum over targets of min(degree, k), which lets the
search cross plateaus where one more UAV completes no target yet), then the steps the UAVs fly to get
there. A move is kept only when it raises that rating, so the search never returns a plan rated below
the one it was given. Two kinds of move: one UAV to the free cell that rates best (a climb, until a
sweep over the UAVs moves none), and, for a target short of k, as many UAVs as it lacks onto cells that
cover it, taken from where they are missed least, followed by a climb (which escapes the plateaus
where no single move completes a target).

Then a weighted search, the breakout method of constraint satisfaction (Morris, 1993) as SAT solvers
weight clauses: every target carries a weight, and each UAV in turn moves to the free cell that adds
most to a weighted count in which a target's i-th UAV (i < k) counts 3^i times its weight, so that
completing a target pays more than starting one. After every sweep the targets still short of k gain
weight and every weight decays toward 1, so the targets the plan keeps missing pull UAVs until one is
completed or another is given up: the way off the plateaus where every single move loses as much as
it gains, and where k = 3 needs three UAVs to move for one target to count. The best plan by the
rating is kept; a walk that finds none better for ``STALE`` sweeps goes back to it. It stops after
``PER_UAV`` sweeps per UAV (``BREAKOUT`` at most), a work limit (the same plan on any machine), or as soon
as every target that enough cells cover is k-covered. Rounds of k-completion moves and a climb polish the best
plan's reward and travel.

Last, kicks (iterated local search): ``KICKED`` UAVs drawn at random move onto free cells, drawn at
random, that cover a target still short of k, and the search runs again from there, a short weighted
search included; a kicked plan is kept only where it rates better. The kicks stop after
``KICK_PATIENCE`` in a row find nothing better, or after ``KICKS // n``. A weighted walk is deterministic and
can circle: on two 12-UAV layouts of seed 7, twenty thousand sweeps stop a target short, where the kicks
reach the maximum.
The draws are seeded, so a plan is the same on any machine.

All of this runs over the distinct sets of targets that cells cover, not over the cells: cells of one
set differ only in the way there, so a set takes as many UAVs as it has cells, and its distance to a
UAV is that of its nearest cell. At 64 UAVs on 64 x 64 that is 450 rows for 3,000 cells. Each set's
UAVs then get its cells by the shortest total way, and a climb over the cells polishes the travel;
the plan given is returned where it rates better still.

It is how a learned plan is finished at play time (``agent.plan_search``): the network proposes, the
search repairs it. Its cost grows with UAVs x sets x targets per sweep.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dqtcp.world import engine
from dqtcp.world.scenario import Scenario

SWEEPS = 50
"""Most sweeps over the UAVs (each moves every UAV at most once); searches end far sooner."""

SIDEWAYS = 2
"""Rounds of k-completion moves that may end on a plan that k-covers as many targets as the best, when
no move k-covers more: a walk along the plateau, from which the next round may climb (the best plan
seen is what the search returns)."""

BREAKOUT = 1000
"""Most sweeps of the weighted search, a work limit (tuned on layouts of seed 7, not the benchmarks' 2026)."""

PER_UAV = 32
"""Sweeps of the weighted search per UAV, below ``BREAKOUT``: a sweep moves each UAV once at most, so a
larger team needs more of them. On layouts of seed 7 the last better plan came at sweep 1 with 8 UAVs,
21 with 12, 120 with 16, 280 with 24 and 863 with 32."""

STALE = 30
"""Sweeps of the weighted search without a better plan before it goes back to the best one."""

DECAY = 0.8
"""Each sweep, every target's weight above 1 keeps this share: a weight stays below 1 + 1 / (1 - DECAY)."""

KICKS = 320
"""The kicks' work limit: n UAVs get ``KICKS // n`` kicks (at least one), since a kick costs more the larger
the team. On layouts of seed 7 with 32 UAVs, every better count came by the tenth kick."""

KICK_PATIENCE = 15
"""Kicks in a row without a better plan after which the kicks stop: a small team gets many kicks, and
where its plan is already the best, all of them would be spent for nothing. Ten stopped one 12-UAV
layout of the tests (seed 22) a kick short of its maximum."""

KICKED = 3
"""UAVs a kick moves: as many as a target lacks at k = 3 (two did worse on seed 7)."""

KICK_SWEEPS = 2
"""Sweeps per UAV of the weighted search after a kick."""


def rating(covers: NDArray[np.bool_], chosen: NDArray[np.int64], scenario: Scenario) -> tuple[int, float, int]:
    """A plan's rating without travel: targets k-covered, reward per step, progress."""
    degree = covers[chosen].sum(0)
    return (
        int((degree >= scenario.k).sum()),
        float(engine.target_rewards(degree, scenario).sum()),
        int(np.minimum(degree, scenario.k).sum()),
    )


def improve(
    covers: NDArray[np.bool_],
    distance: NDArray[np.int64],
    chosen: NDArray[np.int64],
    scenario: Scenario,
    sweeps: int = SWEEPS,
    sideways: int = SIDEWAYS,
    breakout: int | None = None,
    kicks: int | None = None,
) -> NDArray[np.int64]:
    """The plan ``chosen`` (n,) (each UAV's cell, an index into the rows of ``covers`` (C, m)) after
    local search: hill climbing by single moves, then rounds of k-completion moves, each followed by a
    climb: for each target short of k, as many UAVs as it lacks onto cells that cover it (those whose
    leaving costs least). A round keeps every move that rates better; a round that finds none may take
    its best move that k-covers as many targets as the best plan (``sideways`` such rounds at most).
    Then ``breakout`` sweeps of the weighted search (default ``PER_UAV`` per UAV, ``BREAKOUT`` at most;
    0 = none and no kicks), polished by completion rounds and climbs, and ``kicks`` kicks (default
    ``KICKS // n``; 0 = none).
    ``distance`` (n, C) holds each UAV's steps to each cell, the last key of the rating."""
    given = np.asarray(chosen, dtype=np.int64).copy()
    if len(given) == 0 or covers.shape[1] == 0:
        return given
    sets, set_of = np.unique(covers, axis=0, return_inverse=True)
    set_of = set_of.ravel()
    search = _Search(sets, _nearest(distance, set_of, len(sets)), scenario, sweeps, sideways, np.bincount(set_of))
    plan = search.completed(search.climb(set_of[given]))
    breakout = min(BREAKOUT, PER_UAV * len(plan)) if breakout is None else breakout
    if breakout > 0:
        kicks = max(1, KICKS // len(plan)) if kicks is None else kicks
        plan = search.kicked(search.polished(search.breakout(plan, breakout)), kicks)
    cells = _Search(covers, distance, scenario, sweeps, sideways)
    found = cells.climb(_cells_of(plan, set_of, distance))
    return found if not _better(cells.merit(given), cells.merit(found)) else given


def _nearest(distance: NDArray[np.int64], set_of: NDArray[np.int64], count: int) -> NDArray[np.int64]:
    """(n, S) each UAV's steps to the nearest cell of each set."""
    order = np.argsort(set_of, kind="stable")
    return np.minimum.reduceat(distance[:, order], np.searchsorted(set_of[order], np.arange(count)), axis=1)


def _cells_of(plan: NDArray[np.int64], set_of: NDArray[np.int64], distance: NDArray[np.int64]) -> NDArray[np.int64]:
    """A plan of sets (n,) as distinct cells: each set's UAVs on its cells by the shortest total way."""
    from scipy.optimize import linear_sum_assignment

    out = np.empty_like(plan)
    for s in np.unique(plan):
        uavs, cells = np.flatnonzero(plan == s), np.flatnonzero(set_of == s)
        rows, cols = linear_sum_assignment(distance[np.ix_(uavs, cells)])
        out[uavs[rows]] = cells[cols]
    return out


def _key(plan: NDArray[np.int64]) -> bytes:
    """A plan's cells as a set, whoever holds them."""
    return np.sort(plan).tobytes()


class _Search:
    """One layout's plan ratings, and the two kinds of move, over rows (cells, or sets of alike cells)
    that each hold up to ``room`` UAVs (one per cell).

    What a UAV adds from a cell is linear in the cell's row of ``covers``: given the others' degrees,
    each target it covers gains a k-covered target where it had k - 1, the covered gain where it had
    none, and progress where it had fewer than k. So one product (C, m) x (m, 3) rates every cell.
    """

    def __init__(
        self,
        covers: NDArray[np.bool_],
        distance: NDArray[np.int64],
        scenario: Scenario,
        sweeps: int = SWEEPS,
        sideways: int = SIDEWAYS,
        room: NDArray[np.int64] | None = None,
    ) -> None:
        self.covers, self.distance, self.scenario, self.k = covers, distance, scenario, scenario.k
        self.sweeps, self.sideways = sweeps, sideways
        self.room = np.ones(len(covers), dtype=np.int64) if room is None else room
        self.cover_int = covers.astype(np.int16)
        self.coverable = self.room @ self.cover_int >= self.k  # (m,) the targets enough cells cover to k-cover
        self.cover_float = covers.astype(np.float64)
        self.added = _added(scenario)

    def weights(self, degree: NDArray[np.int16]) -> NDArray[np.float64]:
        """(m, 3) what covering each target adds to a plan whose degrees are ``degree`` (m,): a k-covered
        target, reward per step (less the constant penalty), progress."""
        return self.added[np.minimum(degree, self.k)]

    def rated(self, degree: NDArray[np.int16]) -> tuple[NDArray[np.float64], ...]:
        """What each cell adds to a plan whose degrees are ``degree``: the three keys, each (C,)."""
        added = self.cover_float @ self.weights(degree)
        return added[:, 0], added[:, 1], added[:, 2]

    def merit(self, plan: NDArray[np.int64]) -> tuple[float, ...]:
        """:func:`rating`, then the steps the UAVs fly (fewer is better)."""
        travel = int(self.distance[np.arange(len(plan)), plan].sum())
        return (*rating(self.covers, plan, self.scenario), -travel)

    def best_cell(self, degree: NDArray[np.int16], allowed: NDArray[np.bool_], uav: int) -> int:
        """The allowed cell that adds most to a plan of degrees ``degree``: most k-covered targets, then
        reward, then progress, then the nearest to ``uav``."""
        keys = [*self.rated(degree), -self.distance[uav].astype(np.float64)]
        rows = np.flatnonzero(allowed)
        for key in keys:
            values = key[rows]
            top = values.max()
            rows = rows[values >= top - _slack(top)]
            if len(rows) == 1:
                break
        return int(rows[0])

    def completed(self, plan: NDArray[np.int64]) -> NDArray[np.int64]:
        """``plan`` after rounds of k-completion moves, each followed by a climb (see :func:`improve`)."""
        sideways = self.sideways
        best_plan, best = plan, self.merit(plan)
        current, seen = best, {_key(plan)}
        while True:
            improved, level = False, None
            degree = self.cover_int[plan].sum(0)
            for target in np.argsort(-degree, kind="stable"):
                if degree[target] >= self.k:
                    continue
                tried = self.complete(plan, int(target))
                if tried is None:
                    continue
                tried = self.climb(tried)
                merit = self.merit(tried)
                if _better(merit, current):
                    plan, current, improved = tried, merit, True
                    degree = self.cover_int[plan].sum(0)
                elif merit[0] == current[0] and _key(tried) not in seen and (level is None or _better(merit, level[0])):
                    level = (merit, tried)
            if _better(current, best):
                best_plan, best = plan, current
            if improved:
                seen.add(_key(plan))
                continue
            if level is None or sideways <= 0:
                return best_plan
            sideways -= 1
            current, plan = level
            seen.add(_key(plan))

    def breakout(self, plan: NDArray[np.int64], sweeps: int) -> NDArray[np.int64]:
        """The best plan by the rating that ``sweeps`` sweeps of the weighted search meet from ``plan``."""
        k, n = self.k, len(plan)
        counted = 3.0 ** np.arange(k + 1)
        counted[k] = 0.0  # what a target's next UAV adds, by the UAVs it has (a (k+1)-th adds nothing)
        weight = np.ones(self.covers.shape[1])
        coverable = int(self.coverable.sum())
        plan = plan.copy()
        degree = self.cover_int[plan].sum(0)
        best_plan, best = plan.copy(), self.merit(plan)
        stale = 0
        for _ in range(sweeps):
            if best[0] >= coverable:
                break
            held = self.held(plan)
            for i in range(n):
                here = int(plan[i])
                without = degree - self.cover_int[here]
                value = self.cover_float @ (weight * counted[np.minimum(without, k)])
                own = value[here]
                full = held >= self.room
                full[here] = False  # its own row has room for it
                value[full] = -np.inf
                top = value.max()
                if top <= own + _slack(top):
                    continue
                rows = np.flatnonzero(value >= top - _slack(top))
                plan[i] = rows[np.argmin(self.distance[i, rows])]
                held[here] -= 1
                held[plan[i]] += 1
                degree = without + self.cover_int[plan[i]]
            merit = self.merit(plan)
            stale += 1
            if _better(merit, best):
                best_plan, best, stale = plan.copy(), merit, 0
            elif stale >= STALE:
                plan, stale = best_plan.copy(), 0
                degree = self.cover_int[plan].sum(0)
            weight[degree < k] += 1.0
            weight = 1.0 + (weight - 1.0) * DECAY
        return best_plan

    def polished(self, plan: NDArray[np.int64]) -> NDArray[np.int64]:
        """``plan`` after a climb, rounds of k-completion moves and a climb: a weighted walk's best plan
        is the best it met by the rating, not a local optimum of it."""
        return self.climb(self.completed(self.climb(plan)))

    def kicked(self, plan: NDArray[np.int64], kicks: int) -> NDArray[np.int64]:
        """The best plan by the rating that ``kicks`` kicks from ``plan`` reach (see :func:`improve`)."""
        rng = np.random.default_rng(0)
        best, n = self.merit(plan), len(plan)
        idle = 0
        for _ in range(kicks):
            if idle >= KICK_PATIENCE:
                break
            idle += 1
            short = np.flatnonzero((self.cover_int[plan].sum(0) < self.k) & self.coverable)
            if len(short) == 0:
                break
            covering = np.flatnonzero(self.covers[:, rng.choice(short)])
            free = np.repeat(covering, (self.room - self.held(plan))[covering])
            movers = rng.choice(n, size=min(KICKED, n), replace=False)
            if len(free) < len(movers):
                continue
            tried = plan.copy()
            tried[movers] = rng.choice(free, size=len(movers), replace=False)
            tried = self.climb(self.breakout(self.polished(tried), KICK_SWEEPS * n))
            merit = self.merit(tried)
            if _better(merit, best):
                plan, best, idle = tried, merit, 0
        return plan

    def held(self, plan: NDArray[np.int64]) -> NDArray[np.int64]:
        """(rows,) how many UAVs of ``plan`` each row holds."""
        return np.bincount(plan, minlength=len(self.covers))

    def climb(self, plan: NDArray[np.int64]) -> NDArray[np.int64]:
        """Single moves, each UAV in turn to the free cell that rates best, until a sweep moves none."""
        plan = plan.copy()
        degree = self.cover_int[plan].sum(0)
        held = self.held(plan)
        for _ in range(self.sweeps):
            moved = False
            for i in range(len(plan)):
                here = int(plan[i])
                without = degree - self.cover_int[here]
                held[here] -= 1
                best = self.best_cell(without, held < self.room, i)
                held[best] += 1
                if best != here:
                    moved = True
                    plan[i], degree = best, without + self.cover_int[best]
            if not moved:
                break
        return plan

    def complete(self, plan: NDArray[np.int64], target: int) -> NDArray[np.int64] | None:
        """``plan`` with as many more UAVs on cells covering ``target`` as it lacks of k: each taken from
        where its leaving loses the fewest k-covered targets (then the least reward and progress), and put
        on the free covering cell that rates best. None where too few free cells cover it."""
        plan = plan.copy()
        degree = self.cover_int[plan].sum(0)
        held = self.held(plan)
        if int((self.room - held)[self.covers[:, target]].sum()) < self.k - int(degree[target]):
            return None
        for _ in range(self.k - int(degree[target])):
            movable = np.flatnonzero(~self.covers[plan, target])
            if len(movable) == 0:
                return None
            lost = (self.cover_float[plan[movable]] @ self.weights(np.maximum(degree - 1, 0))).tolist()
            u = int(movable[min(range(len(movable)), key=lambda j: lost[j])])
            degree = degree - self.cover_int[plan[u]]
            held[plan[u]] -= 1
            cell = self.best_cell(degree, self.covers[:, target] & (held < self.room), u)
            plan[u] = cell
            held[cell] += 1
            degree = degree + self.cover_int[cell]
        return plan


def _added(scenario: Scenario) -> NDArray[np.float64]:
    """(k + 1, 3) what one more UAV on a target that has d of them (d < k, or k for k and more) adds: a
    k-covered target, reward per step (being covered at all, then k-covered; the constant penalty of
    uncovered targets is left out, as it does not change which plan is better), progress."""
    d = np.arange(scenario.k + 1)
    completes = (d == scenario.k - 1).astype(np.float64)
    covered = (d == 0) * (scenario.reward_partial - scenario.penalty_uncovered)
    reward = covered + completes * (scenario.reward_k - scenario.reward_partial)
    return np.stack([completes, reward, (d < scenario.k).astype(np.float64)], 1)


def _better(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Whether rating ``a`` beats ``b``, reward compared with a tolerance for float sums."""
    for x, y in zip(a, b):
        if abs(x - y) > _slack(x, y):
            return x > y
    return False


def _slack(x: float, y: float = 0.0) -> float:
    """How far apart two float sums of the same terms may lie and still count as equal."""
    return 1e-9 * max(1.0, abs(x), abs(y))

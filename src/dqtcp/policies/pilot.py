"""Pilots: what flies a team to the cells a plan gave it, for the placement baseline and the assign learner.

A pilot turns goals (B, n, 2) into each step's actions. :class:`StepPilot` decides one step at a time
from where the UAVs are; :class:`PlannedPilot` plans every UAV's whole way at once, one after another
in a table of who holds which cell when (prioritised planning), so no move it makes is ever blocked.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp.policies.placement import rewards_grow_with_coverage
from dqtcp.world import engine
from dqtcp.world.scenario import Scenario

CACHED_LAYOUTS = 4096
"""Layouts whose plans a policy keeps; past that it starts afresh (memory stays bounded)."""


class Pilot(Protocol):
    """Anything that flies each UAV to its goal cell and scans there."""

    def fly(self, world: engine.WorldView, goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """Actions (B, n) that take each UAV of ``world`` towards its goal (B, n, 2)."""
        ...

    def distance(self, goal: NDArray[np.int64]) -> NDArray[np.int64]:
        """(W, H) steps from every cell to ``goal`` around no-fly cells."""
        ...


class StepPilot:
    """One step at a time: each UAV steps along the axis with more of the way left (x on ties) and scans
    once there; when every shortening step is held by another UAV, it takes the shortest way around the
    UAVs already parked on their goals, and of two UAVs head-on the later one steps aside. Around no-fly
    zones it only takes steps that shorten its path. With batteries it flies back to the nearest charging
    cell when what is left would barely bring it home, and stays landed there until it holds what the rest
    of the episode can cost, or is full. Large teams can block each other for good (see
    :class:`PlannedPilot`)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self._fields: dict[tuple[int, int], NDArray[np.int64]] = {}
        self._detours: dict[tuple[int, int, tuple[tuple[int, int], ...]], NDArray[np.int64]] = {}

    def fly(self, world: engine.WorldView, goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """Actions (B, n) that take each UAV to its goal cell (B, n, 2) and scan there."""
        sc = self.scenario
        own = world.uav_pos
        placed = goals
        if sc.energy:
            goals, landed = self._recharge(goals, own, world.battery, world.t)
        homing = (goals != placed).any(-1)
        delta = goals - own
        actions = np.full(own.shape[:2], engine.SCAN, dtype=np.int64)
        held = {(b, int(x), int(y)) for b, row in enumerate(own) for x, y in row}
        for b, i in zip(*np.nonzero(np.abs(delta).sum(-1))):
            dx, dy = delta[b, i]
            options = []
            if dx:
                options.append(engine.RIGHT if dx > 0 else engine.LEFT)
            if dy:  # the longer way first, so a UAV that stepped around another does not step back
                options.insert(int(abs(dx) >= abs(dy)), engine.UP if dy > 0 else engine.DOWN)
            if sc.no_fly_mask is not None:
                options = self._shorter(own[b, i], goals[b, i])
            if homing[b, i]:  # a UAV low on battery steps aside rather than wait behind another one
                options += [a for a in self._aside(own[b, i], options) if a not in options]
            free = [a for a in options if (b, *(own[b, i] + engine.MOVES[a]).tolist()) not in held]
            if not free and not homing[b, i]:
                free = self._around(own[b, i], goals[b, i], own[b], goals[b], held, b)
            if not free and options and self._head_on(own[b], delta[b], i, options[0]):
                free = [
                    a
                    for a in self._aside(own[b, i], options)
                    if (b, *(own[b, i] + engine.MOVES[a]).tolist()) not in held
                ]
            actions[b, i] = free[0] if free else engine.STAY
            if free:  # claimed: a later UAV will not move into it too (both moves would be blocked)
                held.add((b, *(own[b, i] + engine.MOVES[free[0]]).tolist()))
        if sc.energy:
            actions[landed] = engine.STAY
        return actions

    def _recharge(
        self,
        goals: NDArray[np.int64],
        own: NDArray[np.int64],
        battery: NDArray[np.float64],
        t: NDArray[np.int64],
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Goals with a charger put in for UAVs that must recharge, and which UAVs stay landed.

        A UAV flies home when what is left would barely bring it back and would not last the episode; it
        takes the nearest charger that no other UAV holds or heads for, lowest battery first. A landed UAV
        stays until it holds what the rest of the episode can cost, or is full: a UAV that tops up only
        that much is back over its targets sooner than one that waits to be full."""
        sc = self.scenario
        out = goals.copy()
        step_cost = max(sc.cost_move, sc.cost_stay, sc.cost_scan)
        margin = (2 + sc.n_uavs) * step_cost
        on_charger = engine.charger_mask(sc)[own[..., 0], own[..., 1]]
        # a battery emptied at the last step still loses its UAV, so "lasts" is strictly more than the rest costs
        lasts = battery > ((sc.max_steps - t) * step_cost)[:, None]
        landed = on_charger & ~lasts & (battery < sc.battery)
        for b in range(own.shape[0]):
            need = [
                i
                for i in range(sc.n_uavs)
                if landed[b, i]
                or (
                    not on_charger[b, i]
                    and not lasts[b, i]
                    and battery[b, i] <= self._nearest_charger(own[b, i], ())[1] * sc.cost_move + margin
                )
            ]
            taken = {(int(x), int(y)) for i, (x, y) in enumerate(own[b]) if i not in need or on_charger[b, i]}
            out[b, landed[b]] = own[b, landed[b]]  # recharging where they are
            for i in sorted((i for i in need if not on_charger[b, i]), key=lambda i: battery[b, i]):
                charger, _ = self._nearest_charger(own[b, i], taken)
                out[b, i] = charger
                taken.add((int(charger[0]), int(charger[1])))
        return out, landed

    def _nearest_charger(
        self, cell: NDArray[np.int64], taken: Collection[tuple[int, int]]
    ) -> tuple[NDArray[np.int64], int]:
        free = [c for c in self.scenario.charger_cells if c not in taken] or list(self.scenario.charger_cells)
        best = min(free, key=lambda c: self.distance(np.array(c))[cell[0], cell[1]])
        return np.array(best, dtype=np.int64), int(self.distance(np.array(best))[cell[0], cell[1]])

    @staticmethod
    def _head_on(own: NDArray[np.int64], delta: NDArray[np.int64], i: int, ahead: int) -> bool:
        """Whether UAV ``i``'s next cell holds an earlier UAV that is heading into ``i``'s cell: each would
        wait for the other for ever, so the later one steps aside."""
        cell = own[i] + engine.MOVES[ahead]
        return any((own[j] == cell).all() and int((delta[j] * (own[i] - own[j])).sum()) > 0 for j in range(i))

    def _aside(self, cell: NDArray[np.int64], options: list[int]) -> list[int]:
        """Moves across the first of ``options`` that stay in the grid and out of no-fly cells."""
        across = (
            (engine.UP, engine.DOWN)
            if options and options[0] in (engine.LEFT, engine.RIGHT)
            else (engine.RIGHT, engine.LEFT)
        )
        out = []
        for a in across:
            x, y = (int(v) for v in cell + engine.MOVES[a])
            if self.scenario.in_grid((x, y)) and (
                self.scenario.no_fly_mask is None or not self.scenario.no_fly_mask[x, y]
            ):
                out.append(a)
        return out

    def _around(
        self,
        cell: NDArray[np.int64],
        goal: NDArray[np.int64],
        own: NDArray[np.int64],
        goals: NDArray[np.int64],
        held: Collection[tuple[int, int, int]],
        b: int,
    ) -> list[int]:
        """The first step of a shortest way to ``goal`` around the UAVs parked on their own goals (the
        ones that will not move out of the way), if that step is free now."""
        parked = tuple((int(x), int(y)) for (x, y), g in zip(own, goals) if x == g[0] and y == g[1])
        key = (int(goal[0]), int(goal[1]), parked)
        if key not in self._detours:  # a UAV held up waits on the same detour for several steps
            if len(self._detours) >= CACHED_LAYOUTS:
                self._detours.clear()
            self._detours[key] = grid_distances(self.scenario, key[:2], parked)
        field = self._detours[key]
        free = [a for a in self._downhill(field, cell) if (b, *(cell + engine.MOVES[a]).tolist()) not in held]
        return free[:1]

    def _shorter(self, cell: NDArray[np.int64], goal: NDArray[np.int64]) -> list[int]:
        """Moves that shorten the path to ``goal`` around no-fly cells, x moves first."""
        return self._downhill(self.distance(goal), cell)

    def _downhill(self, field: NDArray[np.int64], cell: NDArray[np.int64]) -> list[int]:
        """The moves from ``cell`` to a grid cell of smaller ``field`` distance, x moves first."""
        here = field[cell[0], cell[1]]
        out = []
        for a in (engine.RIGHT, engine.LEFT, engine.UP, engine.DOWN):
            x, y = (int(v) for v in cell + engine.MOVES[a])
            if self.scenario.in_grid((x, y)) and field[x, y] < here:
                out.append(a)
        return out

    def distance(self, goal: NDArray[np.int64]) -> NDArray[np.int64]:
        """Steps from every cell to ``goal`` avoiding no-fly cells (breadth-first; kept per goal)."""
        key = (int(goal[0]), int(goal[1]))
        if key not in self._fields:
            self._fields[key] = grid_distances(self.scenario, key)
        return self._fields[key]


def grid_distances(
    scenario: Scenario, goal: tuple[int, int], avoid: Collection[tuple[int, int]] = ()
) -> NDArray[np.int64]:
    """(W, H) fewest moves from each cell to ``goal`` around no-fly cells and the ``avoid`` cells (a
    large number where there is no way)."""
    w, h = scenario.width, scenario.height
    blocked = scenario.no_fly_mask.copy() if scenario.no_fly_mask is not None else np.zeros((w, h), dtype=bool)
    for x, y in avoid:
        if (x, y) != goal:
            blocked[x, y] = True
    far = w * h + 1
    dist = np.full((w, h), far, dtype=np.int64)
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nx, ny = x + dx, y + dy
            if 0 <= nx < w and 0 <= ny < h and not blocked[nx, ny] and dist[nx, ny] == far:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


class PlannedPilot:
    """Plans every UAV's whole way at once, so that no move it makes is blocked (prioritised planning).

    UAVs are planned one after another (the order is :func:`plan_ways`'s). Each takes the earliest way
    to its goal, found by a breadth-first search in space and time through a table of the cells the UAVs
    planned before it hold at each step, under the engine's blocking rule: a move needs its cell free
    now and after. A UAV parks on its goal only where no earlier way passes through it later, and waits
    scanning (staying, where rewards do not grow with coverage). One that cannot reach its goal in the
    episode gets as near as it can. Where the UAVs
    are not where the plan put them (another pilot flew them, or the plan was made for other goals), it
    plans again from where they are. With batteries it flies as :class:`StepPilot` does (recharging is
    not planned).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.steps = StepPilot(scenario)
        self.wait = engine.SCAN if rewards_grow_with_coverage(scenario) else engine.STAY
        self._plans: dict[bytes, list[tuple[int, NDArray[np.int64]]]] = {}

    def distance(self, goal: NDArray[np.int64]) -> NDArray[np.int64]:
        return self.steps.distance(goal)

    def fly(self, world: engine.WorldView, goals: NDArray[np.int64]) -> NDArray[np.int64]:
        sc = self.scenario
        if sc.energy:
            return self.steps.fly(world, goals)
        own = world.uav_pos
        actions = np.full(own.shape[:2], engine.SCAN, dtype=np.int64)
        for b in range(len(own)):
            t = min(sc.max_steps - 1, max(0, int(world.t[b])))
            cells = self.cells(own[b], goals[b], t)
            actions[b] = self._actions(cells[0], cells[1], goals[b])
        return actions

    def cells(self, here: NDArray[np.int64], goals: NDArray[np.int64], t: int) -> NDArray[np.int64]:
        """(max_steps + 1 - t, n, 2) every UAV's planned cell from step ``t`` on, from the cells ``here``
        (n, 2): the plan made before where the UAVs are where it put them, else a new one. A plan is a
        function of the cells and the step it starts from, so a policy restored mid-episode, which keeps
        no plans, flies on exactly where the UAVs followed the plan made at the episode's start."""
        key = goals.tobytes()
        for start, cells in self._plans.get(key, ()):
            if start <= t < start + len(cells) - 1 and (cells[t - start] == here).all():
                return cells[t - start :]
        sc = self.scenario
        start, cells = 0, plan_ways(sc, np.array(sc.start_cells, dtype=np.int64), goals, sc.max_steps)
        if not (cells[t] == here).all():  # only UAVs that flew the plan from the start (a resumed run's) go on with it
            start, cells = t, plan_ways(sc, here, goals, sc.max_steps - t)
        if len(self._plans) >= CACHED_LAYOUTS:
            self._plans.clear()
        kept = self._plans.setdefault(key, [])
        kept[:] = [*kept[-7:], (start, cells)]
        return cells[t - start :]

    def _actions(self, now: NDArray[np.int64], after: NDArray[np.int64], goals: NDArray[np.int64]) -> NDArray[np.int64]:
        delta = after - now
        out = np.where((now == goals).all(-1), engine.SCAN, self.wait).astype(np.int64)
        for a in (engine.UP, engine.DOWN, engine.LEFT, engine.RIGHT):
            out[(delta == engine.MOVES[a]).all(-1) & (delta != 0).any(-1)] = a
        return out


def plan_ways(scenario: Scenario, here: NDArray[np.int64], goals: NDArray[np.int64], steps: int) -> NDArray[np.int64]:
    """(steps + 1, n, 2) a way for every UAV from ``here`` to ``goals`` (n, 2) in which, played in the
    engine, no move is blocked (see :class:`PlannedPilot`); a UAV that cannot reach its goal within
    ``steps`` ends as near to it as it can.

    UAVs not planned yet are obstacles where they are, at every step: so a way planned later always has
    its start cell to stay on, and no UAV is ever squeezed out. The UAVs on their goals go first, then
    the outermost of the team (they are the ones free to leave a crowd), the farthest from their goals
    first. A UAV whose goal another UAV still holds waits until that one is planned, and one that cannot
    reach its goal yet is tried once more after the others.
    """
    n = len(here)
    walls = (
        scenario.no_fly_mask if scenario.no_fly_mask is not None else np.zeros((scenario.width, scenario.height), bool)
    )
    if scenario.no_fly_mask is None:
        far = np.abs(goals - here).sum(-1)
    else:
        far = np.array([_field(scenario, goals[i])[tuple(here[i])] for i in range(n)])
    outer = np.abs(here - here.mean(0)).max(-1)
    pending = sorted(range(n), key=lambda i: (bool(far[i] > 0), -float(outer[i]), -int(far[i]), i))
    waiting = np.zeros(walls.shape, dtype=bool)
    waiting[here[:, 0], here[:, 1]] = True
    held = np.zeros((steps + 1, *walls.shape), dtype=bool)
    ways = np.empty((steps + 1, n, 2), dtype=np.int64)
    tried: set[int] = set()
    while pending:
        i = next((j for j in pending if far[j] == 0 or not waiting[goals[j, 0], goals[j, 1]]), pending[0])
        pending.remove(i)
        waiting[here[i, 0], here[i, 1]] = False
        way, reached = _earliest_way(here[i], goals[i], held | waiting[None], walls)
        if not reached and pending and i not in tried:  # others may clear the way: try it again after them
            tried.add(i)
            pending.append(i)
            waiting[here[i, 0], here[i, 1]] = True
            continue
        held[np.arange(steps + 1), way[:, 0], way[:, 1]] = True
        held[np.arange(steps), way[1:, 0], way[1:, 1]] = True  # a cell it moves into must be empty the step before
        ways[:, i] = way
    return ways


def _field(scenario: Scenario, goal: NDArray[np.int64]) -> NDArray[np.int64]:
    return grid_distances(scenario, (int(goal[0]), int(goal[1])))


def _earliest_way(
    start: NDArray[np.int64], goal: NDArray[np.int64], held: NDArray[np.bool_], walls: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], bool]:
    """(S + 1, 2) one UAV's cells over S steps: the earliest way to ``goal`` that keeps out of the cells
    ``held`` (S + 1, W, H) by others at each step, then parked there; or, where there is none, the way to
    the cell nearest the goal it can hold at the end. A move into a cell needs it free at both ends of
    the step; staying needs the cell free after. The flag says whether it reaches its goal."""
    steps = held.shape[0] - 1
    free = ~held & ~walls[None]
    gx, gy = int(goal[0]), int(goal[1])
    later = np.cumsum(held[::-1, gx, gy])[::-1]  # others holding the goal at this step or after
    reach = np.zeros_like(held)
    reach[0, start[0], start[1]] = True
    end = 0 if later[0] == 0 and (start == goal).all() else -1
    s = 0
    while end < 0 and s < steps:
        r = reach[s]
        moved = np.zeros_like(r)
        moved[1:] |= r[:-1]
        moved[:-1] |= r[1:]
        moved[:, 1:] |= r[:, :-1]
        moved[:, :-1] |= r[:, 1:]
        reach[s + 1] = (r | (moved & free[s])) & free[s + 1]
        if not reach[s + 1].any():  # squeezed out by the ways before it: from here it may be blocked
            break
        s += 1
        if reach[s, gx, gy] and later[s] == 0:
            end = s
    reached = end >= 0
    if reached:
        cell = (gx, gy)
    else:
        end = s
        options = np.argwhere(reach[end])
        cell = tuple(options[np.argmin(np.abs(options - goal).sum(-1))])
    way = np.empty((steps + 1, 2), dtype=np.int64)
    way[end:] = cell
    x, y = cell
    for t in range(end, 0, -1):
        if reach[t - 1, x, y]:
            way[t - 1] = (x, y)
            continue
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            px, py = x + dx, y + dy
            if 0 <= px < reach.shape[1] and 0 <= py < reach.shape[2] and reach[t - 1, px, py] and free[t - 1, x, y]:
                x, y = px, py
                break
        way[t - 1] = (x, y)
    return way, reached

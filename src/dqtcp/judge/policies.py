"""Policies share one protocol: a batch of observations (B, n, D) in, actions (B, n) out.

Learned agents, baselines and oracles all answer it, so evaluation never asks what it runs.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp.world import engine
from dqtcp.world.observation import GRID_CHANNELS, VectorLayout, decode
from dqtcp.world.scenario import Scenario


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


CACHED_LAYOUTS = 4096
"""Layouts whose placements a PlacementPolicy keeps; past that it starts afresh (memory stays bounded)."""


class PlacementPolicy:
    """The greedy heuristic: fly each UAV to a cell of the oracle's best static placement, then scan.

    UAVs are matched to placement cells by the shortest total Manhattan distance from their start
    cells. Each placement cell is then pulled to the cell nearest its UAV's start that still covers at
    least the same targets (no target loses coverage, and the trip is shorter). Each UAV steps along the
    axis with more of the way left (x on ties) and scans once there; when every shortening step is held
    by another UAV, it takes the shortest way around the UAVs already parked on their goals. Around no-fly zones it only takes steps
    that shorten its path. With batteries it flies back to the nearest charging cell when what is left
    would barely bring it home, and stays landed there until full. The placement is solved once per
    layout and kept.

    With ``rematch`` the matching and the pull are redone at every step from where the UAVs are, so
    the action is a function of the observation alone, whatever the UAVs did before: a teacher that
    can label any state a learner reaches (DAgger), not only the states of its own episodes.
    """

    def __init__(self, scenario: Scenario, objective: str = "reward", rematch: bool = False) -> None:
        self.scenario = scenario
        self.objective = objective
        self.rematch = rematch
        self._goals: dict[bytes, NDArray[np.int64]] = {}
        self._cells: dict[bytes, NDArray[np.int64]] = {}
        self._options: dict[tuple[bytes, int], NDArray[np.int64]] = {}
        self._fields: dict[tuple[int, int], NDArray[np.int64]] = {}
        self._detours: dict[tuple[int, int, tuple[tuple[int, int], ...]], NDArray[np.int64]] = {}

    def goals(self, targets: NDArray[np.int64], uavs: NDArray[np.int64] | None = None) -> NDArray[np.int64]:
        """Each UAV's goal cell (n, 2) for one layout: matched from the start cells (kept per layout),
        or from the cells ``uavs`` (n, 2) where the UAVs are now."""
        key = targets.tobytes()
        if uavs is None and key in self._goals:
            return self._goals[key]
        from scipy.optimize import linear_sum_assignment

        cells = self._placement(targets)
        starts = np.array(self.scenario.start_cells, dtype=np.int64) if uavs is None else uavs
        cost = np.abs(starts[:, None, :] - cells[None, :, :]).sum(-1)
        rows, cols = linear_sum_assignment(cost)
        goals = self._pulled(cells[cols[np.argsort(rows)]], starts, targets)
        if uavs is None:
            self._goals[key] = goals
        return goals

    def _placement(self, targets: NDArray[np.int64]) -> NDArray[np.int64]:
        """The oracle's placement cells (n, 2) for one layout, solved once and kept."""
        key = targets.tobytes()
        if key not in self._cells:
            if len(self._cells) >= CACHED_LAYOUTS:
                self._cells.clear()
                self._goals.clear()
            from dqtcp.judge.oracle import best_placement

            self._cells[key] = np.array(best_placement(self.scenario, targets, self.objective).cells, dtype=np.int64)
        return self._cells[key]

    def _covering(self, targets: NDArray[np.int64], goal: NDArray[np.int64]) -> NDArray[np.int64]:
        """The cells (c, 2) that cover every target ``goal`` covers, in the cover matrix's order."""
        sc = self.scenario
        key = (targets.tobytes(), int(goal[1]) * sc.width + int(goal[0]))
        if key not in self._options:
            from dqtcp.judge.oracle import cover_matrix

            if len(self._options) >= CACHED_LAYOUTS * sc.n_uavs:  # training meets a new layout every episode
                self._options.clear()
            cells, covers = cover_matrix(sc, targets)
            need = covers[np.flatnonzero((cells == goal).all(1))[0]]
            self._options[key] = cells[(covers | ~need).all(1)]
        return self._options[key]

    def _pulled(
        self, goals: NDArray[np.int64], starts: NDArray[np.int64], targets: NDArray[np.int64]
    ) -> NDArray[np.int64]:
        """Each goal moved to the free cell nearest its UAV's start that covers all the goal covers
        (the first such cell in the cover matrix's order on ties; the goal itself where none is nearer)."""
        out = goals.copy()
        for i, goal in enumerate(goals):
            options = self._covering(targets, goal)
            free = ~(options[:, None, :] == np.delete(out, i, axis=0)[None]).all(-1).any(-1)
            options = options[free]
            if self.scenario.no_fly_mask is None:  # the way around nothing is the Manhattan distance
                distance = np.abs(options - starts[i]).sum(-1)
                here = int(np.abs(goal - starts[i]).sum())
            else:
                field = self._distance(starts[i])
                distance, here = field[options[:, 0], options[:, 1]], int(field[goal[0], goal[1]])
            if len(options) and distance.min() < here:
                out[i] = options[int(np.argmin(distance))]
        return out

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        own, targets, _ = decode(obs, self.scenario)
        goals = np.stack([self.goals(t, own[b] if self.rematch else None) for b, t in enumerate(targets)])
        return self.fly(obs, goals)

    def fly(self, obs: NDArray[np.float32], goals: NDArray[np.int64]) -> NDArray[np.int64]:
        """Actions (B, n) that take each UAV to its goal cell (B, n, 2) and scan there: the flight of
        this heuristic, for any choice of goals (a learned one too)."""
        sc = self.scenario
        own, _, _ = decode(obs, sc)
        placed = goals
        if sc.energy:
            goals = self._recharge(goals, own, decode_battery(obs, sc) * sc.battery)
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
            home = engine.charger_mask(sc)[own[..., 0], own[..., 1]] & (goals == own).all(-1)
            actions[home & (decode_battery(obs, sc) < 1.0)] = engine.STAY
        return actions

    def _recharge(
        self, goals: NDArray[np.int64], own: NDArray[np.int64], battery: NDArray[np.float64]
    ) -> NDArray[np.int64]:
        """Goals with a charger put in for UAVs that must recharge (or are recharging): the nearest
        charger that no other UAV holds or heads for, lowest battery first."""
        sc = self.scenario
        out = goals.copy()
        margin = (2 + sc.n_uavs) * max(sc.cost_move, sc.cost_stay, sc.cost_scan)
        on_charger = engine.charger_mask(sc)[own[..., 0], own[..., 1]]
        for b in range(own.shape[0]):
            home = [self._nearest_charger(own[b, i], ())[1] for i in range(sc.n_uavs)]
            need = [
                i
                for i in range(sc.n_uavs)
                if (on_charger[b, i] and battery[b, i] < sc.battery) or battery[b, i] <= home[i] * sc.cost_move + margin
            ]
            taken = {(int(x), int(y)) for i, (x, y) in enumerate(own[b]) if i not in need or on_charger[b, i]}
            for i in need:
                if on_charger[b, i]:
                    out[b, i] = own[b, i]  # recharging where it is
            for i in sorted((i for i in need if not on_charger[b, i]), key=lambda i: battery[b, i]):
                charger, _ = self._nearest_charger(own[b, i], taken)
                out[b, i] = charger
                taken.add((int(charger[0]), int(charger[1])))
        return out

    def _nearest_charger(
        self, cell: NDArray[np.int64], taken: Collection[tuple[int, int]]
    ) -> tuple[NDArray[np.int64], int]:
        free = [c for c in self.scenario.charger_cells if c not in taken] or list(self.scenario.charger_cells)
        best = min(free, key=lambda c: self._distance(np.array(c))[cell[0], cell[1]])
        return np.array(best, dtype=np.int64), int(self._distance(np.array(best))[cell[0], cell[1]])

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
        return self._downhill(self._distance(goal), cell)

    def _downhill(self, field: NDArray[np.int64], cell: NDArray[np.int64]) -> list[int]:
        """The moves from ``cell`` to a grid cell of smaller ``field`` distance, x moves first."""
        here = field[cell[0], cell[1]]
        out = []
        for a in (engine.RIGHT, engine.LEFT, engine.UP, engine.DOWN):
            x, y = (int(v) for v in cell + engine.MOVES[a])
            if self.scenario.in_grid((x, y)) and field[x, y] < here:
                out.append(a)
        return out

    def _distance(self, goal: NDArray[np.int64]) -> NDArray[np.int64]:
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
    from collections import deque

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


def decode_battery(obs: NDArray[np.float32], scenario: Scenario) -> NDArray[np.float64]:
    """Each UAV's battery as a share of its capacity (B, n), read from its observation."""
    if scenario.observation == "grid":
        return obs[:, :, GRID_CHANNELS + 1, 0, 0].astype(np.float64)
    battery = VectorLayout.of(scenario).battery
    if battery is None:
        raise ValueError("the scenario has no battery")
    return obs[:, :, battery].astype(np.float64)


class OraclePolicy:
    """The oracle's optimal plan of each layout, step by step: the dynamic program's with one UAV, the
    team episode program's with several (the best plan found within ``time_limit`` seconds)."""

    def __init__(self, scenario: Scenario, time_limit: float = 60.0) -> None:
        self.scenario = scenario
        self.time_limit = time_limit
        self._plans: dict[bytes, NDArray[np.int64]] = {}

    def plan(self, targets: NDArray[np.int64]) -> NDArray[np.int64]:
        """The joint plan (T, n) for one layout, solved once and kept."""
        key = targets.tobytes()
        if key not in self._plans:
            if self.scenario.n_uavs == 1:
                from dqtcp.judge.oracle import solve_single

                actions = np.array(solve_single(self.scenario, targets).actions, dtype=np.int64)[:, None]
            else:
                from dqtcp.judge.team_oracle import episode_optimum

                actions = episode_optimum(self.scenario, targets, time_limit=self.time_limit).actions
            self._plans[key] = actions.reshape(-1, self.scenario.n_uavs)
        return self._plans[key]

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.int64]:
        _, targets, left = decode(obs, self.scenario)
        steps = self.scenario.max_steps
        out = np.full((len(obs), self.scenario.n_uavs), engine.SCAN, dtype=np.int64)
        for b, layout in enumerate(targets):
            t = round((1.0 - left[b]) * steps)
            plan = self.plan(layout)
            if t < len(plan):
                out[b] = plan[t]
        return out

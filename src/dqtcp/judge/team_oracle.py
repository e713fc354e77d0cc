"""The team's exact episode optimum: n UAVs over T steps, travel and blocking included (an integer program).

The static placement (:func:`dqtcp.policies.placement.best_placement`) bounds one step and ignores the way
there. This program plans the whole episode in a time-expanded network of cells:

- ``X[c, t]``: a UAV holds cell c at time t (0 or 1, the start cells at t = 0);
- ``F[c, a, t]``: the UAV on c takes action a at step t (stay, scan, or a move to a free neighbour);
- flow: the UAV on c takes one action, and the UAVs on c at t + 1 are exactly those that moved or
  stayed into it;
- no blocking: a cell held at t receives no move at t, and no cell receives two. A blocked move leaves
  the same positions and sensing as staying, so some optimal plan never makes one, and the optimum
  over these plans is the optimum over all;
- coverage: the degree d of target j at step t is the number of UAVs sensing within R of it, and its
  reward above uncovered, g(d), one continuous variable under the lines of g's upper hull
  (:mod:`dqtcp.judge.degree_reward`). Where g is concave in d (the paper's rewards, k <= 2) that is
  exact at integer flows and the relaxation is nearly the optimum; where it is not, two indicators per
  target and step (covered at all, k-covered) carry g and the hull cuts their relaxation.

UAVs are alike except for their start cells, so one flow carries them all; the plan per UAV is read back
by following each start cell's flow. HiGHS solves it. Before it, the path bound
(:mod:`dqtcp.judge.path_bound`) is tried: where its own plan earns it, nothing is left to prove. Where the
program stops at a limit the result carries the best plan found, the tighter of the two bounds and the
gap, never a silent approximation.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import ConfigError
from dqtcp.judge.degree_reward import hull_values, need_growing_rewards, reward_gains, upper_hull
from dqtcp.judge.path_bound import PathBound, path_bound
from dqtcp.policies.baselines import PlacementPolicy
from dqtcp.policies.placement import best_placement, cover_matrix
from dqtcp.world import engine
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.observation import observe
from dqtcp.world.scenario import Scenario

OBJECTIVES = ("reward", "k_coverage")
NODE_LIMIT = 5000
"""Branch-and-bound nodes a team program may explore: a work limit, so that the same call gives the
same plan, bound and proven flag on an idle and on a loaded machine (the wall-clock ``time_limit`` is
only the last cap, and the answer says when it was the one that stopped)."""


def stopped_by(status: int, message: str) -> str:
    """What ended a HiGHS solve, from scipy's status and message."""
    if status == 0:
        return "proven"
    if "Time limit" in message:
        return "time"
    if "Solution limit" in message or "Node limit" in message or "Iteration limit" in message:
        return "nodes"  # HiGHS reports its node limit as its solution limit
    return "solver"


@dataclasses.dataclass(frozen=True)
class TeamPlan:
    """The best joint plan found for one layout, and how far from optimal it can be."""

    value: float
    """The plan's objective: its episode return, or with the k-coverage objective the targets it
    k-covers at the last step."""
    bound: float
    """The solver's upper bound on the optimal objective (equal to ``value`` when solved)."""
    actions: NDArray[np.int64]
    """(T, n) the plan's joint actions; replayed in the engine they earn ``episode_return``."""
    episode_return: float
    k_covered_end: int
    """Targets k-covered at the last step of the plan."""
    seconds: float
    stopped_by: str = "proven"
    """What ended the solve: ``proven`` (optimal), ``nodes`` (the work limit, the same on any machine),
    ``time`` (the wall-clock cap, which a loaded machine reaches sooner) or ``solver`` (another stop)."""

    @property
    def gap(self) -> float:
        """(bound - value) / max(1, |bound|): 0 when the plan is proven optimal."""
        return max(0.0, self.bound - self.value) / max(1.0, abs(self.bound))

    @property
    def optimal(self) -> bool:
        return self.gap <= 1e-6

    def to_dict(self) -> dict[str, object]:
        return {
            "value": self.value,
            "bound": self.bound,
            "gap": self.gap,
            "optimal": self.optimal,
            "episode_return": self.episode_return,
            "k_covered_end": self.k_covered_end,
            "seconds": self.seconds,
            "stopped_by": self.stopped_by,
            "actions": self.actions.tolist(),
        }

    @classmethod
    def from_dict(cls, saved: dict[str, Any]) -> TeamPlan:
        """A plan back from :meth:`to_dict`'s data (KeyError, TypeError or ValueError where it is not)."""
        return cls(
            value=float(saved["value"]),
            bound=float(saved["bound"]),
            actions=np.asarray(saved["actions"], dtype=np.int64),
            episode_return=float(saved["episode_return"]),
            k_covered_end=int(saved["k_covered_end"]),
            seconds=float(saved["seconds"]),
            stopped_by=str(saved["stopped_by"]),
        )


def _layout(scenario: Scenario, targets: NDArray[np.integer] | None) -> NDArray[np.int64]:
    """The target cells (m, 2) to plan for: ``targets``, or the scenario's own layout."""
    return np.asarray(fixed_layout(scenario) if targets is None else targets, dtype=np.int64).reshape(-1, 2)


def _pinned(scenario: Scenario, layout: NDArray[np.int64]) -> Scenario:
    """The scenario with ``layout`` as its explicit targets, for the engine to replay plans on."""
    return scenario.replace(layout="explicit", targets=[list(map(int, t)) for t in layout])


def _check(scenario: Scenario) -> None:
    if scenario.battery > 0 or scenario.energy_cost != 0:
        raise ConfigError("battery", "the team episode oracle plans without energy (battery = 0, energy_cost = 0)")
    need_growing_rewards(scenario, "the team episode oracle")
    if scenario.terminate_on_full_coverage:
        raise ConfigError("terminate_on_full_coverage", "the team episode oracle plans episodes of max_steps steps")


def episode_optimum(
    scenario: Scenario,
    targets: NDArray[np.integer] | None = None,
    objective: str = "reward",
    time_limit: float = 60.0,
    node_limit: int = NODE_LIMIT,
    precomputed: PathBound | None = None,
) -> TeamPlan:
    """The best joint plan of the scenario's n UAVs over its ``max_steps`` steps on one layout.

    ``objective`` is ``"reward"`` (the largest episode return) or ``"k_coverage"`` (the most targets
    k-covered at the last step, ties broken by return): the reachable maximum of the paper's Fig. 6
    metric, travel included. The solve stops at ``node_limit`` branch-and-bound nodes (the same answer
    anywhere) or, as a last cap, after ``time_limit`` seconds; :attr:`TeamPlan.stopped_by` says which.
    ``precomputed`` is the layout's :func:`~dqtcp.judge.path_bound.path_bound`, where the caller has it
    already (with the reward objective the solve computes it otherwise).
    """
    from scipy import sparse
    from scipy.optimize import Bounds, LinearConstraint

    from dqtcp.policies.highs import milp

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    _check(scenario)
    started = time.perf_counter()
    layout = _layout(scenario, targets)
    along = None
    if objective == "reward":  # the path bound is quick; where its own plan earns it, nothing is left to prove
        along = path_bound(scenario, layout) if precomputed is None else precomputed
        paths = along.paths.T
        earned, k_end = replay(scenario, layout, paths)
        if earned >= along.value - 1e-9 * max(1.0, abs(along.value)):
            return TeamPlan(earned, earned, paths, earned, k_end, time.perf_counter() - started)
    cells, covers = cover_matrix(scenario, layout)  # (C, 2), (C, m)
    n_cells, m, steps, k = len(cells), len(layout), scenario.max_steps, scenario.k
    index = {(int(x), int(y)): i for i, (x, y) in enumerate(cells)}
    # The actions worth planning from each cell: moves to a cell in the grid (off it is a blocked move)
    # and scan. Staying is scanning without the sensing, and sensing only ever adds reward here.
    options: list[list[tuple[int, int]]] = []
    for x, y in cells:
        here = []
        for a in (engine.UP, engine.DOWN, engine.LEFT, engine.RIGHT):
            dest = index.get((int(x + engine.MOVES[a][0]), int(y + engine.MOVES[a][1])))
            if dest is not None:
                here.append((a, dest))
        here.append((engine.SCAN, index[(int(x), int(y))]))
        options.append(here)
    starts = [index[(int(x), int(y))] for x, y in scenario.start_cells]
    reach = _reachable(options, starts, steps)  # (T + 1, C) cells some UAV can hold at time t

    # Variable numbering: X[c, t] for reachable (c, t), then F[c, a, t], then the reward terms.
    x_id = -np.ones((steps + 1, n_cells), dtype=np.int64)
    x_id[reach] = np.arange(int(reach.sum()))
    count = int(reach.sum())
    f_rows: list[tuple[int, int, int, int]] = []  # (variable, t, from cell, to cell)
    f_action: list[int] = []
    for t in range(steps):
        for c in np.flatnonzero(reach[t]):
            for a, dest in options[c]:
                if reach[t + 1, dest]:
                    f_rows.append((count, t, int(c), dest))
                    f_action.append(a)
                    count += 1
    f = np.array(f_rows, dtype=np.int64).reshape(-1, 4)
    acts = np.array(f_action, dtype=np.int64)
    # Per target and step the reward above uncovered, g(degree), concave in the paper's rewards: then
    # one continuous w[t, j] under the lines of g's upper hull is exact at integer flows, and the
    # program's relaxation is tight. Where g is not concave, indicators (covered, k-covered) carry it
    # and the hull still cuts their relaxation.
    gain = reward_gains(scenario)
    hull = upper_hull(gain)
    concave = all(h <= g + 1e-9 for h, g in zip(hull_values(gain), gain))
    w = count + np.arange(steps * m).reshape(steps, m)
    count += steps * m
    if not concave:  # only with k > 1: with k = 1, g is 0 then one level, always concave
        z1 = count + np.arange(steps * m).reshape(steps, m)
        zk = count + steps * m + np.arange(steps * m).reshape(steps, m)
        count += 2 * steps * m
    last = count + np.arange(m) if objective == "k_coverage" else None  # k-covered at the last step
    count += m if last is not None else 0

    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    lo: list[float] = []
    hi: list[float] = []

    def constraint(entries: list[tuple[int, float]], low: float, high: float) -> None:
        r = len(lo)
        for col, val in entries:
            rows.append(r)
            cols.append(int(col))
            vals.append(val)
        lo.append(low)
        hi.append(high)

    by_source: dict[tuple[int, int], list[int]] = {}
    by_dest: dict[tuple[int, int], list[int]] = {}
    arrivals: dict[tuple[int, int], list[int]] = {}
    sensing: dict[tuple[int, int], list[int]] = {}  # (t, cell) -> variables that sense from it at step t
    for (var, t, src, dest), a in zip(f, acts):
        by_source.setdefault((t, src), []).append(var)
        by_dest.setdefault((t, dest), []).append(var)
        if src != dest:
            arrivals.setdefault((t, dest), []).append(var)
        if scenario.sensing == "always" or a == engine.SCAN:
            sensing.setdefault((t, dest), []).append(var)
    for t in range(steps + 1):
        for c in np.flatnonzero(reach[t]):
            xv = int(x_id[t, c])
            if t == 0:
                held = float(starts.count(int(c)))
                constraint([(xv, 1.0)], held, held)
            if t < steps:  # the UAV on c takes one action
                constraint([(xv, 1.0)] + [(v, -1.0) for v in by_source.get((t, int(c)), [])], 0.0, 0.0)
                # no blocking: a held cell receives no move, no cell receives two
                constraint([(xv, 1.0)] + [(v, 1.0) for v in arrivals.get((t, int(c)), [])], 0.0, 1.0)
            if t > 0:  # the UAVs on c at t came from step t - 1
                constraint([(xv, 1.0)] + [(v, -1.0) for v in by_dest.get((t - 1, int(c)), [])], 0.0, 0.0)
    upper = np.ones(count)
    upper[w.ravel()] = gain[-1]
    for t in range(steps):
        for j in range(m):
            degree = [(v, 1.0) for c in np.flatnonzero(covers[:, j]) for v in sensing.get((t, int(c)), [])]
            for intercept, slope in hull:  # w <= intercept + slope * degree
                if slope > 0:
                    constraint([(int(w[t, j]), 1.0)] + [(v, -slope) for v, _ in degree], -np.inf, intercept)
            if not concave:  # w is what the indicators earn
                pays = [(int(z1[t, j]), -gain[1]), (int(zk[t, j]), -(gain[-1] - gain[1]))]
                constraint([(int(w[t, j]), 1.0), *pays], -np.inf, 0.0)
                constraint([*degree, (int(z1[t, j]), -1.0)], 0.0, np.inf)  # covered only if degree >= 1
                constraint([*degree, (int(zk[t, j]), -float(k))], 0.0, np.inf)  # k-covered only if degree >= k
                constraint([(int(zk[t, j]), 1.0), (int(z1[t, j]), -1.0)], -np.inf, 0.0)
            if last is not None and t == steps - 1:
                constraint([*degree, (int(last[j]), -float(k))], 0.0, np.inf)

    reward = np.zeros(count)
    reward[w.ravel()] = 1.0
    base = steps * m * scenario.penalty_uncovered
    integral = np.ones(count)
    integral[w.ravel()] = 0.0  # integer wherever the flows are
    if objective == "reward":
        cost = -reward
    else:
        scale = 0.5 / (float(gain[-1]) * steps * m + 1.0)  # the whole return counts less than one target
        cost = -scale * reward
        cost[last] -= 1.0
    matrix = sparse.csr_array((vals, (rows, cols)), shape=(len(lo), count))
    res = milp(
        cost,
        constraints=LinearConstraint(matrix, lo, hi),
        integrality=integral,
        bounds=Bounds(0, upper),
        options={"time_limit": float(time_limit), "node_limit": int(node_limit), "disp": False},
    )
    solved = res.status == 0
    candidates = [] if res.x is None else [_read_plan(f, acts, res.x > 0.5, starts, steps)]
    if not solved:  # stopped early: the greedy baseline's episode, or the path bound's, may be the better plan
        candidates.append(greedy_plan(scenario, layout, objective))
        candidates += [along.paths.T] if along is not None else []
    scored = [(replay(scenario, layout, plan), plan) for plan in candidates]
    (episode_return, k_end), plan = max(scored, key=lambda s: s[0][0] if objective == "reward" else (s[0][1], s[0][0]))
    raw = getattr(res, "mip_dual_bound", None)
    dual = float(raw) if raw is not None and np.isfinite(raw) else np.nan
    static = best_placement(scenario, layout, objective)  # the best single step bounds every step
    if objective == "reward":
        value = episode_return
        bound = min(base - dual if np.isfinite(dual) else np.inf, static.step_reward * steps)
        bound = min(bound, along.value) if along is not None else bound
    else:  # the scaled return adds less than one target, so the k-covered count is at most -dual
        value = float(k_end)
        bound = min(float(np.floor(-dual + 1e-6)) if np.isfinite(dual) else np.inf, float(static.k_covered))
    bound = value if solved else max(bound, value)
    stop = "proven" if bound <= value + 1e-9 else stopped_by(res.status, str(res.message))
    return TeamPlan(value, bound, plan, episode_return, k_end, time.perf_counter() - started, stop)


def reachable_k_covered(
    scenario: Scenario,
    targets: NDArray[np.integer] | None = None,
    time_limit: float = 60.0,
    node_limit: int = NODE_LIMIT,
) -> TeamPlan:
    """The most targets any team can k-cover at the last step of an episode (the reachable maximum of
    the paper's Fig. 6), with a plan that reaches it.

    No step k-covers more than the best static placement, so a greedy baseline's episode that ends at
    that maximum proves it at once, with the greedy plan (so ties are then not broken by return, as
    :func:`episode_optimum` breaks them); only where it does not is the k-coverage program solved.
    """
    _check(scenario)
    started = time.perf_counter()
    layout = _layout(scenario, targets)
    static = best_placement(scenario, layout, "k_coverage").k_covered
    plan = greedy_plan(scenario, layout, "k_coverage")
    episode_return, k_end = replay(scenario, layout, plan)
    if k_end >= static:
        return TeamPlan(float(k_end), float(static), plan, episode_return, k_end, time.perf_counter() - started)
    return episode_optimum(scenario, layout, "k_coverage", time_limit, node_limit)


def _reachable(options: list[list[tuple[int, int]]], starts: list[int], steps: int) -> NDArray[np.bool_]:
    reach = np.zeros((steps + 1, len(options)), dtype=bool)
    reach[0, starts] = True
    for t in range(steps):
        for c in np.flatnonzero(reach[t]):
            for _, dest in options[c]:
                reach[t + 1, dest] = True
    return reach


def _read_plan(
    f: NDArray[np.int64], acts: NDArray[np.int64], chosen: NDArray[np.bool_], starts: list[int], steps: int
) -> NDArray[np.int64]:
    """Each UAV's actions, by following the one flow from its start cell (cells hold one UAV at most)."""
    taken = {(int(t), int(src)): (int(a), int(dest)) for (var, t, src, dest), a in zip(f, acts) if chosen[var]}
    plan = np.empty((steps, len(starts)), dtype=np.int64)
    where = list(starts)
    for t in range(steps):
        for u, c in enumerate(where):
            a, dest = taken[(t, c)]
            plan[t, u] = a
            where[u] = dest
    return plan


def greedy_plan(scenario: Scenario, layout: NDArray[np.int64], objective: str) -> NDArray[np.int64]:
    """The greedy placement baseline's joint actions on this layout (a feasible plan, if not a good one)."""
    fixed = _pinned(scenario, layout)
    world, policy = engine.World(fixed, batch=1), PlacementPolicy(fixed, objective)
    plan = np.empty((scenario.max_steps, scenario.n_uavs), dtype=np.int64)
    for t in range(scenario.max_steps):
        plan[t] = policy.act(observe(world), world.view())[0]
        world.step(plan[t][None, :])
    return plan


def replay(scenario: Scenario, layout: NDArray[np.int64], plan: NDArray[np.int64]) -> tuple[float, int]:
    """The plan played in the engine: its return and the targets k-covered at the last step."""
    world = engine.World(_pinned(scenario, layout), batch=1)
    for actions in plan:
        world.step(actions[None, :])
    return float(world.ep_return[0]), int((world.degree[0] >= scenario.k).sum())


def exhaustive_optimum(scenario: Scenario, targets: NDArray[np.integer] | None = None) -> float:
    """The best episode return by playing every joint action sequence in the engine (tiny cases only).
    It is the engine itself, so it holds for every setting (batteries too): the specification both
    programs are tested against."""
    if scenario.terminate_on_full_coverage:
        raise ConfigError("terminate_on_full_coverage", "exhaustive search plays episodes of max_steps steps")
    n, steps = scenario.n_uavs, scenario.max_steps
    joint = engine.N_ACTIONS**n
    if joint**steps > 3_000_000:
        raise ValueError("too many joint plans to enumerate; use episode_optimum")
    sc = _pinned(scenario, _layout(scenario, targets))
    plans = np.array(np.unravel_index(np.arange(joint**steps), (joint,) * steps)).T  # (P, T) joint indices
    world = engine.World(sc, batch=len(plans))
    for t in range(steps):
        per_uav = np.array(np.unravel_index(plans[:, t], (engine.N_ACTIONS,) * n)).T  # (P, n)
        world.step(per_uav)
    return float(world.ep_return.max())

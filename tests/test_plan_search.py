"""The plan search (dqtcp.policies.plan_search): never a worse plan, UAVs on distinct cells, and the
moves a single UAV cannot make."""

import itertools

import numpy as np
import pytest
import torch

from dqtcp.judge import heldout
from dqtcp.learn.assignment import AssignmentPolicy, CandidateQNetwork, Planner
from dqtcp.policies.placement import cover_matrix, max_k_covered
from dqtcp.policies.plan_search import improve, rating
from dqtcp.world.scenario import Scenario


def _index(cells: np.ndarray, plan: list[tuple[int, int]]) -> np.ndarray:
    where = {(int(x), int(y)): i for i, (x, y) in enumerate(cells)}
    return np.array([where[c] for c in plan])


def test_two_uavs_leave_a_target_they_k_cover_for_a_cell_that_lets_them_k_cover_two() -> None:
    # Both UAVs watch A; one cell's neighbourhood watches B and C. Moving one UAV alone loses A and
    # k-covers nothing, so no single move helps: the search must move both.
    sc = Scenario(
        width=12,
        height=12,
        n_uavs=2,
        k=2,
        n_targets=3,
        radius=1.0,
        layout="explicit",
        targets=((1, 1), (8, 8), (9, 8)),
        base=(5, 5),
        objective="k_coverage",
    )
    targets = np.array(sc.targets)
    cells, covers = cover_matrix(sc, targets)
    start = _index(cells, [(1, 1), (1, 2)])
    distance = np.abs(np.array(sc.start_cells)[:, None, :] - cells[None]).sum(-1)
    assert rating(covers, start, sc)[0] == 1
    plan = improve(covers, distance, start, sc)
    assert rating(covers, plan, sc)[0] == 2 and len(set(plan.tolist())) == 2
    assert covers[plan][:, 1:].all()  # both on cells that watch B and C


def test_of_cells_that_cover_the_same_targets_each_uav_takes_the_nearest_free_one() -> None:
    # The search runs over sets of targets, not cells: the cells of a set must still go to the UAVs by
    # the shortest way, one UAV each. Three UAVs, k = 3, one target: every cell near it is alike.
    sc = Scenario(
        width=16,
        height=16,
        n_uavs=3,
        k=3,
        n_targets=1,
        radius=2.0,
        layout="explicit",
        targets=((12, 12),),
        base=(2, 2),
        objective="k_coverage",
    )
    cells, covers = cover_matrix(sc, np.array(sc.targets))
    starts = np.array(sc.start_cells)
    distance = np.abs(starts[:, None, :] - cells[None]).sum(-1)
    plan = improve(covers, distance, np.flatnonzero(~covers[:, 0])[:3], sc)
    assert len(set(plan.tolist())) == 3 and covers[plan, 0].all()
    covering = np.flatnonzero(covers[:, 0])
    fewest = min(distance[np.arange(3), list(p)].sum() for p in itertools.permutations(covering, 3))
    assert distance[np.arange(3), plan].sum() == fewest


@pytest.mark.parametrize("n, k, m, side", [(6, 2, 8, 16), (12, 3, 15, 24)])
def test_search_never_rates_a_plan_below_the_one_it_was_given(n: int, k: int, m: int, side: int) -> None:
    sc = Scenario(n_uavs=n, k=k, n_targets=m, width=side, height=side, layout="random", objective="k_coverage")
    planner = Planner(sc)
    rng = np.random.default_rng(3)
    for targets in heldout.heldout_layouts(sc, 12, seed=5):
        cells, covers, _ = planner.plan_cells(targets, np.array(sc.start_cells))
        start = rng.choice(len(cells), size=n, replace=False)
        distance = planner._distances(cells)
        plan = improve(covers, distance, start, sc)
        assert len(set(plan.tolist())) == n  # one UAV per cell
        before, after = rating(covers, start, sc), rating(covers, plan, sc)
        assert after >= before
        assert after[0] <= max_k_covered(sc, targets)  # a plan's count is a placement's: the oracle bounds it


def test_an_assign_policy_with_search_k_covers_at_least_what_it_does_without() -> None:
    sc = Scenario(
        n_uavs=12, k=3, n_targets=15, width=32, height=32, max_steps=50, layout="random", objective="k_coverage"
    )
    torch.manual_seed(0)
    net = CandidateQNetwork(32)  # untrained: its plans leave much to repair
    layouts = heldout.heldout_layouts(sc, 8, seed=9)
    plain, searched = AssignmentPolicy(net, sc), AssignmentPolicy(net, sc, search=True)
    before = [plain.planner.rating(t, g)[0] for t, g in zip(layouts, plain.goals(layouts))]
    after = [searched.planner.rating(t, g)[0] for t, g in zip(layouts, searched.goals(layouts))]
    best = [max_k_covered(sc, t) for t in layouts]
    assert all(a >= b for a, b in zip(after, before))
    assert sum(after) >= 0.9 * sum(best) > sum(before)  # most of the gap to the maximum closed


def test_the_weighted_search_reaches_the_maximum_where_single_and_completion_moves_stop_short() -> None:
    # 16 UAVs, k = 3: completing a target takes three UAVs, and every single move loses what it gains.
    sc = Scenario(
        n_uavs=16, k=3, n_targets=30, width=40, height=40, max_steps=60, layout="random", objective="k_coverage"
    )
    planner = Planner(sc)
    rng = np.random.default_rng(3)
    short = 0
    for targets in heldout.heldout_layouts(sc, 10, seed=11):
        cells, covers, _ = planner.plan_cells(targets, np.array(sc.start_cells))
        start = rng.choice(len(cells), size=sc.n_uavs, replace=False)
        distance = planner._distances(cells)
        best = max_k_covered(sc, targets)
        without = rating(covers, improve(covers, distance, start, sc, breakout=0), sc)[0]
        plan = improve(covers, distance, start, sc)
        assert len(set(plan.tolist())) == sc.n_uavs
        assert rating(covers, plan, sc)[0] == best
        short += without < best
    assert short >= 3  # the layouts are ones where the moves before it stop short


@pytest.mark.parametrize("seed, layout", [(22, 3), (27, 11)])
def test_kicks_reach_the_maximum_where_the_weighted_search_circles(seed: int, layout: int) -> None:
    # 12 UAVs, k = 3 on 15 targets: the maximum needs most UAVs to watch three targets at once, and the
    # deterministic walk settles one target short; a kick moves three UAVs and lets the search go on.
    sc = Scenario(
        n_uavs=12, k=3, n_targets=15, width=32, height=32, max_steps=50, layout="random", objective="k_coverage"
    )
    planner = Planner(sc)
    rng = np.random.default_rng(3)
    for e, targets in enumerate(heldout.heldout_layouts(sc, 20, seed=seed)[: layout + 1]):
        cells, covers, _ = planner.plan_cells(targets, np.array(sc.start_cells))
        start = rng.choice(len(cells), size=sc.n_uavs, replace=False)  # the same draws as the layouts before
        if e < layout:
            continue
        distance = planner._distances(cells)
        best = max_k_covered(sc, targets)
        unkicked = improve(covers, distance, start, sc, kicks=0)
        kicked = improve(covers, distance, start, sc)
        assert rating(covers, unkicked, sc)[0] < best == rating(covers, kicked, sc)[0]
        assert len(set(kicked.tolist())) == sc.n_uavs
        assert np.array_equal(kicked, improve(covers, distance, start, sc))  # seeded: the same plan again

import itertools
import math

import numpy as np
import pytest

from dqtcp.errors import ConfigError
from dqtcp.judge import oracle
from dqtcp.world import engine
from dqtcp.world.engine import World
from dqtcp.world.layouts import draw_targets
from dqtcp.world.scenario import Scenario, preset


def replay(scenario: Scenario, actions, targets=None) -> float:
    w = World(scenario, batch=1)
    if targets is not None:
        w.target_pos[0] = targets
    total = 0.0
    for a in actions:
        res = w.step(np.array([[a]]))
        total += res.reward[0]
        if res.done[0]:
            break
    return total


def brute_force(scenario: Scenario, targets) -> float:
    best = -np.inf
    for seq in itertools.product(range(engine.N_ACTIONS), repeat=scenario.max_steps):
        best = max(best, replay(scenario, seq, targets))
    return best


def test_paper_single_optimum_is_660_and_its_plan_earns_it():
    sc = preset("paper-single")
    plan = oracle.solve_single(sc)
    assert plan.value == 660
    assert plan.cells[-1] == (12, 6)
    assert replay(sc, plan.actions) == 660


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("sensing", ["scan", "always"])
def test_oracle_matches_brute_force_on_tiny_grids(seed, sensing):
    rng = np.random.default_rng(seed)
    sc = Scenario(
        width=4,
        height=3,
        n_targets=3,
        radius=float(rng.choice([1.0, 1.5])),
        max_steps=4,
        layout="random",
        base=(0, 0),
        sensing=sensing,
        terminate_on_full_coverage=bool(seed % 2),
    )
    targets = draw_targets(sc, rng, 1)[0]
    assert oracle.optimal_return(sc, targets) == brute_force(sc, targets)


@pytest.mark.parametrize("seed", range(3))
def test_on_a_grid_larger_than_an_episode_reaches_the_oracle_plans_over_the_reach_alone(seed):
    """A 1024 x 1024 grid (a million cells) and a 3-step episode: the program holds the 25 cells or
    fewer the UAV can reach, from a corner, an edge or inside, and still equals brute force."""
    base = [(0, 0), (1023, 17), (500, 700)][seed]
    sc = Scenario(width=1024, height=1024, n_targets=3, radius=2.0, max_steps=3, layout="random", base=base)
    targets = np.clip(np.array(base) + np.array([(1, 2), (-3, 1), (2, -2)]), 0, 1023)
    assert len(oracle.reachable_cells(sc)) <= 2 * 3 * 4 + 1
    plan = oracle.solve_single(sc, targets)
    assert plan.value == oracle.optimal_return(sc, targets) == brute_force(sc, targets)
    assert replay(sc, plan.actions, targets) == plan.value


def test_many_layouts_at_once_equal_one_at_a_time():
    sc = Scenario(width=8, height=8, n_targets=4, radius=2.0, max_steps=10, layout="random")
    layouts = draw_targets(sc, np.random.default_rng(0), 5)
    values = oracle.optimal_returns(sc, layouts)
    assert values.tolist() == [oracle.optimal_return(sc, t) for t in layouts]


def test_oracle_refuses_what_it_cannot_solve():
    with pytest.raises(ConfigError, match="one UAV"):
        oracle.optimal_return(preset("paper-kcov"))
    with pytest.raises(ConfigError, match="random layout"):
        oracle.optimal_return(Scenario(layout="random"))


@pytest.mark.parametrize("seed", range(40))
def test_placement_program_equals_exhaustive_search(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4))
    sc = Scenario(
        width=4,
        height=4,
        n_uavs=n,
        k=int(rng.integers(1, n + 1)),
        n_targets=int(rng.integers(1, 5)),
        radius=float(rng.choice([1.0, 1.5, 2.0])),
        layout="random",
        base=(0, 0),
        reward_partial=float(rng.choice([10.0, 5.0, -20.0])),
    )
    targets = draw_targets(sc, rng, 1)[0]
    for objective in ("reward", "k_coverage"):
        ilp = oracle.best_placement(sc, targets, objective)
        brute = oracle.exhaustive_placement(sc, targets, objective)
        useful = oracle.best_placement(sc, targets, objective, useful_only=True)
        for found in (ilp, useful):
            if objective == "reward":
                assert found.step_reward == brute.step_reward and found.optimal
            else:
                assert (found.k_covered, found.step_reward) == (brute.k_covered, brute.step_reward)
        assert len(set(ilp.cells)) == n
        if objective == "k_coverage":
            assert oracle.max_k_covered(sc, targets) == brute.k_covered
        # The placement's own numbers agree with the engine's coverage of its cells.
        w = World(sc.replace(layout="explicit", targets=[tuple(t) for t in targets.tolist()]), batch=1)
        w.uav_pos[0] = np.array(ilp.cells)
        res = w.step(np.full((1, n), engine.SCAN))
        assert res.reward[0] == ilp.step_reward and tuple(res.degree[0]) == ilp.degree


def test_useful_cells_keep_the_optimum_of_larger_random_placements():
    """Beyond what exhaustive search reaches: the program over the useful cells alone, and the k-coverage
    count with its shortcuts, equal the full program's optimum."""
    rng = np.random.default_rng(7)
    for n, k, m in ((1, 1, 12), (3, 1, 8), (5, 2, 10), (6, 3, 9), (8, 2, 5)):
        sc = Scenario(width=14, height=14, n_uavs=n, k=k, n_targets=m, radius=3.0, layout="random")
        for targets in draw_targets(sc, rng, 3):
            full = oracle.best_placement(sc, targets, "k_coverage")
            useful = oracle.best_placement(sc, targets, "k_coverage", useful_only=True)
            assert (useful.k_covered, useful.step_reward) == (full.k_covered, full.step_reward)
            assert oracle.max_k_covered(sc, targets) == full.k_covered
            reward = oracle.best_placement(sc, targets, useful_only=True).step_reward
            assert reward == oracle.best_placement(sc, targets).step_reward
    assert (
        len(
            oracle.useful_cells(oracle.cover_matrix(preset("paper-kcov"), np.array(preset("paper-kcov").targets))[1], 4)
        )
        < 20
    )


def test_a_placement_program_out_of_time_answers_with_its_best_and_a_proven_bound():
    sc = Scenario(width=40, height=40, n_uavs=32, k=3, n_targets=200, layout="random")
    targets = draw_targets(sc, np.random.default_rng(0), 1)[0]
    _, covers = oracle.cover_matrix(sc, targets)
    greedy = int((covers[oracle.greedy_cells(sc, covers, "k_coverage")].sum(0) >= sc.k).sum())
    found = oracle.best_placement(sc, targets, "k_coverage", time_limit=1.0)
    assert not found.optimal and found.bound is not None
    assert greedy <= found.k_covered < found.bound <= sc.n_targets
    assert len(set(found.cells)) == sc.n_uavs and sum(d >= sc.k for d in found.degree) == found.k_covered
    report = found.to_dict()
    assert report["optimal"] is False and report["bound"] == found.bound


def test_paper_kcov_placement_two_covers_every_target():
    p = oracle.best_placement(preset("paper-kcov"))
    assert p.step_reward == 100 and p.k_fraction == 1.0
    assert oracle.best_placement(preset("paper-single")).cells == ((12, 6),)


@pytest.mark.parametrize(("radius", "in_range"), [(math.sqrt(13), False), (3.6055512754639896, True)])
def test_oracles_compare_the_radius_exactly(radius, in_range):
    # (2, 3) is at squared distance 13 from the start: in range only when R ** 2 >= 13 exactly.
    sc = Scenario(
        width=6, height=6, base=(0, 0), layout="explicit", targets=((2, 3),), n_targets=1, max_steps=1, radius=radius
    )
    assert oracle.solve_single(sc).value == (sc.reward_k if in_range else sc.penalty_uncovered)
    # Targets 2 sqrt(13) apart: one UAV covers both only from their midpoint, at squared distance 13.
    two = Scenario(
        width=8, height=8, base=(7, 0), layout="explicit", targets=((0, 0), (4, 6)), n_targets=2, radius=radius
    )
    assert oracle.best_placement(two).k_covered == (2 if in_range else 1)

"""The path bound as a bound: never below the best any team can do, exact where blocking cannot matter,
valid at whatever round it stops, and the same reading of the reward as the episode program."""

from __future__ import annotations

import numpy as np
import pytest

from dqtcp.errors import ConfigError
from dqtcp.judge import oracle
from dqtcp.judge.degree_reward import hull_values, reward_gains, upper_hull
from dqtcp.judge.path_bound import path_bound
from dqtcp.judge.team_oracle import episode_optimum, exhaustive_optimum, replay
from dqtcp.world.layouts import draw_targets
from dqtcp.world.scenario import Scenario, preset

TINY = Scenario(width=4, height=4, n_uavs=2, k=2, n_targets=2, radius=1.0, max_steps=3, layout="fixed", base=(0, 0))


def layouts(scenario: Scenario, count: int, seed: int) -> list[np.ndarray]:
    """Layouts the tests draw (never-below-exhaustive-search on tiny worlds is in tests/test_team_oracle.py)."""
    return list(draw_targets(scenario, np.random.default_rng(seed), count, pool="train"))


def test_one_uav_gets_the_single_oracles_optimum():
    """With one UAV nothing can block and mixing paths earns no more than the best one: the bound is exact."""
    sc = Scenario(width=9, height=7, n_targets=4, radius=2.0, max_steps=12, layout="random", base=(1, 1))
    for targets in layouts(sc, 5, seed=3):
        exact = oracle.solve_single(sc.replace(layout="explicit", targets=[list(map(int, t)) for t in targets]))
        bound = path_bound(sc, targets)
        assert bound.value == pytest.approx(exact.value)
        assert replay(sc, targets, bound.paths.T)[0] == pytest.approx(exact.value)
        # so the episode program takes the bound's plan as proven, with no program to solve
        plan = episode_optimum(sc, targets)
        assert plan.optimal and plan.value == pytest.approx(exact.value) and plan.actions.shape == (12, 1)


def test_a_hand_worked_bound_that_blocking_keeps_the_team_below():
    # The episode program's hand-worked case (tests/test_team_oracle.py): two UAVs from (0, 0) and (1, 0),
    # a target at (3, 0) seen from (2, 0), (3, 1) and (3, 0), k = 2, R = 1, four steps. Without blocking the
    # first UAV follows the second into (2, 0): nobody senses at step 1 (-10), the second at step 2 (+10),
    # both at steps 3 and 4 (+20 each): 40. With blocking the best is 20.
    sc = Scenario(
        width=5, height=3, n_uavs=2, k=2, n_targets=1, radius=1.0, max_steps=4, base=(0, 0), layout="explicit",
        targets=((3, 0),),
    )  # fmt: skip
    assert path_bound(sc).value == pytest.approx(40.0)
    assert episode_optimum(sc).value == 20.0


def test_any_round_gives_a_valid_bound_and_more_rounds_a_tighter_one():
    sc = Scenario(width=10, height=10, n_uavs=3, k=2, n_targets=5, radius=2.0, max_steps=12, layout="random")
    targets = layouts(sc, 1, seed=5)[0]
    exact = episode_optimum(sc, targets)
    assert exact.optimal
    early, converged = path_bound(sc, targets, rounds=1), path_bound(sc, targets)
    assert converged.converged and converged.rounds > 1
    assert early.value >= converged.value - 1e-9 >= exact.value - 1e-9
    assert early.relaxed <= converged.relaxed + 1e-9


def test_the_hull_is_the_reward_where_it_is_concave_and_above_it_where_not():
    paper = reward_gains(preset("paper-kcov"))  # 4 UAVs, k = 2: 0, 20, 30, 30, 30 above uncovered
    assert paper == [0.0, 20.0, 30.0, 30.0, 30.0]
    assert upper_hull(paper) == [(0.0, 20.0), (10.0, 10.0), (30.0, 0.0)] and hull_values(paper) == paper
    k3 = reward_gains(preset("paper-kcov").replace(k=3))  # 0, 20, 20, 30, 30: a second cover earns nothing
    assert hull_values(k3) == [0.0, 20.0, 25.0, 30.0, 30.0]


def test_scenarios_it_cannot_bound_are_refused_by_name():
    with pytest.raises(ConfigError, match="reward_partial"):
        path_bound(TINY.replace(reward_partial=30.0))
    with pytest.raises(ConfigError, match="terminate_on_full_coverage"):
        path_bound(TINY.replace(terminate_on_full_coverage=True))
    with pytest.raises(ValueError, match="at least one round"):
        path_bound(TINY, rounds=0)


@pytest.mark.slow
def test_on_the_paper_preset_it_meets_the_proven_optimum():
    sc = preset("paper-kcov")
    exact = episode_optimum(sc)
    assert exact.optimal and exact.value == 2400.0
    assert path_bound(sc).value == pytest.approx(2400.0)


BATTERY = Scenario(
    width=4, height=3, n_uavs=1, k=1, n_targets=2, radius=1.0, max_steps=8, layout="random", base=(0, 0),
    battery=3.0, recharge=2.0, cost_stay=0.5, energy_cost=1.0, penalty_lost=-50.0,
)  # fmt: skip


def test_with_a_battery_one_uav_gets_the_battery_oracles_optimum():
    """Charge, recharging, running empty and loss, counted as the battery oracle counts them (which is
    checked against exhaustive search): with one UAV the bound is that optimum."""
    for targets in layouts(BATTERY, 5, seed=8):
        exact = oracle.solve_battery(BATTERY.replace(layout="explicit", targets=[list(map(int, t)) for t in targets]))
        bound = path_bound(BATTERY, targets)
        assert bound.converged and bound.value == pytest.approx(exact.value)
        assert replay(BATTERY, targets, bound.paths.T)[0] == pytest.approx(exact.value)


def test_with_batteries_a_team_never_beats_it():
    sc = BATTERY.replace(n_uavs=2, k=2, max_steps=4, battery=2.0, width=3, chargers=((0, 0),))
    tighter = 0
    for targets in layouts(sc, 4, seed=9):
        bound = path_bound(sc, targets)
        assert bound.value >= exhaustive_optimum(sc, targets) - 1e-9
        free = path_bound(sc.replace(battery=0.0), targets)  # the same team with no battery to run out
        assert free.value >= bound.value - 1e-9
        tighter += free.value > bound.value + 1e-9
    assert tighter >= 1  # the charge is counted: somewhere it keeps the bound below the battery-free one

"""The reach bound on a team's episode return: never below the exact optimum or any played episode,
never above the static placement bound, and what a hand count gives."""

from __future__ import annotations

import numpy as np
import pytest

from dqtcp.errors import ConfigError
from dqtcp.judge.episode_bound import episode_bound
from dqtcp.judge.evaluate import run_episodes
from dqtcp.judge.team_oracle import episode_optimum, exhaustive_optimum
from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
from dqtcp.policies.placement import best_placement
from dqtcp.world.layouts import draw_targets
from dqtcp.world.scenario import Scenario

TINY = Scenario(width=4, height=4, n_uavs=2, k=2, n_targets=2, radius=1.0, max_steps=3, layout="random", base=(0, 0))


def layouts(scenario: Scenario, count: int, seed: int) -> list[np.ndarray]:
    return list(draw_targets(scenario, np.random.default_rng(seed), count, pool="train"))


@pytest.mark.parametrize("sensing", ["scan", "always"])
@pytest.mark.parametrize("k", [1, 2])
def test_it_is_never_below_the_exhaustive_optimum_nor_above_the_static_bound(sensing, k):
    sc = TINY.replace(sensing=sensing, k=k)
    for targets in layouts(sc, 6, seed=k):
        bound = episode_bound(sc, targets)
        static = best_placement(sc, targets, "reward").step_reward * sc.max_steps
        assert exhaustive_optimum(sc, targets) <= bound.value <= static
        assert bound.proven and bound.value == bound.per_step.sum()


def test_a_hand_count():
    # Two UAVs start at (0, 0) and (1, 0); one target at (3, 0), k = 2, R = 1, four steps. It is seen
    # from (2, 0), (3, 0), (4, 0) and (3, 1), which the nearer start reaches in 1, 2, 3 and 3 moves.
    # Scanning, step t senses from cells t moves out: none at step 0 (-10), one at step 1 (10), two
    # from step 2 (20, 20): 40, where the optimum, which must queue along the row, is 20. Moving and
    # sensing in one step, every step reaches a move further: 10 + 20 + 20 + 20.
    sc = Scenario(
        width=5,
        height=3,
        n_uavs=2,
        k=2,
        n_targets=1,
        radius=1.0,
        max_steps=4,
        base=(0, 0),
        layout="explicit",
        targets=((3, 0),),
    )
    bound = episode_bound(sc)
    assert bound.per_step.tolist() == [-10.0, 10.0, 20.0, 20.0] and bound.value == 40.0
    assert episode_optimum(sc).value == 20.0
    assert episode_bound(sc.replace(sensing="always")).value == 70.0


def test_no_policy_earns_more_on_a_larger_team():
    sc = Scenario(width=16, height=16, n_uavs=8, k=2, n_targets=10, radius=3.0, max_steps=24, layout="random")
    for i, targets in enumerate(layouts(sc, 3, seed=4)):
        bound = episode_bound(sc, targets)
        fixed = sc.replace(layout="explicit", targets=[list(map(int, t)) for t in targets])
        for policy in (
            PlacementPolicy(fixed, "reward", pilot="planned"),
            PlacementPolicy(fixed, "k_coverage"),
            RandomPolicy(i),
        ):
            played = run_episodes(fixed, policy, 2, seed=i, with_oracle=False).metrics["return"]
            assert played.max() <= bound.value + 1e-9
        assert bound.value < best_placement(sc, targets, "reward").step_reward * sc.max_steps  # the way out counts


def test_rewards_that_do_not_grow_with_coverage_are_refused_by_name():
    with pytest.raises(ConfigError, match="reward_partial"):
        episode_bound(TINY.replace(layout="fixed", reward_partial=30.0))

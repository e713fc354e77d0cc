"""The planned pilot: ways no move of which is blocked, goals reached, and plans made again after a detour."""

from __future__ import annotations

import numpy as np
import pytest

from dqtcp.judge import heldout
from dqtcp.policies.baselines import PlacementPolicy
from dqtcp.policies.pilot import PlannedPilot, plan_ways
from dqtcp.world import engine
from dqtcp.world.scenario import Scenario

SCENARIOS = {
    "8 on 12x12": Scenario(n_uavs=8, k=3, n_targets=10, width=12, height=12, max_steps=40, layout="random"),
    "16 on 10x10": Scenario(n_uavs=16, k=2, n_targets=10, width=10, height=10, max_steps=60, layout="random"),
    "no-fly wall": Scenario(
        n_uavs=6, k=2, n_targets=5, width=12, height=12, max_steps=50, layout="random", no_fly_rects=((2, 3, 9, 3),)
    ),
}


def actions_of(ways: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(T, n) the moves that follow ``ways`` (T + 1, n, 2), scanning where a UAV does not move."""
    delta = ways[1:] - ways[:-1]
    out = np.full(delta.shape[:2], engine.SCAN, dtype=np.int64)
    for a in (engine.UP, engine.DOWN, engine.LEFT, engine.RIGHT):
        out[(delta == engine.MOVES[a]).all(-1) & (delta != 0).any(-1)] = a
    return out


def random_goals(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """n distinct cells outside no-fly zones."""
    mask = scenario.no_fly_mask
    free = np.argwhere(np.ones((scenario.width, scenario.height), dtype=bool) if mask is None else ~mask)
    return free[rng.choice(len(free), scenario.n_uavs, replace=False)]


@pytest.mark.parametrize("name", SCENARIOS)
def test_planned_ways_are_never_blocked_and_reach_their_goals(name: str) -> None:
    sc = SCENARIOS[name]
    rng = np.random.default_rng(0)
    starts = np.array(sc.start_cells, dtype=np.int64)
    reached = []
    for _ in range(40):
        goals = random_goals(sc, rng)
        ways = plan_ways(sc, starts, goals, sc.max_steps)
        assert (ways[0] == starts).all()
        assert (np.abs(np.diff(ways, axis=0)).sum(-1) <= 1).all(), "a way jumps"
        pos = starts[None].copy()
        for t, actions in enumerate(actions_of(ways, goals)):
            pos, blocked = engine.move(pos, actions[None], sc.width, sc.height, sc.no_fly_mask)
            assert not blocked.any(), f"UAVs {np.flatnonzero(blocked[0])} blocked at step {t}"
            assert (pos[0] == ways[t + 1]).all()
        reached.append((ways[-1] == goals).all(-1).mean())
    assert np.mean(reached) >= 0.99


def test_the_planned_pilot_plans_again_after_a_detour() -> None:
    """UAVs pushed off the plan by random moves for a few steps still all end on their goals."""
    sc = SCENARIOS["8 on 12x12"]
    rng = np.random.default_rng(1)
    pilot = PlannedPilot(sc)
    world = engine.World(sc, batch=4, seed=0)
    goals = np.stack([random_goals(sc, rng) for _ in range(4)])
    for t in range(sc.max_steps):
        actions = pilot.fly(world.view(), goals)
        if 3 <= t < 6:
            actions = rng.integers(0, engine.N_ACTIONS, size=actions.shape)
        world.step(actions)
    assert (world.uav_pos == goals).all()


def test_placement_flown_by_the_planned_pilot_k_covers_what_the_step_pilot_misses() -> None:
    """At 12 UAVs, k = 3, the step pilot leaves UAVs stuck on some layouts; planned ways reach the
    placement's maximum on every one (the same placements, so only the flight differs)."""
    sc = Scenario(n_uavs=12, k=3, n_targets=15, width=32, height=32, max_steps=50, layout="random")
    layouts = heldout.heldout_layouts(sc, 10, 2026)
    step = PlacementPolicy(sc, "k_coverage")
    planned = PlacementPolicy(sc, "k_coverage", pilot="planned", placements=step.placements)
    ratios = {}
    for name, policy in (("step", step), ("planned", planned)):
        episodes = heldout.run(sc, policy, layouts, seed=2026)
        ratio = episodes.k_coverage_ratio
        assert ratio is not None
        ratios[name] = ratio
        if name == "planned":
            assert episodes.metrics["blocked_moves"].sum() == 0
    assert (ratios["planned"] == 1.0).all()
    assert ratios["step"].mean() < 1.0


def test_an_unknown_pilot_is_refused() -> None:
    with pytest.raises(ValueError, match="pilot must be one of"):
        PlacementPolicy(SCENARIOS["8 on 12x12"], pilot="teleport")


def test_a_fresh_planned_pilot_flies_on_exactly_where_a_plan_was_followed():
    """A resumed run's pilot keeps no plans: from the same cells and step it must choose what the pilot
    that flew the first steps would have, so that the resumed episode is the same."""
    sc = SCENARIOS["16 on 10x10"]
    goals = np.stack([random_goals(sc, np.random.default_rng(seed)) for seed in range(3)])
    first, world = PlannedPilot(sc), engine.World(sc, batch=3, seed=0)
    for t in range(sc.max_steps):
        if t == 7:
            resumed = PlannedPilot(sc)
        actions = first.fly(world.view(), goals)
        if t >= 7:
            assert (resumed.fly(world.view(), goals) == actions).all(), t
        world.step(actions)
    assert (world.uav_pos == goals).all()

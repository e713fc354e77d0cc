"""The team's episode optimum as a specification: equal to exhaustive search where that is possible,
never beaten by any policy, and its plan earns what it says; and the reach and path bounds, never below it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dqtcp.errors import ConfigError
from dqtcp.judge import heldout, team_oracle
from dqtcp.judge.episode_bound import episode_bound
from dqtcp.judge.evaluate import run_episodes
from dqtcp.judge.oracle import best_placement
from dqtcp.judge.oracle_policy import OraclePolicy
from dqtcp.judge.path_bound import path_bound
from dqtcp.judge.team_oracle import episode_optimum, exhaustive_optimum, reachable_k_covered
from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
from dqtcp.policies.placement import max_k_covered
from dqtcp.world.layouts import draw_targets
from dqtcp.world.scenario import Scenario, preset

TINY = Scenario(width=4, height=4, n_uavs=2, k=2, n_targets=2, radius=1.0, max_steps=3, layout="random", base=(0, 0))


def layouts(scenario: Scenario, count: int, seed: int) -> list[np.ndarray]:

    return list(draw_targets(scenario, np.random.default_rng(seed), count, pool="train"))


@pytest.mark.parametrize("sensing", ["scan", "always"])
@pytest.mark.parametrize(("k", "partial"), [(1, 10.0), (2, 10.0), (2, -5.0)])
def test_equals_exhaustive_search_on_tiny_worlds_and_the_bounds_lie_above(sensing, k, partial):
    # partial = -5: a reward not concave in the degree, which the program carries with indicators
    sc = TINY.replace(sensing=sensing, k=k, reward_partial=partial)
    for targets in layouts(sc, 6, seed=k):
        plan = episode_optimum(sc, targets)
        assert plan.optimal and plan.value == exhaustive_optimum(sc, targets)
        bound = episode_bound(sc, targets)
        assert plan.value <= bound.value <= best_placement(sc, targets, "reward").step_reward * sc.max_steps
        assert bound.proven and bound.value == bound.per_step.sum()
        paths = path_bound(sc, targets)  # never below the optimum, and its own plan a real one
        assert paths.converged and paths.value >= paths.relaxed - 1e-9 >= plan.value - 1e-9
        assert team_oracle.replay(sc, targets, paths.paths.T)[0] <= plan.value


def test_a_path_bound_the_caller_has_is_used_as_it_is_and_gives_the_same_optimum(monkeypatch):
    for targets in layouts(TINY, 4, seed=5):
        plan, paths = episode_optimum(TINY, targets), path_bound(TINY, targets)
        with monkeypatch.context() as patched:
            patched.setattr(team_oracle, "path_bound", lambda *a, **k: pytest.fail("the path bound computed again"))
            given = episode_optimum(TINY, targets, precomputed=paths)
        assert given.optimal and given.value == plan.value and given.bound == plan.bound


def test_a_hand_worked_optimum():
    # Two UAVs start at (0, 0) and (1, 0); one target at (3, 0), k = 2, R = 1, four steps, scanning.
    # The target is seen from (2, 0), (4, 0), (3, 1) and (3, 0). The second UAV is at (2, 0) after one
    # move and can scan steps 2-4: -10 + 3 x 10 = 20. Two covers need the first UAV in range too: round
    # by row 1 to (3, 1) is four moves (no step left to scan); along row 0 it must wait a step for (1, 0)
    # to be free, the second going on to (3, 0), and both then scan only at step 4:
    # -10 - 10 + 10 (the second alone at step 3) + 20 = 10. So the optimum is 20, with one cover.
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
    assert sc.start_cells[:2] == ((0, 0), (1, 0))
    plan = episode_optimum(sc)
    assert plan.optimal and plan.value == 20.0 == plan.episode_return == exhaustive_optimum(sc)
    assert plan.actions[0, 1] == 3 and (plan.actions[1:, 1] == 4).all()  # right, then scan, scan, scan
    most = episode_optimum(sc, objective="k_coverage")
    assert most.k_covered_end == 1 and most.episode_return == 10.0  # the 2-cover at the end costs 10
    # The reach bound counts the cells the nearer start reaches: (2, 0) in 1 move, (3, 0) in 2, the
    # others in 3. Scanning, step t senses from cells t moves out: none at step 0, one UAV at step 1,
    # two from step 2 on: -10 + 10 + 20 + 20 = 40, twice the optimum, which must queue along the row.
    # Moving and sensing in one step, every step reaches a move further: 10 + 20 + 20 + 20.
    bound = episode_bound(sc)
    assert bound.per_step.tolist() == [-10.0, 10.0, 20.0, 20.0] and bound.value == 40.0
    assert episode_bound(sc.replace(sensing="always")).value == 70.0


def test_no_policy_earns_more_than_the_reach_bound_on_a_larger_team():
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
        # An episode that ends once every target is k-covered earns a prefix of the steps' sums.
        ending = fixed.replace(terminate_on_full_coverage=True)
        played = run_episodes(ending, PlacementPolicy(ending, "k_coverage"), 1, with_oracle=False).metrics["return"]
        assert played.max() <= episode_bound(ending).value + 1e-9


def test_the_reach_bound_refuses_rewards_that_do_not_grow_with_coverage_by_name():
    with pytest.raises(ConfigError, match="reward_partial"):
        episode_bound(TINY.replace(layout="fixed", reward_partial=30.0))


def test_no_policy_beats_it_and_the_k_coverage_objective_reaches_the_most_at_the_end():
    sc = Scenario(width=7, height=7, n_uavs=3, k=2, n_targets=3, radius=2.0, max_steps=8, layout="random")
    for i, targets in enumerate(layouts(sc, 3, seed=5)):
        best = episode_optimum(sc, targets)
        most = episode_optimum(sc, targets, objective="k_coverage")
        assert best.optimal and most.optimal
        fixed = sc.replace(layout="explicit", targets=[list(map(int, t)) for t in targets])
        for policy in (PlacementPolicy(fixed, "reward"), PlacementPolicy(fixed, "k_coverage"), RandomPolicy(i)):
            episodes = run_episodes(fixed, policy, 4, seed=i, with_oracle=False)
            assert episodes.metrics["return"].max() <= best.value + 1e-9
            assert (episodes.metrics["k_coverage"] * sc.n_targets).max() <= most.value + 1e-9
        assert most.k_covered_end >= best.k_covered_end and most.episode_return <= best.episode_return


def test_the_reachable_k_coverage_equals_the_program_with_or_without_its_shortcut(monkeypatch):
    # With 8 steps the greedy episode reaches the static maximum on some layouts (the shortcut's proof);
    # with 3 steps travel keeps the team from it on others, and the program must answer.
    sc = Scenario(width=7, height=7, n_uavs=3, k=2, n_targets=3, radius=2.0, max_steps=8, layout="random")
    paths = set()
    for steps in (8, 3):
        for targets in layouts(sc, 4, seed=steps):
            short = sc.replace(max_steps=steps)
            most = reachable_k_covered(short, targets)
            assert most.optimal and most.value == episode_optimum(short, targets, "k_coverage").value
            assert most.value == most.k_covered_end
            paths.add(most.value == best_placement(short, targets, "k_coverage").k_covered)
    assert paths == {True, False}

    def no_program(*args, **kwargs):
        raise AssertionError("the greedy episode proves paper-kcov's maximum; no program is needed")

    monkeypatch.setattr(team_oracle, "episode_optimum", no_program)  # it takes about a minute there
    most = reachable_k_covered(preset("paper-kcov"))
    assert most.optimal and most.value == 5 == most.k_covered_end


def test_a_time_limit_reports_the_bound_and_the_gap():
    sc = preset("paper-kcov")
    plan = episode_optimum(sc, time_limit=0.5)  # the proof takes about 5 s (2400, docs/results.md)
    assert not plan.optimal and plan.gap > 0 and plan.actions.shape == (30, 4)
    assert plan.value >= 2270  # at worst the greedy baseline's plan, which it falls back to
    assert plan.value < plan.bound <= 30 * 100  # never above the static bound: 30 steps at the best placement


def test_batteries_are_refused_by_name():
    with pytest.raises(ConfigError, match="battery"):
        episode_optimum(TINY.replace(battery=10.0, layout="fixed"))


def test_evaluation_scores_a_team_against_its_episode_optimum():
    sc = Scenario(width=7, height=7, n_uavs=3, k=2, n_targets=3, radius=2.0, max_steps=8, layout="random")
    for policy in (PlacementPolicy(sc, "k_coverage"), RandomPolicy(0)):
        episodes = run_episodes(sc, policy, 4, seed=3, team_oracle=30.0)
        assert episodes.team is not None and episodes.team.proven.all()
        for e, layout in enumerate(episodes.layouts):
            assert episodes.team.optimum[e] == episode_optimum(sc, layout).value
            assert episodes.team.k_max[e] * sc.n_targets == episode_optimum(sc, layout, "k_coverage").value
        summary, spread = episodes.summary(), episodes.spread()
        assert 0.0 <= summary["episode_optimality"] <= 1.0 and 0.0 <= summary["k_coverage_over_reachable"] <= 1.0
        assert summary["k_coverage_reachable"] <= summary["k_coverage_max"] + 1e-9  # travel only takes away
        assert summary["episode_proven"] == 1.0 and "episode_optimality" in spread["ci95"]
    assert "episode_optimum" not in run_episodes(sc, RandomPolicy(0), 2).summary()  # only when asked


def test_the_oracle_policy_plays_the_teams_optimal_plan():
    sc = Scenario(width=7, height=7, n_uavs=3, k=2, n_targets=3, radius=2.0, max_steps=8, layout="random")
    episodes = run_episodes(sc, OraclePolicy(sc), 3, seed=11, team_oracle=30.0)
    assert episodes.team is not None and episodes.team.proven.all()
    assert (episodes.metrics["return"] == episodes.team.optimum).all()
    assert episodes.summary()["episode_optimality"] == 1.0


def test_evaluation_reports_proven_layouts_apart_from_the_bound_based_estimate():
    """Where some layouts' optima are not proven: the optimality over the proven ones alone, the score
    against the bound over all (never above the score against the best plan found), and the count."""
    import math

    from dqtcp.judge.evaluate import Episodes, TeamOptima
    from dqtcp.world import engine

    sc = preset("paper-kcov")
    returns = np.array([100.0, 200.0, 300.0])
    metrics = {name: np.zeros(3) for name in engine.METRICS}
    metrics["return"] = returns
    team = TeamOptima(
        optimum=np.array([400.0, 400.0, 400.0]),
        bound=np.array([400.0, 800.0, 400.0]),
        k_max=np.ones(3),
        proven=np.array([True, False, True]),
    )
    played = Episodes(sc, metrics, np.zeros((3, sc.n_targets, 2), dtype=np.int64), None, team=team)
    summary, spread = played.summary(), played.spread()
    score = engine.optimality_score(returns, team.optimum, sc)
    assert summary["episodes_proven"] == 2 and summary["episode_proven"] == pytest.approx(2 / 3)
    assert summary["episode_optimality_proven"] == pytest.approx((score[0] + score[2]) / 2)
    by_bound = engine.optimality_score(returns, team.bound, sc)
    assert summary["episode_optimality_bound"] == pytest.approx(by_bound.mean())
    assert (by_bound <= score + 1e-12).all() and by_bound[1] < score[1]
    assert math.isfinite(spread["ci95"]["episode_optimality_proven"])  # over the two proven layouts


def test_what_ended_a_solve_is_read_from_the_solver():
    assert team_oracle.stopped_by(0, "Optimization terminated successfully. (HiGHS Status 7: Optimal)") == "proven"
    assert team_oracle.stopped_by(1, "Time limit reached. (HiGHS Status 13: Time limit reached)") == "time"
    assert (
        team_oracle.stopped_by(4, "The HiGHS status code was not recognized. (HiGHS Status 16: Solution limit reached)")
        == "nodes"
    )
    assert team_oracle.stopped_by(4, "something else") == "solver"


@pytest.mark.slow
def test_a_node_limit_gives_the_same_answer_twice_and_says_it_stopped_the_solve():
    """The work limit, not the clock: the same plan, bound and flag on any machine (a layout whose
    program needs more than one branch-and-bound node)."""
    sc = Scenario(
        width=10, height=10, n_uavs=4, k=3, n_targets=6, radius=2.0, max_steps=10, layout="random", base=(5, 5)
    )
    targets = np.array([[4, 7], [8, 4], [3, 9], [3, 4], [3, 1], [3, 0]])
    first, again = (team_oracle.episode_optimum(sc, targets, node_limit=1, time_limit=600) for _ in range(2))
    assert first.stopped_by == again.stopped_by == "nodes" and not first.optimal
    assert (first.value, first.bound) == (again.value, again.bound) and first.value < first.bound
    assert np.array_equal(first.actions, again.actions)
    assert first.to_dict()["stopped_by"] == "nodes"


def test_optima_are_kept_on_disk_where_any_machine_would_give_them_again(tmp_path, monkeypatch):
    from dqtcp.judge import optima_cache

    monkeypatch.setenv(optima_cache.ENV, str(tmp_path))
    sc = Scenario(
        width=7,
        height=7,
        n_uavs=2,
        k=1,
        n_targets=2,
        radius=1.5,
        max_steps=6,
        base=(3, 3),
        layout="explicit",
        targets=((0, 0), (6, 6)),
    )
    targets = np.array(sc.targets)
    solved = []

    def solve(stop: str = "proven"):
        solved.append(stop)
        plan = episode_optimum(sc, targets)
        return dataclasses.replace(plan, stopped_by=stop)

    first = optima_cache.kept(sc, targets, "episode:reward", 5000, solve)
    again = optima_cache.kept(sc, targets, "episode:reward", 5000, lambda: pytest.fail("solved again"))
    assert solved == ["proven"] and again.value == first.value and np.array_equal(again.actions, first.actions)
    assert optima_cache.kept(sc, targets, "episode:reward", 10, lambda: solve("nodes")).stopped_by == "nodes"
    assert len(solved) == 2  # another work limit is another entry
    for _ in range(2):  # what the clock stopped is never kept
        optima_cache.kept(sc, targets, "episode:k_coverage", 5000, lambda: solve("time"))
    assert solved[2:] == ["time", "time"]
    (entry,) = (tmp_path / "optima").glob(f"{optima_cache.key(sc, targets, 'episode:reward', 5000)}.json")
    entry.write_text("{not json")
    assert optima_cache.kept(sc, targets, "episode:reward", 5000, solve).value == first.value  # solved again
    assert solved[-1] == "proven"
    monkeypatch.setenv(optima_cache.ENV, "off")
    optima_cache.kept(sc, targets, "episode:reward", 5000, solve)
    assert len(solved) == 6 and optima_cache.folder() is None


def test_the_most_k_coverable_targets_of_a_layout_are_kept_on_disk(tmp_path, monkeypatch):
    from dqtcp.judge import evaluate, optima_cache

    monkeypatch.setenv(optima_cache.ENV, str(tmp_path))
    sc = Scenario(n_uavs=4, k=2, n_targets=5, width=20, height=20, layout="random", objective="k_coverage")
    targets = heldout.heldout_layouts(sc, 1, seed=4)[0]
    best = max_k_covered(sc, targets)
    assert optima_cache.kept_count(sc, targets, "max_k_covered", lambda: best) == best
    assert optima_cache.kept_count(sc, targets, "max_k_covered", lambda: pytest.fail("solved again")) == best
    (entry,) = (tmp_path / "optima").glob("*.json")
    entry.write_text("{not json")
    assert optima_cache.kept_count(sc, targets, "max_k_covered", lambda: best + 1) == best + 1  # solved again
    entry.unlink()
    evaluate._k_max.cache_clear()
    assert evaluate._k_max(sc, targets.tobytes()) == best / sc.n_targets
    assert len(list((tmp_path / "optima").glob("*.json"))) == 1  # the judge keeps what it solved


def test_what_highs_prints_of_its_own_stays_off_standard_output(capfd):
    # On this layout HiGHS writes two lines to the process's standard output, which would break the
    # JSON of dqtcp oracle --json; they go to standard error.
    sc = Scenario(
        width=24, height=24, n_uavs=8, k=3, n_targets=10, max_steps=40, layout="random", objective="k_coverage"
    )
    layout = np.array([[6, 6], [16, 22], [1, 19], [5, 4], [21, 0], [1, 17], [11, 23], [9, 6], [5, 21], [8, 20]])
    capfd.readouterr()
    episode_bound(sc, layout)
    out, err = capfd.readouterr()
    assert out == "" and "Highs" in err

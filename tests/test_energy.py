"""Energy: exact battery accounting, lost UAVs, recharging, no-fly zones, and the oracles' bounds."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dqtcp.errors import ConfigError
from dqtcp.judge import oracle
from dqtcp.judge.evaluate import run_episodes
from dqtcp.judge.oracle_policy import OraclePolicy
from dqtcp.judge.team_oracle import exhaustive_optimum
from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
from dqtcp.world import engine
from dqtcp.world.layouts import draw_targets
from dqtcp.world.observation import obs_bounds, observe
from dqtcp.world.scenario import Scenario, preset


@st.composite
def energy_worlds(draw: st.DrawFn) -> Scenario:
    w, h = draw(st.integers(3, 9)), draw(st.integers(3, 9))
    n = draw(st.integers(1, 4))
    zones = draw(st.lists(st.tuples(st.integers(0, w - 1), st.integers(0, h - 1)), max_size=6))
    base = (w // 2, h // 2)
    zones = [c for c in zones if c != base]
    return Scenario(
        width=w,
        height=h,
        n_uavs=n,
        k=draw(st.integers(1, n)),
        n_targets=draw(st.integers(1, 3)),
        radius=draw(st.floats(0.5, 4.0)),
        max_steps=draw(st.integers(5, 40)),
        layout="random",
        holdout=0.0,
        battery=draw(st.floats(0.5, 20.0)),
        cost_move=draw(st.floats(0.0, 3.0)),
        cost_stay=draw(st.floats(0.0, 3.0)),
        cost_scan=draw(st.floats(0.0, 3.0)),
        recharge=draw(st.floats(0.0, 8.0)),
        energy_cost=draw(st.floats(0.0, 2.0)),
        penalty_lost=draw(st.floats(-50.0, 0.0)),
        no_fly=tuple(zones),
        credit=draw(st.sampled_from(["team", "difference"])),
        sensing=draw(st.sampled_from(["scan", "always"])),
        observation=draw(st.sampled_from(["vector", "grid"])),
    )


@given(sc=energy_worlds(), seed=st.integers(0, 2**16))
def test_battery_accounting_is_exact_and_lost_uavs_stay_lost(sc, seed):
    world = engine.World(sc, batch=3, seed=seed)
    rng = np.random.default_rng(seed)
    chargers = engine.charger_mask(sc)
    low, high = obs_bounds(sc)
    for _ in range(sc.max_steps):
        before, pos, lost = world.battery.copy(), world.uav_pos.copy(), world.lost.copy()
        actions = rng.integers(0, engine.N_ACTIONS, size=(3, sc.n_uavs))
        step = world.step(actions)
        acting = ~lost & (before > 0)
        taken = np.where(acting, actions, engine.STAY)
        on = chargers[world.uav_pos[..., 0], world.uav_pos[..., 1]]
        cost = engine.action_energy(taken, on, sc) * acting
        gain = np.where(on & ~lost, sc.recharge, 0.0)
        expected = np.minimum(before - np.minimum(cost, before) + gain, sc.battery)
        np.testing.assert_allclose(world.battery, expected, rtol=0, atol=1e-12)
        assert (world.battery >= 0).all() and (world.battery <= sc.battery).all()
        np.testing.assert_allclose(step.energy, np.minimum(cost, before))
        # Lost UAVs, and UAVs with nothing left, neither move nor sense.
        still = ~acting
        assert (world.uav_pos[still] == pos[still]).all() and not step.sensing[still].any()
        assert (world.lost >= lost).all(), "a lost UAV came back"
        assert not (step.lost & on).any(), "a UAV on a charging cell was counted lost"
        if sc.no_fly_mask is not None:
            assert not sc.no_fly_mask[world.uav_pos[..., 0], world.uav_pos[..., 1]].any()
        obs = observe(world)
        assert ((obs >= low) & (obs <= high)).all()
        world.reset(step.done)


def test_no_uav_ever_enters_a_no_fly_cell_under_random_play():
    sc = preset("paper-kcov").replace(no_fly_rects=((6, 6, 14, 8), (0, 0, 3, 19)), max_steps=200)
    world = engine.World(sc, batch=256, seed=0)
    policy = RandomPolicy(1)
    blocked = 0
    for _ in range(400):
        step = world.step(policy.act(observe(world)))
        assert not sc.no_fly_mask[world.uav_pos[..., 0], world.uav_pos[..., 1]].any()
        blocked += int(step.blocked.sum())
        world.reset(step.done)
    assert blocked > 0


def test_a_zone_is_a_wall_for_the_oracle_too():
    sc = preset("energy-single").replace(battery=0.0)
    plan = oracle.solve_single(sc)
    assert not any(sc.is_no_fly(c) for c in plan.cells)
    assert oracle.optimal_return(sc) < oracle.optimal_return(sc.replace(no_fly_rects=()))
    # The oracle's plan, played in the engine, earns exactly its value (energy cost included).
    world = engine.World(sc, batch=1)
    for a in plan.actions:
        world.step(np.array([[a]]))
    assert world.ep_return[0] == pytest.approx(plan.value)


GREEDY_CASES = {
    "energy-single": preset("energy-single"),
    "energy-kcov": preset("energy-kcov"),
    # Four UAVs with equal batteries all head home at once and queue for the chargers: one low on
    # battery must step around another rather than wait behind it (it was lost here before).
    "energy-kcov, 100-unit batteries": preset("energy-kcov").replace(battery=100.0, recharge=20.0),
}


@pytest.mark.parametrize("name", list(GREEDY_CASES))
def test_the_greedy_baseline_goes_home_to_recharge_and_loses_no_uav(name):
    sc = GREEDY_CASES[name]
    world = engine.World(sc, batch=1)
    policy = PlacementPolicy(sc)
    lowest, recharged = sc.battery, False
    for _ in range(sc.max_steps):
        before = world.battery.copy()
        world.step(policy.act(observe(world)))
        lowest = min(lowest, float(world.battery.min()))
        recharged |= bool((world.battery > before).any())
    assert not world.lost.any() and recharged and lowest < sc.battery / 2
    assert world.ep_kcov_sum[0] / sc.max_steps > 0.2


def test_a_landed_uav_tops_up_only_what_the_rest_of_the_episode_costs():
    # Staying landed until full left each UAV of energy-kcov 37-43 units it never used, and the team
    # away from its targets two steps longer.
    sc = preset("energy-kcov")
    world = engine.World(sc, batch=1)
    policy = PlacementPolicy(sc, objective="k_coverage")
    for _ in range(sc.max_steps):
        world.step(policy.act(observe(world)))
    assert not world.lost.any()
    assert world.battery.max() < sc.recharge, world.battery
    assert world.ep_kcov_sum[0] / sc.max_steps > 0.83


def test_the_paper_presets_have_no_energy_model_and_energy_is_still_measured():
    for name in ("paper-single", "paper-kcov"):
        assert not preset(name).energy and preset(name).no_fly_mask is None
    episodes = run_episodes(preset("paper-single"), PlacementPolicy(preset("paper-single")), 1)
    # 6 moves then 24 scans at cost 1 each (the baseline scans on arrival).
    assert episodes.metrics["energy"][0] == pytest.approx(30.0) and episodes.metrics["uavs_lost"][0] == 0


def test_energy_settings_are_checked_by_name():
    with pytest.raises(ConfigError, match="'penalty_lost': must be a finite number <= 0"):
        Scenario(battery=10, penalty_lost=5)
    with pytest.raises(ConfigError, match="'base': \\[10, 10\\] lies in a no-fly zone"):
        Scenario(no_fly_rects=((9, 9, 11, 11),))
    with pytest.raises(ConfigError, match="no_fly_rects\\[0\\]"):
        Scenario(no_fly_rects=((5, 5, 2, 2),))
    with pytest.raises(ConfigError, match="chargers\\[0\\]"):
        Scenario(chargers=((30, 1),))


@pytest.mark.slow
def test_with_an_energy_cost_a_learned_policy_spends_less_energy_for_the_same_coverage():
    import dataclasses

    from dqtcp import config
    from dqtcp.learn.train import train

    # Two UAVs, two targets that one UAV covers from one cell: the second UAV adds nothing, and with an
    # energy cost it should learn to stay landed on its charging cell instead of flying about.
    small = Scenario(
        width=7,
        height=7,
        n_uavs=2,
        k=1,
        n_targets=2,
        radius=1.5,
        max_steps=14,
        base=(3, 3),
        layout="explicit",
        targets=((5, 5), (6, 6)),
        battery=100.0,
        credit="difference",
    )
    small = small.replace(chargers=small.start_cells)
    overrides = [
        "train.episodes=1500",
        "agent.epsilon_decay_episodes=800",
        "train.learning_starts=500",
        "train.eval_every=100",
        "train.eval_episodes=1",
        "train.keep_best=true",
    ]
    results = {}
    for cost in (0.0, 10.0):
        sc = small.replace(energy_cost=cost)
        cfg = dataclasses.replace(config.build(overrides=overrides), scenario=sc)
        policy = train(cfg, progress=False).learner.policy()
        results[cost] = run_episodes(sc, policy, 1).summary()
    free, priced = results[0.0], results[10.0]
    assert priced["k_coverage"] >= free["k_coverage"] - 0.01 and priced["k_coverage"] == 1.0
    assert priced["energy"] <= 0.8 * free["energy"], (priced["energy"], free["energy"])


TINY_BATTERY = Scenario(
    width=4,
    height=3,
    n_targets=2,
    radius=1.0,
    max_steps=6,
    base=(0, 0),
    layout="random",
    battery=3.0,
    cost_move=1.0,
    cost_stay=0.5,
    cost_scan=1.0,
    recharge=1.5,
    energy_cost=0.5,
    penalty_lost=-40.0,
)


@pytest.mark.parametrize(
    "change",
    [
        {},
        {"battery": 2.0, "recharge": 0.5},  # too little to come back from most targets
        {"chargers": ((3, 2),), "penalty_lost": -5.0},  # a charger far from the base, a cheap loss
        {"no_fly_rects": ((1, 1, 1, 2),), "battery": 4.5},
        {"sensing": "always", "cost_stay": 1.0},
        {"recharge": 0.0, "battery": 1.0, "radius": 4.0},  # one scan from the base empties it there: landed, not lost
    ],
)
def test_the_battery_program_equals_exhaustive_search(change):
    sc = TINY_BATTERY.replace(**change)
    for targets in draw_targets(sc, np.random.default_rng(7), 3):
        plan = oracle.solve_battery(sc, targets)
        assert plan.value == pytest.approx(exhaustive_optimum(sc, targets), abs=1e-9)
        fixed = sc.replace(layout="explicit", targets=[list(map(int, t)) for t in targets])
        played = run_episodes(fixed, OraclePolicy(fixed), 1).metrics["return"][0]  # its plan, in the engine
        assert played == pytest.approx(plan.value, abs=1e-9)


def test_energy_single_has_an_exact_optimum_that_no_policy_beats():
    sc = preset("energy-single")
    plan = oracle.solve_single(sc)  # the battery program, as the scenario has a battery
    assert plan.value < oracle.optimal_return(sc.replace(battery=0.0))  # the battery-blind bound
    for policy in (PlacementPolicy(sc), RandomPolicy(0)):
        summary = run_episodes(sc, policy, 8, seed=1).summary()
        assert summary["optimality"] <= 1.0 + 1e-9 and "optimum_is_bound" not in summary
    played = run_episodes(sc, OraclePolicy(sc), 1).summary()
    assert played["return"] == pytest.approx(plan.value, abs=1e-9) and played["optimality"] == pytest.approx(1.0)


def test_a_charge_off_the_programs_lattice_is_refused_by_name():
    with pytest.raises(ConfigError, match="battery"):
        oracle.solve_battery(TINY_BATTERY.replace(layout="fixed", cost_stay=1 / 3))

import dataclasses
import math

import numpy as np
import pytest

from dqtcp.errors import DqtcpError
from dqtcp.world import engine
from dqtcp.world.engine import DOWN, LEFT, RIGHT, SCAN, STAY, UP, World
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.observation import nearest_charger, observe
from dqtcp.world.scenario import Scenario
from dqtcp.world.table import TABLE_PAYS_BELOW


def world_at(uavs, targets, **kw) -> World:
    sc = Scenario(
        n_uavs=len(uavs), k=kw.pop("k", 1), layout="explicit", targets=tuple(targets), n_targets=len(targets), **kw
    )
    w = World(sc, batch=1)
    w.uav_pos[0] = np.array(uavs)
    return w


@pytest.mark.parametrize(
    ("action", "expected"),
    [(UP, (5, 6)), (DOWN, (5, 4)), (LEFT, (4, 5)), (RIGHT, (6, 5)), (SCAN, (5, 5)), (STAY, (5, 5))],
)
def test_each_action_moves_as_the_paper_says(action, expected):
    w = world_at([(5, 5)], [(0, 0)], width=10, height=10, base=(5, 5))
    res = w.step(np.array([[action]]))
    assert tuple(w.uav_pos[0, 0]) == expected
    assert not res.blocked.any()


@pytest.mark.parametrize(("cell", "action"), [((0, 3), LEFT), ((9, 3), RIGHT), ((3, 0), DOWN), ((3, 9), UP)])
def test_walls_block_and_are_counted(cell, action):
    w = world_at([cell], [(5, 5)], width=10, height=10, base=cell)
    res = w.step(np.array([[action]]))
    assert tuple(w.uav_pos[0, 0]) == cell
    assert res.blocked[0, 0]
    assert w.episode_metrics()["blocked_moves"][0] == 1


def test_move_into_a_held_cell_is_blocked_even_if_its_holder_leaves():
    # UAV 0 moves right into UAV 1's cell while UAV 1 moves right too: the rule uses cells held now.
    w = world_at([(3, 3), (4, 3)], [(9, 9)], width=10, height=10, base=(3, 3))
    res = w.step(np.array([[RIGHT, RIGHT]]))
    assert w.uav_pos[0].tolist() == [[3, 3], [5, 3]]
    assert res.blocked[0].tolist() == [True, False]


def test_swap_is_blocked_both_ways():
    w = world_at([(3, 3), (4, 3)], [(9, 9)], width=10, height=10, base=(3, 3))
    res = w.step(np.array([[RIGHT, LEFT]]))
    assert w.uav_pos[0].tolist() == [[3, 3], [4, 3]]
    assert res.blocked[0].all()


def test_two_moves_into_one_cell_are_both_blocked():
    w = world_at([(3, 3), (5, 3), (4, 5)], [(9, 9)], width=10, height=10, base=(3, 3))
    res = w.step(np.array([[RIGHT, LEFT, STAY]]))
    assert w.uav_pos[0].tolist() == [[3, 3], [5, 3], [4, 5]]
    assert res.blocked[0].tolist() == [True, True, False]


def test_off_grid_move_does_not_alias_a_cell_of_another_row():
    # x = -1 on row 1 would be cell id W - 1 on row 0 if ids were used without the wall check.
    w = world_at([(0, 1), (9, 0)], [(5, 5)], width=10, height=10, base=(0, 1))
    w.step(np.array([[LEFT, UP]]))
    assert w.uav_pos[0].tolist() == [[0, 1], [9, 1]]


def test_no_two_uavs_ever_share_a_cell_under_random_play():
    sc = Scenario(width=6, height=6, n_uavs=8, k=2, n_targets=4, max_steps=50, layout="random")
    w = World(sc, batch=64, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        w.step(rng.integers(0, 6, size=(64, 8)))
        cells = w.uav_pos[..., 0] + sc.width * w.uav_pos[..., 1]
        assert all(len(set(row)) == sc.n_uavs for row in cells.tolist())
        assert (w.uav_pos >= 0).all() and (w.uav_pos[..., 0] < sc.width).all() and (w.uav_pos[..., 1] < sc.height).all()
        w.reset(w.t >= sc.max_steps)


def test_scan_sensing_counts_only_scanning_uavs_within_radius():
    w = world_at([(5, 5), (5, 6)], [(5, 9), (9, 9)], width=12, height=12, base=(5, 5), radius=4.0, k=2)
    res = w.step(np.array([[SCAN, STAY]]))
    # (5,5) -> (5,9) is 4 <= R; (5,5) -> (9,9) is 5.66 > R; the staying UAV does not sense.
    assert res.degree[0].tolist() == [1, 0]
    res = w.step(np.array([[SCAN, SCAN]]))
    assert res.degree[0].tolist() == [2, 0]


def test_always_sensing_senses_from_the_new_cell():
    w = world_at([(5, 4)], [(5, 9)], width=12, height=12, base=(5, 4), radius=4.0, sensing="always")
    assert w.step(np.array([[STAY]])).degree[0].tolist() == [0]
    assert w.step(np.array([[UP]])).degree[0].tolist() == [1]


def test_reward_levels_with_k_1():
    w = world_at([(2, 2)], [(2, 3), (9, 9)], width=12, height=12, base=(2, 2), radius=2.0)
    res = w.step(np.array([[SCAN]]))
    assert res.reward[0] == 20 - 10


def test_reward_levels_with_k_2_include_partial_coverage():
    w = world_at([(2, 2), (3, 2)], [(2, 3), (5, 2), (11, 11)], width=12, height=12, base=(2, 2), radius=2.0, k=2)
    res = w.step(np.array([[SCAN, SCAN]]))
    # (2,3): both cover -> +20; (5,2): only the second (distance 2) -> +10; (11,11): nobody -> -10.
    assert res.degree[0].tolist() == [2, 1, 0]
    assert res.reward[0] == 20 + 10 - 10
    assert res.agent_rewards[0].tolist() == [20.0, 20.0]


def test_difference_reward_is_team_minus_team_without_the_uav():
    w = world_at(
        [(2, 2), (3, 2)], [(2, 3), (5, 2)], width=12, height=12, base=(2, 2), radius=2.0, k=2, credit="difference"
    )
    res = w.step(np.array([[SCAN, SCAN]]))
    # without UAV 0: (2,3) has 1 (+10), (5,2) has 1 (+10): 20 -> its credit 30 - 20 = 10.
    # without UAV 1: (2,3) has 1 (+10), (5,2) has 0 (-10): 0 -> its credit 30 - 0 = 30.
    assert res.reward[0] == 30
    assert res.agent_rewards[0].tolist() == [10.0, 30.0]


def test_k_coverage_objective_pays_each_uav_for_k_covered_targets_above_all_partial_ones():
    kw = dict(width=12, height=12, base=(2, 2), radius=2.0, k=2, credit="difference", objective="k_coverage")
    w = world_at([(2, 2), (3, 2)], [(2, 3), (5, 2)], **kw)
    bonus = w.scenario.k_bonus
    assert bonus == 2 * (20 - (-10)) + 1  # more than the reward terms of all targets can differ by
    res = w.step(np.array([[SCAN, SCAN]]))
    # The team reward is the reward terms alone; each UAV's credit adds the bonus of the k-covered
    # target (2,3) that it takes away when it is left out.
    assert res.reward[0] == 30
    assert res.agent_rewards[0].tolist() == [10.0 + bonus, 30.0 + bonus]
    team = world_at([(2, 2), (3, 2)], [(2, 3), (5, 2)], **{**kw, "credit": "team"})
    assert team.step(np.array([[SCAN, SCAN]])).agent_rewards[0].tolist() == [30.0 + bonus] * 2
    assert Scenario(objective="reward").k_bonus == 0


def test_metrics_and_truncation():
    w = world_at([(2, 2)], [(2, 3), (9, 9)], width=12, height=12, base=(2, 2), radius=2.0, max_steps=4)
    rewards = []
    for t, a in enumerate([SCAN, STAY, SCAN, SCAN]):
        res = w.step(np.array([[a]]))
        rewards.append(res.reward[0])
        assert res.truncated[0] == (t == 3)
        assert not res.terminated[0]
    m = w.episode_metrics()
    assert m["return"][0] == sum(rewards) == 10 - 20 + 10 + 10
    assert m["k_coverage"][0] == 0.5  # last step: one of two targets covered
    assert m["mean_k_coverage"][0] == pytest.approx((0.5 + 0 + 0.5 + 0.5) / 4)
    assert m["coverage_1"][0] == 0.5
    assert m["steps"][0] == 4


def test_terminate_on_full_coverage_ends_the_episode():
    w = world_at([(2, 2)], [(2, 3)], width=12, height=12, base=(2, 2), radius=2.0, terminate_on_full_coverage=True)
    assert not w.step(np.array([[STAY]])).done[0]
    res = w.step(np.array([[SCAN]]))
    assert res.terminated[0] and not res.truncated[0]


def test_radius_is_euclidean_and_inclusive():
    assert engine.radius_sq_cells(4.0) == 16
    assert engine.radius_sq_cells(1.5) == 2
    assert engine.radius_sq_cells(0.5) == 0


def test_random_layouts_are_distinct_cells_off_the_start_cells_and_seeded():
    sc = Scenario(width=5, height=5, n_uavs=4, k=2, n_targets=21, layout="random")
    a, b = World(sc, batch=32, seed=7), World(sc, batch=32, seed=7)
    assert np.array_equal(a.target_pos, b.target_pos)
    starts = set(sc.start_cells)
    for layout in a.target_pos.tolist():
        cells = [tuple(c) for c in layout]
        assert len(set(cells)) == 21 and not starts & set(cells)
    a.reset()
    assert not np.array_equal(a.target_pos, b.target_pos)


@pytest.mark.parametrize("at_once", [False, True])
@pytest.mark.parametrize("m", [2, 3])  # sparse (m² <= 8 free cells) and dense: both ways of drawing at once
def test_random_layouts_give_every_ordered_choice_of_distinct_cells_the_same_chance(at_once, m):
    from scipy.stats import chisquare

    from dqtcp.world.layouts import draw_targets

    sc = Scenario(width=3, height=3, n_uavs=1, k=1, n_targets=m, layout="random")
    choices = 8 * 7 * (6 if m == 3 else 1)
    drawn = draw_targets(sc, np.random.default_rng(0), 300 * choices, at_once=at_once)
    ids = drawn[..., 0] + 3 * drawn[..., 1]
    (start,) = [x + 3 * y for x, y in sc.start_cells]
    assert (np.sort(ids, axis=1)[:, 1:] != np.sort(ids, axis=1)[:, :-1]).all() and not (ids == start).any()
    _, counts = np.unique(ids @ (9 ** np.arange(m)), return_counts=True)
    assert counts.size == choices and chisquare(counts).pvalue > 1e-3


def test_fixed_layout_comes_from_the_scenario_seed():
    sc = Scenario(layout="fixed", seed=5)
    assert np.array_equal(World(sc, batch=3, seed=1).target_pos[0], World(sc, batch=1, seed=2).target_pos[0])
    assert not np.array_equal(fixed_layout(sc), fixed_layout(sc.replace(seed=6)))


@pytest.mark.parametrize("bad", [np.array([[6]]), np.array([[-1]]), np.array([[0.5]]), np.array([[0, 1]])])
def test_bad_actions_get_one_clear_error(bad):
    w = World(Scenario(), batch=1)
    with pytest.raises(DqtcpError, match="action"):
        w.step(bad)


def test_radius_compares_exactly_not_through_a_rounded_root():
    # math.sqrt(13) is a float a little below the true root: squared distance 13 lies outside it.
    assert engine.radius_sq_cells(math.sqrt(13)) == 12
    assert engine.radius_sq_cells(3.6055512754639896) == 13  # the next float up is above the root
    assert engine.radius_sq_cells(1e200) == 2**62  # far past any grid, and no endless loop
    w = world_at([(0, 0)], [(2, 3)], width=6, height=6, base=(0, 0), radius=math.sqrt(13))
    assert w.step(np.array([[SCAN]])).degree[0, 0] == 0
    assert observe(w)[0, 0, 2 + 2] == 0.0  # the in-range flag of the observation agrees
    w = world_at([(0, 0)], [(2, 3)], width=6, height=6, base=(0, 0), radius=3.6055512754639896)
    assert w.step(np.array([[SCAN]])).degree[0, 0] == 1
    assert observe(w)[0, 0, 2 + 2] == 1.0


def _observe_float64(world: World) -> np.ndarray:
    """The vector observation by its formulas in float64, cast at the end (docs/semantics.md's table)."""
    sc = world.scenario
    scale = np.array([sc.width - 1, sc.height - 1], dtype=np.float64)
    rows = []
    for e in range(world.batch):
        per_env = []
        for i in range(sc.n_uavs):
            me = world.uav_pos[e, i]
            parts = [me / scale]
            parts += [(world.uav_pos[e, o] - me) / scale for o in range(sc.n_uavs) if o != i]
            for j in range(sc.n_targets):
                d = world.target_pos[e, j] - me
                parts.append(np.r_[d / scale, float(d @ d <= world.radius_sq), world.degree[e, j] / sc.n_uavs])
            if sc.energy:
                parts.append(np.r_[world.battery[e, i] / sc.battery, nearest_charger(world)[e, i] / scale])
            parts.append(np.r_[(sc.max_steps - world.t[e]) / sc.max_steps])
            per_env.append(np.concatenate(parts))
        rows.append(per_env)
    return np.array(rows).astype(np.float32)


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(layout="random"),
        Scenario(n_uavs=4, k=2, layout="random"),
        Scenario(n_uavs=3, k=2, n_targets=9, width=4096, height=37, radius=900.0, layout="random"),
        Scenario(n_uavs=2, battery=40.0, chargers=((0, 0), (19, 19)), layout="random", max_steps=17),
    ],
    ids=["single", "kcov", "wide", "battery"],
)
def test_float32_observations_equal_the_float64_formulas_bit_for_bit(scenario):
    world = World(scenario, batch=6, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(scenario.max_steps + 3):
        got = observe(world)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, _observe_float64(world))
        result = world.step(rng.integers(0, 6, size=(6, scenario.n_uavs)))
        world.reset(result.done)


def _plain_step(world: World, actions: np.ndarray) -> dict[str, np.ndarray]:
    """One step of the batch in the plainest numpy: (B, n, n) and (B, n, m, 2) arrays and their reductions,
    on copies of the world's arrays. The engine computes it faster; this says what it must equal."""
    sc = world.scenario
    pos, battery, lost = world.uav_pos.copy(), world.battery.copy(), world.lost.copy()
    active = ~lost & (battery > 0) if sc.energy else np.ones(actions.shape, dtype=bool)
    acts = np.where(active, actions, STAY)
    dest = pos + engine.MOVES[acts]
    moving = acts < SCAN
    x, y = dest[..., 0], dest[..., 1]
    ok = moving & (x >= 0) & (x < sc.width) & (y >= 0) & (y < sc.height)
    if sc.no_fly_mask is not None:
        ok &= ~sc.no_fly_mask[np.clip(x, 0, sc.width - 1), np.clip(y, 0, sc.height - 1)]
    here = pos[..., 0] + sc.width * pos[..., 1]
    there = np.where(ok, x + sc.width * y, -1)
    onto_held = (there[..., :, None] == here[..., None, :]).any(-1)
    same = (there[..., :, None] == there[..., None, :]) & ~np.eye(sc.n_uavs, dtype=bool)
    ok &= ~onto_held & ~same.any(-1)
    pos = np.where(ok[..., None], dest, pos)
    sensing = (np.ones(acts.shape, dtype=bool) if sc.sensing == "always" else acts == SCAN) & active
    on_charger = engine.charger_mask(sc)[pos[..., 0], pos[..., 1]]
    energy = engine.action_energy(acts, on_charger, sc) * active
    now_lost = np.zeros(acts.shape, dtype=bool)
    if sc.energy:
        energy = np.minimum(energy, battery)
        battery = np.minimum(battery - energy + np.where(on_charger & ~lost, sc.recharge, 0.0), sc.battery)
        now_lost = (battery <= 0) & ~on_charger & ~lost
    diff = pos[..., :, None, :] - world.target_pos[..., None, :, :]
    covers = ((diff * diff).sum(-1) <= world.radius_sq) & sensing[..., :, None]
    degree = covers.sum(1)
    reward = engine.target_rewards(degree, sc).sum(-1)
    own_cost = sc.energy_cost * energy - sc.penalty_lost * now_lost
    paid = reward + sc.k_bonus * (degree >= sc.k).sum(-1)
    if sc.credit == "difference":
        without = degree[:, None, :] - covers
        paid_without = engine.target_rewards(without, sc).sum(-1) + sc.k_bonus * (without >= sc.k).sum(-1)
        agent_rewards = paid[:, None] - paid_without - own_cost
    else:
        agent_rewards = np.repeat((paid - own_cost.sum(-1))[:, None], sc.n_uavs, axis=1)
    return {
        "uav_pos": pos,
        "reward": reward - own_cost.sum(-1),
        "agent_rewards": agent_rewards,
        "degree": degree,
        "sensing": sensing,
        "blocked": moving & ~ok,
        "energy": energy,
        "lost": now_lost,
        "battery": battery,
        "last_kcov": (degree >= sc.k).sum(-1) / sc.n_targets,
        "last_cov1": (degree >= 1).sum(-1) / sc.n_targets,
        "ep_blocked": world.ep_blocked + (moving & ~ok).sum(-1),
    }


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(layout="random"),
        Scenario(n_uavs=4, k=2, layout="random", credit="difference", objective="k_coverage"),
        Scenario(n_uavs=6, k=3, layout="random", sensing="always", reward_k=0.3, reward_partial=0.1),
        Scenario(n_uavs=20, k=2, n_targets=12, width=9, height=9, layout="random", credit="difference"),
        Scenario(
            n_uavs=3,
            k=2,
            battery=12.0,
            chargers=((0, 0),),
            energy_cost=0.7,
            penalty_lost=-5.0,
            layout="random",
            no_fly_rects=((4, 4, 6, 6),),
            credit="difference",
        ),
    ],
    ids=["single", "kcov-difference", "always-fractional", "twenty-uavs", "battery-no-fly"],
)
@pytest.mark.parametrize("batch", [1, 300], ids=["one-world", "many-worlds"])  # both sides of kernels.SLICES_FROM
def test_step_equals_the_plain_formulas_bit_for_bit(scenario, batch):
    world = World(scenario, batch=batch, seed=5)
    rng = np.random.default_rng(1)
    for _ in range(2 * scenario.max_steps):
        actions = rng.integers(0, 6, size=(batch, scenario.n_uavs))
        expected = _plain_step(world, actions)
        result = world.step(actions)
        for name, want in expected.items():
            got = getattr(result, name) if hasattr(result, name) else getattr(world, name)
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), name
        world.reset(result.done)


@pytest.mark.parametrize("largest", [4096, 2**15, 2**17, 10**6], ids=["grid", "int16", "int17", "million"])
def test_sensed_equals_the_plain_formula_for_any_cells(largest):
    rng = np.random.default_rng(2)
    pos, targets = rng.integers(0, largest, size=(700, 4, 2)), rng.integers(0, largest, size=(700, 5, 2))
    sensing = rng.random((700, 4)) < 0.7
    radius_sq = (largest // 3) ** 2
    diff = pos[:, :, None, :] - targets[:, None, :, :]
    want = ((diff * diff).sum(-1) <= radius_sq) & sensing[:, :, None]
    covers, degree = engine.sensed(pos, sensing, targets, radius_sq)
    assert 0 < want.sum() < want.size
    np.testing.assert_array_equal(covers, want)
    np.testing.assert_array_equal(degree, want.sum(1))
    assert degree.dtype == np.int64 and degree.flags.c_contiguous


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(),
        Scenario(width=10, height=10, layout="random"),
        Scenario(width=9, height=7, layout="random", sensing="always", energy_cost=0.3),
        Scenario(energy_cost=0.3, sensing="always", chargers=((10, 10), (3, 3))),
        Scenario(credit="difference", objective="k_coverage", terminate_on_full_coverage=True, radius=9.0),
        Scenario(no_fly_rects=((8, 8, 9, 12),), observe_nearest=2, max_steps=7),
    ],
    ids=["fixed", "random", "random-always", "energy-cost-always", "difference-terminate", "no-fly-nearest"],
)
def test_a_world_of_one_reads_its_steps_from_a_table_with_the_same_numbers(scenario):
    """One UAV without a battery steps from a table built by the engine's own step: every result, every
    state array and the observation must equal those of an environment of a larger batch, which computes."""
    assert engine.tabulates(scenario)
    one, two = World(scenario, batch=1, seed=4), World(scenario, batch=2, seed=4)
    two.target_pos[0] = one.target_pos[0]
    rng = np.random.default_rng(0)
    read = 0
    for step in range(4 * scenario.max_steps):
        action = int(rng.integers(0, 6))
        got, want = one.step(np.array([action])), two.step(np.array([[action], [SCAN]]))
        read += one.last_transition is not None
        for field in dataclasses.fields(got):
            a, b = getattr(got, field.name), getattr(want, field.name)[:1]
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), field.name
        for name in World.STATE:
            a, b = getattr(one, name), getattr(two, name)[:1]
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
        if step in (2 * scenario.max_steps + 1, 3 * scenario.max_steps + 1):  # writes from outside are read
            where = (one.uav_pos, two.uav_pos) if step < 3 * scenario.max_steps else (one.target_pos, two.target_pos)
            for array in where:
                array[0, 0] = (3, 1)
        assert observe(one).tobytes() == observe(two)[:1].tobytes()
        if got.done[0]:
            one.reset()
            two.reset(np.array([True, False]))
            two.target_pos[0] = one.target_pos[0]
            assert observe(one).tobytes() == observe(two)[:1].tobytes()
    assert read == 4 * scenario.max_steps


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(width=10, height=10, layout="random"),
        Scenario(width=9, height=7, layout="random", sensing="always", energy_cost=0.3),
        Scenario(layout="random", credit="difference", objective="k_coverage", terminate_on_full_coverage=True),
        Scenario(layout="random", n_targets=12, radius=1.0),
    ],
    ids=["scan", "always", "difference-terminate", "many-targets"],
)
def test_each_new_layouts_table_equals_one_built_from_every_entry(scenario):
    """A world of one steps again only the entries that sense when the layout changes: every array of
    each such table must equal the table a world builds from scratch on that layout."""
    one = World(scenario, batch=1, seed=5)
    for _ in range(4):
        one.reset()
        table = one.transitions()
        whole = World(scenario, batch=1, seed=0)
        whole.target_pos[:] = one.target_pos
        fresh = whole.transitions()
        assert table is not None and fresh is not None and table is not fresh
        for field in dataclasses.fields(table):
            a, b = getattr(table, field.name), getattr(fresh, field.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), field.name
            else:
                assert a == b, field.name


def test_a_world_of_one_stepped_past_its_episode_end_observes_as_a_computing_world_does():
    scenario = Scenario(max_steps=5)
    one, two = World(scenario, batch=1, seed=0), World(scenario, batch=2, seed=0)
    for _ in range(scenario.max_steps + 3):  # the engine itself does not refuse steps past the end
        one.step(np.array([SCAN])), two.step(np.array([[SCAN], [SCAN]]))
        assert one.last_transition is not None
        assert observe(one).tobytes() == observe(two)[:1].tobytes()
    assert observe(one)[0, 0, -1] < 0  # the time left runs below 0 as the formula says


def test_only_worlds_whose_steps_are_a_function_of_cell_and_action_tabulate():
    assert not engine.tabulates(Scenario(n_uavs=2, k=2))
    assert not engine.tabulates(Scenario(battery=20.0))
    assert not engine.tabulates(Scenario(width=100, height=100, base=(50, 50)))  # a table too large to hold
    assert engine.tabulates(Scenario(width=90, height=90, base=(45, 45)))
    # With random layouts only while a new layout's entries to step again (the W H scans, or all W H 6
    # entries when a UAV always senses) are at most TABLE_PAYS_BELOW per step of an episode.
    steps, per_step = 30, TABLE_PAYS_BELOW
    for sensing, sensing_actions in (("scan", 1), ("always", engine.N_ACTIONS)):
        side = math.isqrt(per_step * steps // sensing_actions)
        for width, height, max_steps, pays in ((side, side, steps, True), (side + 1, side, steps, False)):
            sc = Scenario(width=width, height=height, layout="random", sensing=sensing, max_steps=max_steps)
            assert engine.tabulates(sc) == pays, (sensing, width, height)
            assert engine.tabulates(sc.replace(max_steps=2 * max_steps))  # longer episodes read a table more
            assert engine.tabulates(sc.replace(layout="fixed"))
    assert not World(Scenario(), batch=2).transitions()


@pytest.mark.parametrize(
    ("batch", "n"), [(3, 4), (700, 4), (700, 16), (50, 40)], ids=["plain", "uav-first", "uav-first-16", "sorted"]
)
def test_each_kernel_gives_the_plain_rules_numbers_bit_for_bit(batch, n):
    from dqtcp.world import kernels, rules

    rng = np.random.default_rng(3)
    width = height = 12
    no_fly = rng.random((width, height)) < 0.1
    pos = np.stack([rng.permutation(width * height)[:n] for _ in range(batch)])
    pos = np.stack([pos % width, pos // width], axis=-1)
    actions = rng.integers(0, 6, size=(batch, n))
    for got, want in zip(
        kernels.move(pos, actions, width, height, no_fly), rules.move(pos, actions, width, height, no_fly)
    ):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    targets = rng.integers(0, width, size=(batch, 7, 2))
    sensing = rng.random((batch, n)) < 0.6
    for got, want in zip(kernels.sensed(pos, sensing, targets, 9), rules.sensed(pos, sensing, targets, 9)):
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype
    mask = rng.random((batch, n)) < 0.5
    np.testing.assert_array_equal(kernels.count(mask, -1), mask.sum(-1))

"""Fuzzing: random valid worlds keep the engine's invariants; random bad input gets dqtcp's own error.

The number of examples is fixed by the hypothesis profile: ``ci`` by default, ``long`` with
``pytest tests/test_fuzz.py --hypothesis-profile=long`` (``make fuzz``).
"""

import contextlib
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dqtcp import config
from dqtcp.envs.gym_env import TargetCoverageEnv
from dqtcp.envs.pettingzoo_env import TargetCoverageParallelEnv
from dqtcp.errors import DqtcpError
from dqtcp.settings import tomllib
from dqtcp.world import engine
from dqtcp.world.observation import obs_bounds, observe
from dqtcp.world.scenario import Scenario

finite = st.floats(min_value=-100, max_value=100, allow_nan=False)


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    width, height = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    n = draw(st.integers(1, min(6, width * height - 1)))
    m = draw(st.integers(1, min(8, width * height - n)))
    # A held-out share needs layouts to spare: with a handful of layouts, all may be held out.
    holdout = draw(st.sampled_from([0.0, 0.05, 0.5])) if math.comb(width * height - n, m) >= 100 else 0.0
    return Scenario(
        width=width,
        height=height,
        n_uavs=n,
        n_targets=m,
        radius=draw(st.floats(0.1, 8.0)),
        k=draw(st.integers(1, n)),
        reward_k=draw(finite),
        reward_partial=draw(finite),
        penalty_uncovered=draw(finite),
        base=(draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))),
        layout=draw(st.sampled_from(["fixed", "random"])),
        sensing=draw(st.sampled_from(["scan", "always"])),
        max_steps=draw(st.integers(1, 12)),
        terminate_on_full_coverage=draw(st.booleans()),
        credit=draw(st.sampled_from(["team", "difference"])),
        seed=draw(st.integers(0, 2**32 - 1)),
        observation=draw(st.sampled_from(["vector", "grid"])),
        holdout=holdout,
    )


def recount(world: engine.World, sensing: np.ndarray) -> np.ndarray:
    """Coverage degrees from the definition, target by target, with float distances."""
    degree = np.zeros(world.target_pos.shape[:2], dtype=np.int64)
    for b, i, j in np.ndindex(world.batch, world.scenario.n_uavs, world.scenario.n_targets):
        dx, dy = world.uav_pos[b, i] - world.target_pos[b, j]
        degree[b, j] += bool(sensing[b, i]) and math.hypot(dx, dy) <= world.scenario.radius
    return degree


@given(scenario=scenarios(), batch=st.integers(1, 4), seed=st.integers(0, 2**16), steps=st.integers(1, 25))
def test_random_worlds_keep_the_engine_invariants(scenario, batch, seed, steps):
    sc = scenario
    world = engine.World(sc, batch=batch, seed=seed)
    rng = np.random.default_rng(seed)
    levels = (sc.reward_k, sc.reward_partial, sc.penalty_uncovered) if sc.k > 1 else (sc.reward_k, sc.penalty_uncovered)
    low, high = obs_bounds(sc)
    for _ in range(steps):
        step = world.step(rng.integers(0, engine.N_ACTIONS, size=(batch, sc.n_uavs)))
        pos = world.uav_pos
        assert (pos >= 0).all() and (pos[..., 0] < sc.width).all() and (pos[..., 1] < sc.height).all()
        cells = pos[..., 0] * sc.height + pos[..., 1]
        assert all(len(set(row)) == sc.n_uavs for row in cells), "two UAVs share a cell"
        np.testing.assert_array_equal(step.degree, recount(world, step.sensing))
        slack = 1e-9 * (1 + sc.n_targets * max(map(abs, levels)))
        assert (step.reward >= sc.n_targets * min(levels) - slack).all()
        assert (step.reward <= sc.n_targets * max(levels) + slack).all()
        spread = sc.n_targets * (max(levels) - min(levels)) + slack
        assert (np.abs(step.agent_rewards) <= max(spread, np.abs(step.reward).max() + slack)).all()
        for name, values in world.episode_metrics().items():
            if name in ("k_coverage", "mean_k_coverage", "coverage_1"):
                assert ((values >= 0) & (values <= 1)).all(), name
        assert (world.ep_blocked <= world.t * sc.n_uavs).all()
        obs = observe(world)
        assert ((obs >= low) & (obs <= high)).all(), "observation outside its bounds"
        world.reset(step.done)


bad_values = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.booleans(),
    st.lists(st.integers(-5, 30), max_size=4),
    st.lists(st.lists(st.integers(-5, 30), max_size=3), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
real_keys = sorted(
    {f"{s}.{f}" for s, cls in config.SECTIONS.items() for f in cls.__dataclass_fields__}
    | {"agents.uav_0.lr", "agents.uav_9.gamma", "agents.x"}
)
keys = st.one_of(st.sampled_from(real_keys), st.text(max_size=10))


@given(entries=st.dictionaries(keys, bad_values, max_size=4), preset=st.sampled_from([None, "paper-kcov", "nope"]))
def test_random_configs_are_accepted_or_refused_with_a_config_error(entries, preset):
    data: dict = {}
    for key, value in entries.items():
        *tables, leaf = key.split(".")
        node = data
        for name in tables:
            node = node.setdefault(name, {}) if isinstance(node.get(name, {}), dict) else {}
        node[leaf] = value
    try:
        cfg = config.build(data, preset=preset)
    except DqtcpError:
        return
    again = config.build(tomllib.loads(cfg.to_toml()))
    assert again.to_toml() == cfg.to_toml()


@given(texts=st.lists(st.text(max_size=30), max_size=3))
def test_random_override_strings_are_accepted_whole_or_refused_with_a_config_error(texts):
    try:
        cfg = config.build(overrides=texts)
    except DqtcpError:
        return
    assert all("=" in text for text in texts), "an override without '=' was accepted"
    assert config.build(tomllib.loads(cfg.to_toml())).to_toml() == cfg.to_toml()


@given(text=st.text(max_size=200))
def test_random_toml_files_are_accepted_whole_or_refused_with_a_config_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("toml") / "c.toml"
    path.write_text(text, encoding="utf-8")
    try:
        cfg = config.load(path)
    except DqtcpError:
        return
    tomllib.loads(text)  # only a file that is TOML is accepted
    assert config.build(tomllib.loads(cfg.to_toml())).to_toml() == cfg.to_toml()


actions = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
    st.lists(st.one_of(st.integers(-3, 8), st.floats(-1, 7)), max_size=5),
    st.lists(st.lists(st.integers(-3, 8), max_size=3), max_size=3),
)


@given(action=actions)
def test_random_actions_step_or_get_a_dqtcp_error(action):
    world = engine.World(Scenario(width=5, height=5, n_uavs=2, n_targets=2), batch=2)
    env = TargetCoverageEnv("paper-single")
    env.reset(seed=0)
    par = TargetCoverageParallelEnv(Scenario(width=5, height=5, n_uavs=2, n_targets=2))
    par.reset(seed=0)
    for call in (
        lambda: world.step(np.asarray(action, dtype=object) if action is None else action),
        lambda: env.step(action),
        lambda: par.step({"uav_0": action, "uav_1": 4}),
    ):
        with contextlib.suppress(DqtcpError):
            call()


def test_the_fuzz_tests_do_refuse_what_is_wrong():
    """The fuzz tests above accept either outcome; these inputs must be refused."""
    with pytest.raises(DqtcpError):
        config.build({"scenario": {"radius": math.nan}})
    with pytest.raises(DqtcpError):
        engine.World(Scenario(), batch=1).step(np.array([[7]]))
    with pytest.raises(DqtcpError):
        TargetCoverageEnv("paper-single").step(2.5)

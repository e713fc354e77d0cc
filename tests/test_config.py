from pathlib import Path

import pytest

from dqtcp import config
from dqtcp.errors import ConfigError
from dqtcp.world.scenario import PRESETS, Scenario, preset


def test_presets_match_the_spec():
    single = preset("paper-single")
    assert (single.n_uavs, single.k, single.n_targets, single.width, single.radius, single.max_steps) == (
        1,
        1,
        5,
        20,
        4.0,
        30,
    )
    assert single.targets == ((9, 6), (1, 0), (16, 0), (8, 6), (15, 4))
    kcov = preset("paper-kcov")
    assert (kcov.n_uavs, kcov.k) == (4, 2)
    assert kcov.start_cells == ((10, 10), (10, 9), (9, 10), (11, 10))


def test_start_cells_follow_chebyshev_then_manhattan_then_y_then_x():
    sc = Scenario(n_uavs=9, k=1, base=(0, 0), width=5, height=5)
    assert sc.start_cells[:4] == ((0, 0), (1, 0), (0, 1), (1, 1))
    assert sc.start_cells[4:] == ((2, 0), (0, 2), (2, 1), (1, 2), (2, 2))


def test_toml_file_and_overrides(tmp_path):
    path = tmp_path / "my.toml"
    path.write_text('preset = "paper-kcov"\n[scenario]\nradius = 5\n[agent]\nlr = 0.01\n[train]\nepisodes = 7\n')
    cfg = config.load(path, overrides=["k=3", "agent.gamma=0.9", "layout=random"])
    assert cfg.preset == "paper-kcov"
    assert (cfg.scenario.radius, cfg.scenario.k, cfg.scenario.layout, cfg.scenario.targets) == (5.0, 3, "random", ())
    assert (cfg.agent.lr, cfg.agent.gamma, cfg.train.episodes) == (0.01, 0.9, 7)


def test_resolved_config_round_trips_through_toml(tmp_path):
    cfg = config.build(preset="paper-kcov", overrides=["agent.hidden=[64, 32]", "train.seed=3", "sensing=always"])
    path = tmp_path / "config.toml"
    path.write_text(cfg.to_toml())
    assert config.load(path) == cfg


def test_explicit_targets_set_their_count_and_layout():
    cfg = config.build(overrides=["targets=[[1, 1], [2, 2]]"])
    assert cfg.scenario.layout == "explicit" and cfg.scenario.n_targets == 2


@pytest.mark.parametrize(
    ("overrides", "key", "words"),
    [
        (["raduis=5"], "raduis", "no such setting"),
        (["agent.lrr=1"], "agent.lrr", "no such setting"),
        (["bogus.x=1"], "bogus.x", "unknown table"),
        (["radius=0"], "radius", "> 0"),
        (["radius=-1"], "radius", "> 0"),
        (["radius=nan"], "radius", "finite"),
        (["radius=big"], "radius", "expected float"),
        (["k=2"], "k", "n_uavs=1"),
        (["n_uavs=2", "k=0"], "k", "[1, n_uavs=2]"),
        (["width=3", "height=3", "layout=random", "n_targets=9"], "n_targets", "[1, 8]"),
        (["objective=coverage"], "objective", "'reward', 'k_coverage'"),
        (["train.minutes=-1"], "train.minutes", "[0, 1e6]"),
        (["train.minutes=inf"], "train.minutes", "[0, 1e6]"),
        (["targets=[[1, 1], [1, 1]]"], "targets[1]", "listed twice"),
        (["targets=[[10, 10]]"], "targets[0]", "start cell"),
        (["targets=[[30, 1]]"], "targets[0]", "outside the grid"),
        (["layout=spiral"], "layout", "one of"),
        (["sensing=sometimes"], "sensing", "one of"),
        (["max_steps=0"], "max_steps", "[1, 100000]"),
        (["base=[99, 0]"], "base", "lie in the grid"),
        (["n_uavs=1.5"], "n_uavs", "expected int"),
        (["terminate_on_full_coverage=1"], "terminate_on_full_coverage", "expected bool"),
        (["agent.gamma=1.5"], "agent.gamma", "[0, 1]"),
        (["agent.hidden=[]"], "agent.hidden", "non-empty"),
        (["train.episodes=0"], "train.episodes", "[1, 1e8]"),
        (["radius"], "radius", "key=value"),
    ],
)
def test_invalid_input_names_the_key_and_the_allowed_range(overrides, key, words):
    with pytest.raises(ConfigError) as err:
        config.build(overrides=overrides)
    assert err.value.key == key
    assert words in str(err.value)


def test_a_choice_built_in_code_is_checked_against_its_type():
    from dqtcp.settings import choices

    assert choices(config.AgentConfig, "network") == ("auto", "set", "relational", "team")
    with pytest.raises(ConfigError, match=r"agent\.network.*one of 'auto', 'set'"):
        config.AgentConfig(network="bogus")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"train\.learner.*'vdn'"):
        config.TrainConfig(learner="qmix")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="credit"):
        Scenario(credit="everyone")  # type: ignore[arg-type]


def test_unknown_preset_lists_the_presets():
    with pytest.raises(ConfigError, match="paper-single"):
        config.build(preset="paper-double")


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        config.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\nradius = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        config.load(bad)
    extra = tmp_path / "extra.toml"
    extra.write_text("[world]\nradius = 2\n")
    with pytest.raises(ConfigError, match="no such table"):
        config.load(extra)


def test_every_preset_is_valid_and_documented():
    from dqtcp.world.scenario import PRESET_NOTES

    assert set(PRESETS) == set(PRESET_NOTES)
    assert set(PRESETS) == set(config.RECIPES) == set(config.RECIPE_NOTES)


def test_a_preset_trains_with_its_recipe_unless_a_file_or_set_says_otherwise(tmp_path):
    kcov = config.build(preset="paper-kcov")
    assert (kcov.train.learner, kcov.train.teacher, kcov.train.episodes) == ("shared", "placement", 300)
    assert kcov.scenario.targets == PRESETS["paper-kcov"].targets
    assert config.build(preset="paper-kcov", overrides=["train.learner=vdn"]).train.learner == "vdn"
    own = tmp_path / "own.toml"
    own.write_text('preset = "paper-kcov"\n[train]\nepisodes = 50\n')
    assert config.load(own).train.episodes == 50 and config.load(own).train.learner == "shared"
    single = config.build(preset="paper-single")
    assert single.train == config.TrainConfig(updates_per_step=2)  # its recipe: the defaults but these
    assert (single.agent.lr, single.agent.epsilon_decay_episodes, single.agent.target_update) == (0.002, 200, 10)
    assert config.build(preset="paper-single", overrides=["train.updates_per_step=4"]).train == config.TrainConfig()
    for name in PRESETS:
        config.build(preset=name)


def test_every_shipped_example_loads_and_its_commands_name_itself():
    """A user copies an example and runs the commands in its header: the file must validate and say so."""
    from importlib import resources

    from dqtcp.experiments import sweep

    folder = resources.files("dqtcp").joinpath("examples")
    names = sorted(p.name for p in folder.iterdir() if p.name.endswith(".toml"))
    assert "random-single-5min.toml" in names
    for name in names:
        path = Path(str(folder.joinpath(name)))
        if "[grid]" in path.read_text():
            assert sweep.load(path).trials, name
        else:
            assert config.load(path).train.episodes > 0, name
        assert f"examples/{name}" in path.read_text(), f"{name}'s header does not show how to run it"

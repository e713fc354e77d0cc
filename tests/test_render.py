import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import dqtcp
from dqtcp.cli import main
from dqtcp.envs.render import HEADER_PX, LEGEND_ROW_PX, TARGET_K, TARGET_NONE, TARGET_PARTIAL, UAV_COLOURS
from dqtcp.world import engine

PX = 24


def pixel(frame, cell, height=20, inset=-6):
    """The colour near the centre of a cell (off the centre, where a degree label may be drawn)."""
    x, y = cell
    return tuple(int(v) for v in frame[HEADER_PX + (height - 1 - y) * PX + PX // 2 + inset, x * PX + PX // 2 + inset])


def test_gym_frames_follow_the_uav_and_colour_targets_by_coverage():
    env = gym.make("dqtcp/TargetCoverage-v1", render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (HEADER_PX + 20 * PX + LEGEND_ROW_PX, 20 * PX, 3) and frame.dtype == np.uint8
    assert pixel(frame, (10, 10)) == UAV_COLOURS[0]
    assert pixel(frame, (9, 6)) == TARGET_NONE  # 4.1 from the base: out of range
    env.step(engine.DOWN)
    env.step(engine.SCAN)
    frame = env.render()
    assert pixel(frame, (10, 9)) == UAV_COLOURS[0] and pixel(frame, (10, 10)) != UAV_COLOURS[0]
    assert pixel(frame, (9, 6)) == TARGET_K


def test_parallel_frames_show_partial_and_k_coverage():
    env = dqtcp.parallel_env("paper-kcov", render_mode="rgb_array")
    env.reset(seed=0)
    target = (10, 4)
    # UAV 1 starts at (10, 9); three moves down bring it within R of (10, 4).
    for _ in range(3):
        env.step({"uav_0": 5, "uav_1": 1, "uav_2": 5, "uav_3": 5})
    env.step({"uav_0": 5, "uav_1": 4, "uav_2": 5, "uav_3": 5})
    assert pixel(env.render(), target) == TARGET_PARTIAL
    env.step({"uav_0": 5, "uav_1": 4, "uav_2": 5, "uav_3": 1})
    env.step({"uav_0": 5, "uav_1": 4, "uav_2": 5, "uav_3": 1})
    env.step({"uav_0": 5, "uav_1": 4, "uav_2": 5, "uav_3": 1})
    env.step({"uav_0": 5, "uav_1": 4, "uav_2": 5, "uav_3": 4})  # (11, 7) and (10, 6) both scan
    assert pixel(env.render(), target) == TARGET_K


def test_human_mode_runs_headless():
    env = gym.make("dqtcp/TargetCoverage-v1", render_mode="human")
    env.reset(seed=0)
    env.step(0)
    assert env.render() is None
    env.close()


def test_unknown_render_mode_is_refused():
    with pytest.raises(dqtcp.DqtcpError, match="render_mode"), pytest.warns(UserWarning, match="render_mode"):
        gym.make("dqtcp/TargetCoverage-v1", render_mode="ascii")


@pytest.mark.parametrize("policy", ["placement", "random"])
def test_render_command_writes_a_gif_with_every_step(policy, tmp_path):
    out = tmp_path / "ep.gif"
    assert main(["render", "--preset", "paper-kcov", "--policy", policy, "--episodes", "2", "--out", str(out)]) == 0
    gif = Image.open(out)
    assert gif.n_frames == 2 * 31 and gif.size == (20 * PX, HEADER_PX + 20 * PX + 2 * LEGEND_ROW_PX)


def test_render_oracle_policy_earns_the_optimum(tmp_path, capsys):
    out = tmp_path / "oracle.gif"
    assert main(["render", "--preset", "paper-single", "--policy", "oracle", "--out", str(out)]) == 0
    from dqtcp.judge.evaluate import run_episodes
    from dqtcp.judge.oracle_policy import OraclePolicy

    sc = dqtcp.preset("paper-single")
    assert run_episodes(sc, OraclePolicy(sc), 1).summary()["optimality"] == 1.0


def test_render_needs_a_run_for_the_greedy_policy(capsys):
    assert main(["render", "--preset", "paper-single", "--policy", "greedy"]) == 2
    assert "run folder" in capsys.readouterr().err
    assert main(["render", "--preset", "paper-single", "--policy", "random", "--symmetric-play"]) == 2
    assert "--symmetric-play" in capsys.readouterr().err


@pytest.fixture
def two_runs(tmp_path):
    runs = []
    for seed in (0, 1):
        out = tmp_path / f"seed{seed}"
        assert (
            main(
                [
                    "train",
                    "--episodes",
                    "24",
                    "--seed",
                    str(seed),
                    "--quiet",
                    "--out",
                    str(out),
                    "--set",
                    "train.tensorboard=true",
                ]
            )
            == 0
        )
        runs.append(out)
    return runs


def test_plots_for_one_and_several_runs(two_runs, tmp_path):
    assert {"reward.png", "kcoverage.png", "heatmap.png"} <= {p.name for p in two_runs[0].iterdir()}
    visits = np.load(two_runs[0] / "visits.npy")
    assert visits.shape == (20, 20) and visits.sum() == 24 * 30
    out = tmp_path / "plots"
    assert main(["plot", *map(str, two_runs), "--out", str(out), "--format", "svg"]) == 0
    assert {p.name for p in out.iterdir()} == {"reward.svg", "kcoverage.svg", "heatmap.svg"}
    assert "95% interval" in (out / "reward.svg").read_text()
    assert "greedy policy (mean over runs, evaluation)" in (out / "reward.svg").read_text()


def test_a_team_plot_draws_the_placement_bound_and_render_writes_a_still(tmp_path, capsys):
    run = tmp_path / "kcov"
    assert main(["train", "--preset", "paper-kcov", "--episodes", "16", "--quiet", "--out", str(run)]) == 0
    assert main(["plot", str(run), "--out", str(tmp_path / "plots"), "--format", "svg"]) == 0
    assert "bound: the best placement every step (3000)" in (tmp_path / "plots" / "reward.svg").read_text()
    assert "oracle maximum, reachable at step 30 (100%)" in (tmp_path / "plots" / "kcoverage.svg").read_text()
    still = tmp_path / "end.png"
    assert main(["render", str(run), "--frame", "30", "--out", str(still)]) == 0
    assert Image.open(still).size == (20 * PX, HEADER_PX + 20 * PX + 2 * LEGEND_ROW_PX)
    capsys.readouterr()
    assert main(["render", str(run), "--frame", "31", "--out", str(still)]) == 2
    assert "frames 0 to 30" in capsys.readouterr().err
    assert main(["render", str(run), "--out", str(tmp_path / "x.png")]) == 2
    assert "a still needs --frame N" in capsys.readouterr().err


def test_tensorboard_event_files_hold_the_scalars(two_runs):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(two_runs[0] / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"charts/return", "charts/k_coverage", "charts/epsilon", "eval/return", "eval/optimality"} <= tags
    returns = [e.value for e in acc.Scalars("charts/return")]
    assert len(returns) == 24 and all(-1500 <= r <= 660 for r in returns)


def test_config_command_prints_a_config_that_loads_back(tmp_path, capsys):
    assert main(["config", "paper-kcov"]) == 0
    path = tmp_path / "mine.toml"
    path.write_text(capsys.readouterr().out)
    from dqtcp import config

    assert config.load(path) == config.build(preset="paper-kcov")
    assert "# sensing radius R in cells" in path.read_text()


def test_render_plays_the_teams_optimal_plan(tmp_path, capsys):
    from dqtcp.cli import main

    small = ["--preset", "paper-kcov", "--set", "width=6", "--set", "height=6", "--set", "layout=fixed"]
    small += ["--set", "n_targets=2", "--set", "max_steps=5", "--set", "radius=1.5", "--set", "base=[0, 0]"]
    out = tmp_path / "oracle.gif"
    assert main(["render", *small, "--policy", "oracle", "--out", str(out)]) == 0
    assert out.stat().st_size > 0 and "oracle policy" in capsys.readouterr().out


def test_gifs_and_stills_need_no_pygame_and_a_live_window_says_how_to_get_it(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "pygame", None)  # as on a plain install: import pygame fails
    out = tmp_path / "x.gif"
    assert main(["render", "--preset", "paper-kcov", "--policy", "random", "--out", str(out)]) == 0
    assert Image.open(out).n_frames == 31
    assert main(["render", "--preset", "paper-kcov", "--policy", "random", "--live"]) == 2
    err = capsys.readouterr().err
    assert "needs pygame" in err and "pip install pygame" in err and "dqtcp[render]'" not in err


def test_a_frame_has_a_legend_that_tells_targets_uavs_and_digits_apart():
    from dqtcp.envs.render import Renderer

    sc = dqtcp.preset("paper-kcov")
    renderer = Renderer()
    words = [key[2] for row in renderer._legend_rows(sc, 20 * PX) for key in row]
    assert words == [
        "2-covered",
        "covered by 1 UAV",
        "not covered",
        "UAV (its number)",
        "sensing range",
        "digit on a target: UAVs covering it",
    ]
    frame = renderer.draw(engine.World(sc, batch=1, seed=0))
    legend = frame[HEADER_PX + 20 * PX :].reshape(-1, 3)
    for colour in (TARGET_K, TARGET_PARTIAL, TARGET_NONE, UAV_COLOURS[0]):
        assert (legend == colour).all(-1).any(), colour

"""The ``dqtcp`` command: train, evaluate, oracle, presets and examples."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqtcp import config as config_mod
from dqtcp import settings
from dqtcp.errors import ConfigError, DqtcpError, RunError, TrainingInterrupted
from dqtcp.version import __version__
from dqtcp.world import metrics
from dqtcp.world.scenario import PRESET_NOTES, PRESETS

if TYPE_CHECKING:
    from dqtcp.learn.train import TrainResult

POLICIES = ("greedy", "random", "placement", "oracle")
BASELINES = ("placement", "scan", "random")
EXAMPLES = {
    "plot": "examples:\n  dqtcp plot runs/single\n  dqtcp plot runs/seed0 runs/seed1 runs/seed2 --out plots --format svg",
    "config": "examples:\n  dqtcp config paper-kcov > my.toml\n  dqtcp train --config my.toml",
    "render": "examples:\n  dqtcp render runs/single --out single.gif\n  dqtcp render runs/kcov --live\n"
    "  dqtcp render runs/kcov --frame 30 --out kcov-end.png\n"
    "  dqtcp render --preset paper-kcov --policy placement --out placement.gif",
    "train": "examples:\n  dqtcp train --preset paper-single --seed 0 --out runs/single\n"
    "  dqtcp train --config my.toml --set radius=5 --set train.episodes=2000\n"
    "  dqtcp train --resume runs/single",
    "evaluate": "examples:\n  dqtcp evaluate runs/single\n  dqtcp evaluate runs/single --layouts random --episodes 200 --json\n"
    "  dqtcp evaluate runs/any --layouts heldout --count 1000 --layout-seed 7\n"
    "  dqtcp evaluate runs/any --layouts-file my-targets.toml\n"
    "  dqtcp evaluate runs/assign --layouts heldout --set n_uavs=32 --set k=3 --set n_targets=60 --set width=48 --set height=48\n"
    "  dqtcp evaluate --policy placement --preset paper-kcov --set objective=k_coverage --layouts heldout --json",
    "sweep": "examples:\n  dqtcp sweep examples/sweep-radius.toml --workers 2\n"
    "  dqtcp sweep examples/sweep-radius.toml --backend ray --address ray://head:10001",
    "sweep-report": "examples:\n  dqtcp sweep-report sweeps/sweep-radius",
    "examples": "examples:\n  dqtcp examples\n  dqtcp examples random-kcov && dqtcp train --config random-kcov.toml",
    "oracle": "examples:\n  dqtcp oracle --preset paper-single --json\n  dqtcp oracle --preset paper-single --set radius=3",
}


MAX_EPISODES = 100_000
"""Most episodes (or held-out layouts) one evaluate plays: about a minute of oracle work per 10,000."""
MAX_RENDERED = 100
"""Most episodes one GIF holds (each frame is a picture in memory)."""


def _count(limit: int, low: int = 1) -> Any:
    """An argparse type: a whole number in [low, limit]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text[:40]!r}") from None
        if not low <= value <= limit:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {limit:,}], got {value}")
        return value

    return parse


def _number(low: float, high: float) -> Any:
    """An argparse type: a finite number in [low, high] (so never NaN)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
        if not low <= value <= high:  # also refuses NaN
            raise argparse.ArgumentTypeError(f"must be in [{low:g}, {high:g}], got {text[:40]}")
        return value

    return parse


_fps = _number(0.2, 60)
"""Frames per second of a GIF."""
_seconds = _number(0.1, 86400)
"""A solver's time limit."""


def _path(text: str) -> Path:
    """An argparse type: a path the system can take (no NUL character, which no file name holds)."""
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text[:200]!r} holds a NUL character, which no file name can")
    return Path(text)


def _picture(text: str) -> Path:
    """An argparse type: a .gif (an episode) or .png (a still) file to write, in a folder that exists."""
    path = _path(text)
    if path.suffix.lower() not in (".gif", ".png"):
        raise argparse.ArgumentTypeError(f"must name a .gif file (or a .png with --frame), got {text[:200]!r}")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text[:200]!r} is a folder; name a .gif file in it")
    if not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"the folder {str(path.parent)[:200]!r} does not exist")
    return path


def _scenario_args(
    p: argparse.ArgumentParser,
    changes: str = "override a setting, e.g. radius=5 or agent.lr=0.001 (repeatable)",
    base: str = "",
) -> None:
    p.add_argument("--preset", help=f"{base}base preset ({', '.join(PRESETS)}); default paper-single or the config's")
    p.add_argument("--config", type=_path, help=f"{base}TOML config file with [scenario], [agent] and [train] tables")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=changes)


def parser() -> argparse.ArgumentParser:
    """The argument parser of the ``dqtcp`` command."""
    top = argparse.ArgumentParser(prog="dqtcp", description="Deep Q-learning for target k-coverage by UAVs (DQTCP).")
    top.add_argument("--version", action="version", version=f"dqtcp {__version__}")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser(
        "train", help="train DQN UAVs and write a run folder", epilog=EXAMPLES["train"], formatter_class=fmt
    )
    _scenario_args(p)
    p.add_argument("--seed", type=int, help="seed of the run (same as --set train.seed=S)")
    p.add_argument("--episodes", type=int, help="training episodes (same as --set train.episodes=N)")
    p.add_argument(
        "--learner",
        choices=settings.choices(config_mod.TrainConfig, "learner"),
        help="multi-UAV learner (same as --set train.learner=L)",
    )
    p.add_argument("--out", type=_path, help="run folder to write (default runs/PRESET-seedS)")
    p.add_argument("--force", action="store_true", help="replace the run folder if it exists")
    p.add_argument(
        "--resume",
        type=_path,
        metavar="DIR",
        help="go on with the run in DIR from its last checkpoint, exactly (its settings come from DIR)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-plots",
        dest="plots",
        action="store_false",
        help="write no figures at the end (about a second of CPU; `dqtcp plot DIR` draws them later)",
    )

    p = sub.add_parser(
        "evaluate",
        help="run a trained run's greedy policy and score it against the oracle",
        epilog=EXAMPLES["evaluate"],
        formatter_class=fmt,
    )
    p.add_argument("run", type=_path, nargs="?", help="run folder written by dqtcp train (or a baseline: --policy)")
    p.add_argument(
        "--policy",
        choices=BASELINES,
        help="score a baseline instead of a run: the greedy placement heuristic, scan in place or random play, "
        "on the scenario of --preset, --config and --set",
    )
    _scenario_args(
        p,
        "change the scenario, e.g. n_uavs=32 (repeatable): a run's weights play it unchanged; a grid of another "
        "size moves a centred base to its centre, and new target counts or grids draw random layouts",
        base="the scenario to play, in place of a run's own: ",
    )
    p.add_argument(
        "--pilot",
        choices=("step", "planned"),
        help="what flies the placement baseline's or an assign run's plan (default: the run's train.pilot, step for --policy)",
    )
    p.add_argument(
        "--plan-samples",
        type=_count(4096),
        help="an assign run's plans decoded per layout, the best flown (default: the run's agent.plan_samples)",
    )
    p.add_argument(
        "--plan-search",
        action=argparse.BooleanOptionalAction,
        help="finish an assign run's plans by local search (default: the run's agent.plan_search)",
    )
    p.add_argument(
        "--episodes",
        "--count",
        type=_count(MAX_EPISODES),
        default=10,
        help=f"episodes, or layouts with heldout (default 10, at most {MAX_EPISODES:,})",
    )
    p.add_argument(
        "--layouts",
        choices=("fixed", "random", "heldout"),
        default="fixed",
        help="the run's own layout; fresh random layouts; or held-out layouts that training never meets, "
        "each scored against its oracle (with a histogram)",
    )
    p.add_argument(
        "--layouts-file",
        type=_path,
        help="score the layouts of a file instead (TOML layouts = [[[x, y], ...], ...] or JSON)",
    )
    p.add_argument(
        "--seed",
        "--layout-seed",
        type=int,
        default=12345,
        help="seed of the random or held-out layouts (default 12345)",
    )
    p.add_argument("--out", type=_path, help="folder for heldout.png and heldout.csv (default: the run folder)")
    p.add_argument(
        "--episode-optimum",
        action="store_true",
        help="with several UAVs, also score each episode against the team's episode optimum (travel and "
        "blocking included) and the end k-coverage reachable in it: two integer programs per layout",
    )
    p.add_argument(
        "--time-limit",
        type=_seconds,
        default=60.0,
        help="seconds per integer program with --episode-optimum (default 60): a last cap after the work limit of "
        "5000 branch-and-bound nodes, which gives the same answer on any machine; past either, the best plan found "
        "(the JSON counts the layouts the time cap stopped, episodes_timed_out)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _symmetric_play_arg(p)

    p = sub.add_parser(
        "oracle",
        help="the exact optimal return of a scenario's layout (one UAV)",
        epilog=EXAMPLES["oracle"],
        formatter_class=fmt,
    )
    _scenario_args(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument(
        "--episode",
        action="store_true",
        help="with several UAVs, also plan the whole episode (travel and blocking included): the team's "
        "optimal return and the most targets k-covered at the last step, by an integer program; with "
        "batteries, count the charge in the path bound instead (minutes on energy-kcov)",
    )
    p.add_argument(
        "--time-limit",
        type=_seconds,
        default=120.0,
        help="seconds per integer program, placement or episode (default 120); past it, the best found and its gap "
        "(episode programs stop first at 5000 branch-and-bound nodes, the same on any machine; the answer's "
        "stopped_by names the limit that ended it)",
    )

    p = sub.add_parser(
        "render",
        help="watch a policy: an episode GIF, or a live window",
        epilog=EXAMPLES["render"],
        formatter_class=fmt,
    )
    p.add_argument(
        "run", type=_path, nargs="?", help="run folder (its greedy policy); omit to render a baseline on a preset"
    )
    _scenario_args(p)
    p.add_argument(
        "--policy",
        choices=POLICIES,
        help="greedy (a run's, the default with a run), random, placement or oracle (the optimal plan; for a "
        "team, the best whole-episode plan found in 60 s)",
    )
    p.add_argument(
        "--episodes",
        type=_count(MAX_RENDERED),
        default=1,
        help=f"episodes to record (default 1, at most {MAX_RENDERED})",
    )
    p.add_argument(
        "--layouts", choices=("fixed", "random"), default="fixed", help="the scenario's layout or fresh random ones"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of random layouts and the random policy")
    _symmetric_play_arg(p)
    p.add_argument(
        "--out", type=_picture, help="GIF to write (default episode.gif in the run folder, or ./episode.gif)"
    )
    p.add_argument(
        "--frame",
        type=_count(100_000, low=0),
        metavar="N",
        help="write only frame N (0: before the first step) as a PNG still, for a figure (default frame-N.png)",
    )
    p.add_argument("--live", action="store_true", help="also show the episodes in a window")
    p.add_argument("--fps", type=_fps, default=6.0, help="frames per second (default 6, from 0.2 to 60)")

    p = sub.add_parser(
        "plot",
        help="the paper's figures for one run or several seeds, and a heat map",
        epilog=EXAMPLES["plot"],
        formatter_class=fmt,
    )
    p.add_argument("runs", type=_path, nargs="+", help="run folders (several: mean and 95%% band over them)")
    p.add_argument("--out", type=_path, help="folder for the figures (default: the run folder, or ./plots for several)")
    p.add_argument("--format", choices=("png", "svg"), default="png", help="image format (default png)")

    p = sub.add_parser(
        "sweep",
        help="run many trials (seeds x settings) from a sweep file, locally or on Ray",
        epilog=EXAMPLES["sweep"],
        formatter_class=fmt,
    )
    p.add_argument("file", type=_path, help="sweep file (TOML: preset/config, seeds, [set], [grid])")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="process pool (default) or Ray tasks")
    p.add_argument("--address", help="Ray cluster to join (with --backend ray); default: start a local Ray")
    p.add_argument("--workers", type=_count(4096), help="trials at once, >= 1 (default: the CPUs of this machine)")
    p.add_argument("--out", type=_path, help="sweep folder (default sweeps/FILE-STEM)")
    p.add_argument("--retry", action="store_true", help="also run again the trials that failed last time")

    p = sub.add_parser(
        "sweep-report",
        help="a sweep's table (mean and 95%% interval over seeds per setting) and plot",
        epilog=EXAMPLES["sweep-report"],
        formatter_class=fmt,
    )
    p.add_argument("sweep", type=_path, help="sweep folder written by dqtcp sweep")
    p.add_argument("--out", type=_path, help="folder for report.md, report.csv and sweep.png (default: the sweep's)")

    sub.add_parser("presets", help="list the built-in scenarios")
    p = sub.add_parser(
        "examples",
        help="list the example configs shipped with dqtcp, or copy one to start from",
        epilog=EXAMPLES["examples"],
        formatter_class=fmt,
    )
    p.add_argument("name", nargs="?", help="an example to copy (its name, with or without .toml)")
    p.add_argument("--out", type=_path, default=Path("."), help="folder to copy it into (default: here)")
    p = sub.add_parser(
        "config",
        help="print a commented TOML config to start a scenario of one's own",
        epilog=EXAMPLES["config"],
        formatter_class=fmt,
    )
    p.add_argument("preset", nargs="?", default="paper-single", help="preset to start from (default paper-single)")
    return top


def _load(args: argparse.Namespace, extra: Sequence[str] = ()) -> config_mod.RunConfig:
    return config_mod.load(args.config, preset=args.preset, overrides=[*args.overrides, *extra])


def cmd_train(args: argparse.Namespace) -> int:
    from dqtcp.experiments.training import resume, train
    from dqtcp.learn.memory import check_memory
    from dqtcp.rundir.runs import remove_temporaries, replace_run_folder, reusable

    if args.resume is not None:
        given = [
            flag
            for flag, value in (
                ("--preset", args.preset),
                ("--config", args.config),
                ("--set", args.overrides),
                ("--seed", args.seed),
                ("--episodes", args.episodes),
                ("--learner", args.learner),
                ("--out", args.out),
                ("--force", args.force),
            )
            if value
        ]
        if given:
            raise DqtcpError(f"--resume takes every setting from the run folder; drop {', '.join(given)}")
        with _interrupt_names(args.resume):
            return _report(resume(args.resume, progress=not args.quiet, plots=args.plots), args.resume, args.plots)
    extra = []
    if args.seed is not None:
        extra.append(f"train.seed={args.seed}")
    if args.episodes is not None:
        extra.append(f"train.episodes={args.episodes}")
    if args.learner is not None:
        extra.append(f"train.learner={args.learner}")
    cfg = _load(args, extra)
    check_memory(cfg)  # before --force replaces anything
    out = args.out or Path("runs") / f"{cfg.preset}-seed{cfg.train.seed}"
    if reusable(out):  # what a run that failed at its start left: only the lock
        remove_temporaries(out)
    elif out.exists():
        if not args.force:
            raise RunError(f"run folder {str(out)!r} exists; pass --force to replace it or choose another --out")
        replace_run_folder(out)
    with _interrupt_names(out):
        return _report(train(cfg, out=out, progress=not args.quiet, plots=args.plots), out, args.plots)


@contextlib.contextmanager
def _interrupt_names(folder: Path) -> Iterator[None]:
    """A Ctrl-C that training's own handling did not catch (a second one, or one while the folder is set
    up) ends as TrainingInterrupted, naming the checkpoint to resume from when there is one."""
    from dqtcp.rundir import checkpoints

    try:
        yield
    except KeyboardInterrupt:
        kept = (Path(folder) / checkpoints.NAME).is_file()
        where = f"; the last checkpoint is kept: dqtcp train --resume {folder}" if kept else ""
        raise TrainingInterrupted(f"interrupted{where}") from None


def _report(result: TrainResult, out: Path, plots: bool = True) -> int:
    final = result.final
    print(f"trained {result.episodes} episodes in {result.wall_time:.1f} s -> {out}")
    if result.ended_by == "minutes":
        print(
            f"the time budget (train.minutes) ended it at episode {result.episodes}; to repeat this run exactly: "
            f"dqtcp train --config {out / 'config.toml'} --episodes {result.episodes} --set train.minutes=0 --out NEW_FOLDER"
        )
    _print_table(
        {k: final[k] for k in metrics.HEADLINE if k in final},
        "greedy policy",
    )
    if plots:
        print(f"plots: {out / 'reward.png'}  {out / 'kcoverage.png'}")
    else:
        print(f"no plots (--no-plots); to draw them: dqtcp plot {out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from dqtcp.judge import reports
    from dqtcp.learn.memory import check_play_memory

    scenario, policy, symmetric = _evaluated(args)
    check_play_memory(scenario, args.episodes)
    if args.episode_optimum and scenario.n_uavs == 1:
        raise ConfigError("--episode-optimum", "is for teams; one UAV is always scored against its exact optimum")
    if args.layouts == "heldout" or args.layouts_file is not None:
        return _evaluate_layouts(args, scenario, policy, symmetric)
    scenario = scenario.replace(layout="random") if args.layouts == "random" else scenario
    summary, spread = reports.episodes_report(scenario, policy, args.episodes, args.seed, _team_limit(args))
    if args.json:
        report = {
            "run": _played(args),
            "scenario": reports.shape(scenario),
            "layouts": args.layouts,
            "seed": args.seed,
            "symmetric_play": symmetric,
        }
        print(_json({**report, **summary, **spread}))
    else:
        print(f"{_name(args, symmetric)} on {args.layouts} layouts (seed {args.seed}), mean ± 95% interval")
        width = max([18, *map(len, summary)])
        for key, value in summary.items():
            half = spread["ci95"].get(key, math.nan)
            half = 0.0 if abs(half) <= 1e-9 * max(1.0, abs(value)) else half  # rounding noise of equal values
            print(f"  {key:{width}s} {value:10.4g}" + (f" ± {half:.3g}" if math.isfinite(half) else ""))
    return 0


def _evaluated(args: argparse.Namespace) -> tuple[Any, Any, bool]:
    """The scenario to play, the policy and whether it plays symmetrically: a run's greedy policy (on its
    scenario, or on the one --set makes of it) or a baseline's."""
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy

    random_layouts = args.layouts != "fixed" or args.layouts_file is not None
    if args.run is None and args.policy is None:
        raise DqtcpError("name a run folder to evaluate, or a baseline with --policy placement|scan|random")
    if args.run is not None:
        from dqtcp.learn.train import load_learner
        from dqtcp.rundir.runs import load_config

        if args.policy is not None:
            raise DqtcpError("a run folder brings its own policy; drop --policy")
        trained = load_config(args.run)
        elsewhere = args.preset is not None or args.config is not None
        base = config_mod.load(args.config, preset=args.preset).scenario if elsewhere else trained.scenario
        scenario = config_mod.scenario_with(base, args.overrides, random_layouts)
        for flag, value in (
            ("--pilot", args.pilot),
            ("--plan-samples", args.plan_samples),
            ("--plan-search", args.plan_search),
        ):
            if value is not None and trained.train.learner != "assign":
                raise ConfigError(
                    flag, f"is for the assign learner's plans; this run's learner is {trained.train.learner!r}"
                )
        cfg, learner = load_learner(
            args.run, args.symmetric_play, scenario, args.pilot, args.plan_samples, args.plan_search
        )
        symmetric = all(cfg.agent_for(i).symmetric_play for i in range(cfg.scenario.n_uavs))
        return cfg.scenario, learner.policy(), symmetric
    if args.symmetric_play is not None:
        raise DqtcpError("--symmetric-play is how a run's greedy policy plays; give a run folder")
    for flag, value in (("--plan-samples", args.plan_samples), ("--plan-search", args.plan_search)):
        if value is not None:
            raise ConfigError(flag, "is for an assign run's plans; give its run folder")
    base = config_mod.load(args.config, preset=args.preset).scenario
    scenario = config_mod.scenario_with(base, args.overrides, random_layouts)
    if args.policy == "placement":
        return scenario, PlacementPolicy(scenario, scenario.objective, pilot=args.pilot or "step"), False
    if args.pilot is not None:
        raise ConfigError("--pilot", "flies the placement baseline's plan; --policy scan and random do not fly one")
    return scenario, ScanInPlacePolicy() if args.policy == "scan" else RandomPolicy(args.seed), False


def _played(args: argparse.Namespace) -> str:
    """What was evaluated, for reports: the run folder or the baseline."""
    return str(args.run) if args.run is not None else f"policy:{args.policy}"


def _name(args: argparse.Namespace, symmetric: bool) -> str:
    if args.run is None:
        return f"{args.policy} baseline"
    return f"{_greedy_name(symmetric)} of {args.run}"


def _team_limit(args: argparse.Namespace) -> float | None:
    """Seconds per team episode program when --episode-optimum asks for them."""
    return args.time_limit if args.episode_optimum else None


def _greedy_name(symmetric: bool) -> str:
    return "greedy policy (symmetric play)" if symmetric else "greedy policy"


def _evaluate_layouts(args: argparse.Namespace, scenario: Any, policy: Any, symmetric: bool) -> int:
    from dqtcp.judge import heldout, reports

    if args.layouts_file is not None:
        layouts, source = heldout.read_layouts(args.layouts_file, scenario), str(args.layouts_file)
    else:
        layouts, source = heldout.heldout_layouts(scenario, args.episodes, args.seed), f"held-out seed {args.seed}"
    out = Path(args.out or args.run or Path("."))
    title = f"{args.run.name if args.run is not None else args.policy}: {len(layouts)} layouts ({source})"
    summary = reports.layouts_report(scenario, policy, layouts, args.seed, out, title, _team_limit(args))
    files = {key: summary.pop(key) for key in ("histogram", "per_layout")}
    if args.json:
        print(
            _json(
                {
                    "run": _played(args),
                    "scenario": reports.shape(scenario),
                    "source": source,
                    "seed": args.seed,
                    "symmetric_play": symmetric,
                    **summary,
                }
            )
        )
    else:
        _print_table(
            {k: v for k, v in summary.items() if k != "score" and not isinstance(v, dict | list)},
            f"{summary['score']} of the {_name(args, symmetric)} on {len(layouts)} layouts ({source})",
        )
        print(f"histogram: {files['histogram']}  per layout: {files['per_layout']}")
    return 0


def cmd_oracle(args: argparse.Namespace) -> int:
    from dqtcp.judge import reports
    from dqtcp.world import engine

    cfg = _load(args)
    sc = cfg.scenario
    report: dict[str, Any] = {"preset": cfg.preset, **reports.oracle_report(sc, args.time_limit, args.episode)}
    placement, most = report["placement"], report["k_coverage_placement"]
    if args.json:
        print(_json(report))
        return 0
    if sc.n_uavs == 1:
        plan = report["single"]
        print(f"optimal return: {plan['value']:g} (never sensing: {sc.no_coverage_return:g})")
        print("plan: " + " ".join(_runs_of(plan["actions"])))
    cells = " ".join(f"({x},{y})" for x, y in placement["cells"])
    unproven = (
        ""
        if placement["optimal"]
        else f" (best found in {args.time_limit:g} s; no placement earns over {placement['bound']:g})"
    )
    print(
        f"best static placement of {sc.n_uavs} UAV(s), all sensing: {cells}, team reward {placement['step_reward']:g} per step{unproven}"
    )
    unproven = "" if most["optimal"] else f" (best found in {args.time_limit:g} s; at most {most['bound']:g})"
    print(
        f"largest fraction of targets {sc.k}-covered at once: {most['k_fraction']:.0%} ({most['k_covered']} of {sc.n_targets}){unproven}"
    )
    print(f"no episode can return more than {report['return_bound']:g} ({sc.max_steps} steps at the best placement)")
    if "return_bound_reach" in report:
        print(
            f"nor more than {report['return_bound_reach']:g}, the way out included (each step at the best "
            "placement of the cells the team can reach by then)"
        )
    if "return_bound_paths" in report:
        converged = "" if report["return_bound_paths_converged"] else ", stopped at the round limit"
        charge = (
            ", batteries counted"
            if report["return_bound_paths_batteries"]
            else (", batteries left out (--episode counts them)" if sc.energy else "")
        )
        print(
            f"nor more than {report['return_bound_paths']:.6g}, along paths (each UAV's path, blocking left "
            f"out{charge}{converged})"
        )
    if "episode" in report:
        best, most_end = report["episode"], report["episode_k_coverage"]
        limit = {"nodes": "the node limit", "time": "the time cap", "solver": "the solver"}.get(best["stopped_by"], "")
        proven = (
            "optimal"
            if best["optimal"]
            else f"best found, bound {best['bound']:g}, gap {best['gap']:.1%}, stopped by {limit}"
        )
        print(f"best episode return, travel included: {best['value']:g} ({proven}, {best['seconds']:.0f} s)")
        proven = "optimal" if most_end["optimal"] else f"bound {most_end['bound']:g}"
        print(f"most targets {sc.k}-covered at the last step: {most_end['value']:g} of {sc.n_targets} ({proven})")
        for u in range(sc.n_uavs):
            print(f"  uav_{u}: " + " ".join(_runs_of([engine.ACTIONS[int(a[u])] for a in best["actions"]])))
    if sc.energy and report["bounds_only"]:
        print(
            "batteries are not modelled by these programs: the returns and the placement above are upper "
            "bounds here (a battery only takes plans away); no-fly zones and the energy cost are exact"
        )
    elif sc.energy:
        print(
            "the optimal return follows the battery exactly (charge, recharging, a lost UAV); the placement is a bound"
        )
    return 0


def _symmetric_play_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--symmetric-play",
        action=argparse.BooleanOptionalAction,
        help="greedy play by each action's mean value over the grid's mirror images, or not (default: as the "
        "run's agent.symmetric_play says); a run trained with agent.augment gains most",
    )


def cmd_render(args: argparse.Namespace) -> int:
    from dqtcp.envs import render
    from dqtcp.judge.oracle_policy import OraclePolicy
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
    from dqtcp.world import engine

    policy_name = args.policy or ("greedy" if args.run else "placement")
    if args.run is not None:
        from dqtcp.learn.train import load_learner

        cfg, learner = load_learner(args.run, args.symmetric_play)
        if args.overrides or args.config or args.preset:
            raise DqtcpError("a run folder brings its own scenario; drop --preset, --config and --set")
    elif policy_name == "greedy":
        raise DqtcpError("the greedy policy needs a run folder: dqtcp render RUN")
    elif args.symmetric_play is not None:
        raise DqtcpError("--symmetric-play is how a run's greedy policy plays; give a run folder")
    else:
        cfg = _load(args)
    scenario = cfg.scenario.replace(layout="random") if args.layouts == "random" else cfg.scenario
    if policy_name == "greedy":
        policy: Any = learner.policy()
    elif policy_name == "random":
        policy = RandomPolicy(args.seed)
    elif policy_name == "placement":
        policy = PlacementPolicy(scenario)
    else:
        policy = OraclePolicy(scenario)
    if not args.live:
        render.headless()
    world = engine.World(scenario, batch=1, seed=args.seed)
    kind = ".gif" if args.frame is None else ".png"
    default = "episode.gif" if args.frame is None else f"frame-{args.frame}.png"
    out = args.out or ((args.run / default) if args.run is not None else Path(default))
    if out.suffix.lower() != kind:
        raise DqtcpError(
            f"--out {str(out)!r} must name a {kind} file" + (" (a still needs --frame N)" if kind == ".gif" else "")
        )
    frames = render.record(world, policy, args.episodes, live=args.live, fps=args.fps)
    if args.frame is not None:
        if args.frame >= len(frames):
            raise DqtcpError(f"--frame {args.frame}: the episode(s) have frames 0 to {len(frames) - 1}")
        render.write_png(frames[args.frame], out)
        print(f"{policy_name} policy, frame {args.frame} of {len(frames)} -> {out}")
        return 0
    render.write_gif(frames, out, fps=args.fps)
    print(f"{policy_name} policy, {args.episodes} episode(s), {len(frames)} frames -> {out}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from dqtcp.judge.plot_lines import solved_values
    from dqtcp.rundir.plots import plot_runs, recorded
    from dqtcp.rundir.runs import load_config, require_run

    folders = [require_run(f) for f in args.runs]
    out = args.out or (folders[0] if len(folders) == 1 else Path("plots"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        have = {key for key in ("optimum", "k_coverage_max") if recorded(folders, key) is not None}
        paths = plot_runs(folders, out, args.format, solved=solved_values(load_config(folders[0]).scenario, have))
    for warning in caught:
        _say(f"dqtcp: warning: {warning.message}")
    for path in paths:
        print(path)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from dqtcp.experiments import sweep, sweep_report

    plan = sweep.load(args.file, out=args.out)
    width = max(len(t.name) for t in plan.trials)
    print(f"sweep {args.file}: {len(plan.trials)} trials -> {plan.folder} ({args.backend} backend)")

    def report(outcome: sweep.Outcome, done: int, total: int) -> None:
        detail = f"{outcome.seconds:6.1f} s" if outcome.status != "failed" else outcome.error
        print(f"[{done}/{total}] {outcome.trial:{width}s} {outcome.status:7s} {detail}", flush=True)

    outcomes = sweep.run(plan, args.backend, args.workers, args.address, retry=args.retry, report=report)
    sweep_report.write(plan.folder)
    print(sweep_report.table(plan.folder), end="")
    counts = {s: sum(o.status == s for o in outcomes) for s in ("done", "skipped", "failed")}
    print(f"{counts['done']} trained, {counts['skipped']} already finished, {counts['failed']} failed")
    kept = False  # a failure with an error file waits for --retry; a dead worker's trial resumes on a rerun
    for o in outcomes:
        if o.status == "failed":
            error_file = plan.folder / "trials" / o.trial / sweep.ERROR_FILE
            kept |= error_file.is_file()
            where = f"see {error_file}" if error_file.is_file() else "a plain rerun resumes it"
            print(f"  failed: {o.trial}: {o.error} ({where})")
    if counts["failed"]:
        print("run again with --retry to retry the failed trials" if kept else "run again to resume them")
        return 1
    return 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from dqtcp.experiments import sweep_report

    paths = sweep_report.write(args.sweep, args.out)
    print(sweep_report.table(paths[0].parent), end="")
    for path in paths:
        print(path)
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    print(config_mod.commented_toml(config_mod.build(preset=args.preset)), end="")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    for name, sc in PRESETS.items():
        print(
            f"{name:14s} n={sc.n_uavs} k={sc.k} m={sc.n_targets} {sc.width}x{sc.height} R={sc.radius:g} steps={sc.max_steps}: {PRESET_NOTES.get(name, '')}"
        )
        print(f"{'':14s} trains to: {config_mod.RECIPE_NOTES[name]}")
    return 0


def cmd_examples(args: argparse.Namespace) -> int:
    from importlib import resources

    folder = resources.files("dqtcp").joinpath("examples")
    shipped = {p.name.removesuffix(".toml"): p for p in sorted(folder.iterdir(), key=str) if p.name.endswith(".toml")}
    if args.name is None:
        width = max(map(len, shipped))
        for name, path in shipped.items():
            first = next((line for line in path.read_text(encoding="utf-8").splitlines() if line.startswith("#")), "#")
            print(f"{name:{width}s}  {first.lstrip('# ')}")
        print("copy one with: dqtcp examples NAME [--out FOLDER]")
        return 0
    name = args.name.removesuffix(".toml")
    if name not in shipped:
        raise DqtcpError(f"no example named {args.name!r}; dqtcp examples lists {', '.join(shipped)}")
    target = args.out / f"{name}.toml"
    if not args.out.is_dir():
        raise DqtcpError(f"--out {str(args.out)!r} is not a folder")
    if target.exists():
        raise DqtcpError(f"{str(target)!r} exists; remove it or choose another --out")
    text = shipped[name].read_text(encoding="utf-8")
    target.write_text(text, encoding="utf-8")
    use = f"dqtcp sweep {target}" if "[grid]" in text else f"dqtcp train --config {target}"
    print(f"{target}  (run it: {use})")
    return 0


def _runs_of(actions: list[str]) -> list[str]:
    out: list[str] = []
    for a in actions:
        if out and out[-1].split(" x")[0] == a:
            name, _, count = out[-1].partition(" x")
            out[-1] = f"{name} x{int(count or 1) + 1}"
        else:
            out.append(a)
    return out


def _json(value: Any) -> str:
    """Strict JSON: a number that is not finite (a spread of one episode) becomes null."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(value), indent=2, allow_nan=False)


def _print_table(values: dict[str, Any], title: str) -> None:
    print(title)
    width = max([18, *map(len, values)])
    for key, value in values.items():
        print(f"  {key:{width}s} {value:10.4g}" if isinstance(value, float) else f"  {key:{width}s} {value}")


COMMANDS = {
    "train": cmd_train,
    "evaluate": cmd_evaluate,
    "oracle": cmd_oracle,
    "render": cmd_render,
    "plot": cmd_plot,
    "sweep": cmd_sweep,
    "sweep-report": cmd_sweep_report,
    "presets": cmd_presets,
    "examples": cmd_examples,
    "config": cmd_config,
}


MESSAGE_LIMIT = 600
"""Characters of an error message shown; a huge bad value is not echoed back whole."""


def _say(text: str) -> None:
    if len(text) > MESSAGE_LIMIT:
        text = text[:MESSAGE_LIMIT] + f"... ({len(text) - MESSAGE_LIMIT} more characters)"
    print(text, file=sys.stderr)


def _exiting() -> None:
    """After a Ctrl-C the process is on its way out: a further one must not break the shutdown (torch's
    and the interpreter's clean-up) with a traceback.

    A press that lands while the handler is being switched to "ignore" is reported by CPython as an
    ignored exception ("Signal 2 ignored due to race condition"); that one says nothing the user needs."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    previous = sys.unraisablehook

    def quiet(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, OSError) and "ignored due to race condition" in str(unraisable.exc_value):
            return
        previous(unraisable)

    sys.unraisablehook = quiet
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _crash_report(exc: BaseException) -> Path | None:
    """Save the traceback of an unexpected error where the user can find it and send it."""
    import tempfile
    import time
    import traceback

    try:
        with tempfile.NamedTemporaryFile(
            "w", prefix=f"dqtcp-crash-{time.strftime('%Y%m%d-%H%M%S')}-", suffix=".txt", delete=False
        ) as fh:
            fh.write(f"dqtcp {' '.join(sys.argv)}\n\n" + "".join(traceback.format_exception(exc)))
    except OSError:
        return None
    return Path(fh.name)


def _printable_anywhere() -> None:
    """Print what a terminal's encoding cannot show as escapes (a non-ASCII folder name on an ASCII
    terminal), instead of failing after the work is done and saved."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            with contextlib.suppress(ValueError, OSError):
                reconfigure(errors="backslashreplace")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line: a DqtcpError or a file the system refuses becomes one line on stderr and
    exit code 2; anything unexpected becomes one line too, with its traceback saved to a file."""
    _printable_anywhere()
    args = parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except TrainingInterrupted as exc:
        _exiting()
        _say(f"dqtcp: {exc}")
        return 130
    except DqtcpError as exc:
        _say(f"dqtcp: error: {exc}")
        return 2
    except KeyboardInterrupt:  # outside training, which names its checkpoint itself
        _exiting()
        _say("dqtcp: interrupted")
        return 130
    except OSError as exc:
        where = f": {exc.filename}" if exc.filename else ""
        _say(f"dqtcp: error: {exc.strerror or exc}{where}")
        return 2
    except MemoryError:
        _say("dqtcp: error: out of memory; ask for fewer episodes, environments or a smaller world")
        return 2
    except Exception as exc:
        report = _crash_report(exc)
        saved = f"; the traceback is in {report}" if report is not None else ""
        _say(f"dqtcp: internal error: {type(exc).__name__}: {exc}{saved}. Please report it with that file.")
        return 3


if __name__ == "__main__":
    raise SystemExit(main())

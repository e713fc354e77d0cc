"""BenchMARL's MAPPO, IPPO, IQL, VDN and QMIX on paper-kcov, judged like dqtcp's own learners.

Each algorithm trains (MLP models, one torch thread) on the scenario of
``examples/random-kcov-teacher.toml`` (random layouts, team credit, the k-coverage objective) for the
same wall-clock budget as ``benchmarks.random_kcov``, two at a time on this 2-core machine, stepping the
engine's batch as one vectorised TorchRL env (``dqtcp.experiments.benchmarl_task``). Its greedy policy
then plays one episode on each of the same 1000 held-out layouts (seed 2026), scored against each
layout's oracle; with ``--layout fixed`` it trains and plays on paper-kcov's own layout instead.
``--settings`` picks one of ``SETTINGS`` (BenchMARL's YAML defaults are tuned for VMAS: lr 5e-5, 10
worlds per batch). ``--sweep`` tunes: every swept algorithm at each setting that applies to it, on
tuning seed 0, scored on 200 validation layouts (seed 7) that the table never uses; ``--best`` then
trains each algorithm at its best setting of the sweep, on seeds that no setting was tuned on. Needs
the ``benchmarl`` extra in an environment of its own (``make benchmarl``). Writes ``benchmarks/results/benchmarl_kcov.md`` (and ``benchmarl_kcov_fixed.md``).

    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov                 # 5 x 25 min, two at a time
    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov --sweep --minutes 5      # tuning seed 0
    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov --best --algorithms mappo ippo vdn qmix \\
        --seeds 11 12 13 --minutes 25                                       # test seeds, best settings
    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov --algorithms mappo iql --settings lr5e-4
    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov --layout fixed --minutes 5 --settings lr5e-4
    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov --minutes 1 --layouts 50
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from benchmarl.experiment import Callback

from benchmarks.common import RESULTS, TEST_SEED, VALIDATION_SEED, Stopwatch, interval, iqm_text, run_jobs

ALGORITHMS = ("mappo", "ippo", "iql", "vdn", "qmix")
SWEPT = ("mappo", "ippo", "vdn", "qmix")
"""The algorithms the sweep tunes (``--sweep``) and the test runs take at their best setting (``--best``)."""
ON_POLICY = ("mappo", "ippo")
EPSILON_GREEDY = ("iql", "vdn", "qmix")
"""The algorithms that explore by epsilon-greedy, annealed over ``exploration_anneal_frames``."""


@dataclass(frozen=True)
class Setting:
    """Fields changed over BenchMARL's YAML: of the experiment, the algorithm and the MLP models."""

    label: str
    experiment: dict[str, Any] = field(default_factory=dict)
    algorithm: dict[str, Any] = field(default_factory=dict)
    model: dict[str, Any] = field(default_factory=dict)
    family: tuple[str, ...] = ALGORITHMS
    """The algorithms the setting applies to (the sweep runs it on those only)."""


FAST = {"lr": 5e-4, "on_policy_n_envs_per_worker": 100, "off_policy_n_envs_per_worker": 100}
ANNEALED = {**FAST, "exploration_anneal_frames": 150_000}
SETTINGS: dict[str, Setting] = {
    "defaults": Setting("defaults"),
    "lr5e-4": Setting("lr 5e-4, 100 worlds per batch", ANNEALED),
    "lr2e-3": Setting("lr 2e-3, 100 worlds per batch", {**ANNEALED, "lr": 2e-3}),
    "lr5e-4-small": Setting("lr 5e-4, 100 worlds per batch, 64 x 64 networks", ANNEALED, model={"num_cells": [64, 64]}),
    "lr5e-4-entropy": Setting(
        "lr 5e-4, 100 worlds per batch, entropy 0.01", ANNEALED, {"entropy_coef": 0.01}, family=ON_POLICY
    ),
    "lr5e-4-eps50k": Setting(
        "lr 5e-4, 100 worlds per batch", {**FAST, "exploration_anneal_frames": 50_000}, family=EPSILON_GREEDY
    ),
    "lr5e-4-minibatch1200": Setting(
        "lr 5e-4, 100 worlds per batch, minibatches of 1200 frames",
        {**ANNEALED, "on_policy_minibatch_size": 1200, "on_policy_n_minibatch_iters": 15},
        family=ON_POLICY,
    ),
    "lr5e-4-batch512": Setting(
        "lr 5e-4, 100 worlds per batch, training batches of 512",
        {**ANNEALED, "off_policy_train_batch_size": 512, "off_policy_n_optimizer_steps": 250},
        family=EPSILON_GREEDY,
    ),
}
"""Experiment settings over BenchMARL's YAML, by name. The sweep varies what matters most on a new layout
every episode: the learning rate (BenchMARL's 5e-5 is tuned for VMAS; 5e-4 is what MAPPO's authors use
on discrete tasks, Yu et al. 2022), the network's width (cheaper steps, more frames in the budget),
entropy for the policy-gradient learners and epsilon's schedule for the value learners, and the training
batch: on-policy minibatches of 1200 frames, 15 a collection (BenchMARL's 400, 45: the same passes over the
data in a third of the optimiser steps), off-policy batches of 512, 250 a collection (its 128, 1000: the
same samples in a quarter of the steps)."""
OLD_LABEL = "defaults, one PettingZoo env at a time"
"""Runs saved before the task stepped the engine's batch (no ``settings`` in their line)."""
SAVED = RESULTS / "benchmarl_kcov.jsonl"
"""Every finished run, one JSON line each; the table takes the latest per algorithm and seed."""


class OutOfTime(Exception):
    """Raised by the budget callback between two collected batches."""


class Budget(Callback):  # type: ignore[misc]
    """Stops a BenchMARL experiment at a wall-clock deadline (BenchMARL budgets only frames)."""

    def __init__(self, deadline: float) -> None:
        super().__init__()
        self.deadline = deadline

    def on_batch_collected(self, batch: Any) -> None:
        if time.perf_counter() > self.deadline:
            raise OutOfTime


Job = tuple[str, str, str, float, int, int, int]
"""algorithm, setting, layout ("random" or "fixed"), minutes, held-out layouts, seed, the layouts' seed."""


def configs(algorithm: str, settings: str) -> tuple[Any, Any, Any, Any]:
    """BenchMARL's experiment, algorithm, model and critic configs for one algorithm at one setting: its
    YAML defaults with the setting's changes, nothing logged or saved, and no frame budget (the wall
    clock's, :class:`Budget`). A field the config does not have is refused by name before any training."""
    from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig, VdnConfig
    from benchmarl.experiment import ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    config = ExperimentConfig.get_from_yaml()
    config.loggers, config.render, config.evaluation, config.create_json = [], False, False, False
    config.checkpoint_at_end, config.save_folder = False, os.environ.get("TMPDIR", "/tmp")
    if config.exploration_anneal_frames is None:  # a third of the YAML's frame budget, not of the 10**9 below
        config.exploration_anneal_frames = config.get_exploration_anneal_frames(on_policy=False)
    config.max_n_frames = 10**9
    setting = SETTINGS[settings]
    algorithms = {"mappo": MappoConfig, "ippo": IppoConfig, "iql": IqlConfig, "vdn": VdnConfig, "qmix": QmixConfig}
    algorithm_config, model, critic = (
        algorithms[algorithm].get_from_yaml(),
        MlpConfig.get_from_yaml(),
        MlpConfig.get_from_yaml(),
    )
    for target, changes in (
        (config, setting.experiment),
        (algorithm_config, setting.algorithm),
        (model, setting.model),
        (critic, setting.model),
    ):
        for key, value in changes.items():
            if not hasattr(target, key):
                raise AttributeError(f"setting {settings!r}: BenchMARL's {type(target).__name__} has no field {key!r}")
            setattr(target, key, value)
    return config, algorithm_config, model, critic


def train_one(job: Job) -> dict[str, Any]:
    """Train one algorithm at one setting for its wall-clock budget, then score it on held-out layouts."""
    import torch

    torch.set_num_threads(1)
    from benchmarl.experiment import Experiment

    from dqtcp.experiments.benchmarl_task import BenchmarlPolicy, DqtcpTask
    from dqtcp.judge.heldout import heldout_layouts, run, scores
    from dqtcp.world.layouts import fixed_layout

    algorithm, settings, layout, minutes, layouts, seed, layouts_seed = job
    task = DqtcpTask.of("paper-kcov", credit="team", objective="k_coverage", **_layout(layout))
    clock = Stopwatch()
    config, algorithm_config, model, critic = configs(algorithm, settings)
    experiment = Experiment(
        task=task,
        algorithm_config=algorithm_config,
        model_config=model,
        critic_model_config=critic,
        seed=seed,
        config=config,
        callbacks=[Budget(time.perf_counter() + 60 * minutes)],
    )
    with contextlib.suppress(OutOfTime):
        experiment.run()
    trained = {"wall": clock.wall, "cpu": clock.cpu, "frames": int(experiment.total_frames)}
    sc = task.scenario
    played = fixed_layout(sc)[None] if layout == "fixed" else heldout_layouts(sc, layouts, layouts_seed)
    episodes = run(sc, BenchmarlPolicy(experiment), played)
    _, ratio = scores(episodes)
    row = {
        "algorithm": algorithm,
        "settings": settings,
        "layout": layout,
        "anneal_frames": config.exploration_anneal_frames,
        "seed": seed,
        "layouts_seed": layouts_seed,
        "minutes": minutes,
        **trained,
        "episodes": trained["frames"] // sc.max_steps,
        "layouts": len(played),
        "ratio": float(ratio.mean()),
        "full": float((ratio >= 0.99).mean()),
        "return": float(episodes.metrics["return"].mean()),
    }
    with SAVED.open("a", encoding="utf-8") as fh:  # kept at once: a later run adds to the table, not over it
        fh.write(json.dumps(row) + "\n")
    return row


def _layout(layout: str) -> dict[str, str]:
    """The task's layout override: random layouts, or paper-kcov's own (the preset's, unchanged)."""
    return {"layout": "random"} if layout == "random" else {}


def _label(row: dict[str, Any]) -> str:
    """A run's settings as the table names them: with its epsilon schedule for the epsilon-greedy ones and
    its budget where the run saved it."""
    label = SETTINGS[row["settings"]].label if "settings" in row else OLD_LABEL
    if row["algorithm"] in EPSILON_GREEDY:
        if "anneal_frames" not in row:  # saved before the anneal was set: over a third of 10**9 frames
            label = f"{label}; epsilon never annealed"
        else:
            label = f"{label}, epsilon over {row['anneal_frames']:,} frames"
    return f"{label}, {row['minutes']:g} min" if "minutes" in row else label


def _scores(rows: list[dict[str, Any]]) -> list[str]:
    """The table's k-coverage ratio (and its IQM, from 3 seeds), full share and return cells: mean ± 95%
    interval over the rows."""
    ratios = [r["ratio"] for r in rows]
    iqm = iqm_text([ratios]) if len(rows) > 2 else "-"
    return [interval(ratios), iqm, interval([r["full"] for r in rows]), interval([r["return"] for r in rows], 0)]


HEADER = (
    "| policy | seeds | k-coverage / oracle | its IQM over seeds | layouts at the oracle's k-coverage | return "
    "| episodes | minutes (CPU) |",
    "|---|---|---|---|---|---|---|---|",
)


def _benchmarl_rows(rows: list[dict[str, Any]]) -> list[str]:
    """The table's header and a line per algorithm and settings: means over seeds."""
    lines = list(HEADER)
    for algorithm, label in dict.fromkeys((r["algorithm"], _label(r)) for r in rows):
        mine = [r for r in rows if r["algorithm"] == algorithm and _label(r) == label]
        episodes = int(np.mean([r["episodes"] for r in mine]))
        wall, cpu = np.mean([r["wall"] for r in mine]) / 60, np.mean([r["cpu"] for r in mine]) / 60
        lines.append(
            f"| BenchMARL {algorithm.upper()} ({label}) | {len(mine)} | {' | '.join(_scores(mine))} | {episodes:,} "
            f"| {wall:.1f} ({cpu:.1f}) |"
        )
    return lines


def _fixed_section(rows: list[dict[str, Any]]) -> str:
    """The report of the runs on paper-kcov's own layout, beside the greedy placement baseline on it."""
    from dqtcp.config import RECIPE_NOTES
    from dqtcp.experiments.benchmarl_task import DqtcpTask
    from dqtcp.judge.evaluate import run_episodes
    from dqtcp.policies.baselines import PlacementPolicy

    sc = DqtcpTask.of("paper-kcov", credit="team", objective="k_coverage", **_layout("fixed")).scenario
    greedy = run_episodes(sc, PlacementPolicy(sc, "k_coverage"), 1)
    ratio = greedy.k_coverage_ratio
    assert ratio is not None
    lines = [
        *_benchmarl_rows(rows),
        f"| greedy placement, k-coverage objective | - | {ratio[0]:.3f} | - | {float(ratio[0] >= 0.99):.3f} "
        f"| {greedy.metrics['return'][0]:.0f} | - | - |",
    ]
    return (
        "# BenchMARL on paper-kcov's own layout\n\n"
        "BenchMARL's algorithms (the settings in each row; one torch thread, two runs at a time), each for a "
        "wall-clock budget, trained and then played (one greedy episode) on paper-kcov's own layout with team "
        "credit and the k-coverage objective; k-coverage / oracle is the k-coverage at the episode's end over "
        "the layout's maximum. Written by `python -m benchmarks.benchmarl_kcov --layout fixed`. dqtcp's paper-kcov "
        f"recipe reaches {RECIPE_NOTES['paper-kcov']} ("
        "`dqtcp presets`, `benchmarks/results/paper_kcov.md`).\n\n" + "\n".join(lines)
    )


def sweep_jobs(minutes: float, saved_runs: Sequence[dict[str, Any]] = ()) -> list[Job]:
    """Every swept algorithm at every setting that applies to it, on tuning seed 0 and the validation layouts,
    but those ``saved_runs`` already holds at that budget: a sweep that stopped, or gained a setting, goes on
    where it was."""
    done = {
        (r["algorithm"], r.get("settings"), r.get("minutes"))
        for r in saved_runs
        if r.get("layouts_seed") == VALIDATION_SEED
    }
    return [
        (a, name, "random", minutes, 200, 0, VALIDATION_SEED)
        for a in SWEPT
        for name, setting in SETTINGS.items()
        if a in setting.family and name != "defaults" and (a, name, minutes) not in done
    ]


def best_settings(rows: list[dict[str, Any]]) -> dict[str, str]:
    """Each swept algorithm's setting of the highest mean k-coverage ratio on the validation layouts."""
    best: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.get("layouts_seed") == VALIDATION_SEED and r["ratio"] > best.get(r["algorithm"], {"ratio": -1.0})["ratio"]:
            best[r["algorithm"]] = r
    return {a: r["settings"] for a, r in best.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=25.0, help="wall-clock budget per run (default 25)")
    p.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), choices=ALGORITHMS)
    p.add_argument("--settings", choices=list(SETTINGS), default="defaults")
    p.add_argument(
        "--sweep",
        action="store_true",
        help="every setting of each swept algorithm on tuning seed 0 that has not run at these minutes"
        " (not --algorithms, --settings, --seeds)",
    )
    p.add_argument(
        "--best", action="store_true", help="each algorithm at its best setting of the sweep (not --settings)"
    )
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument(
        "--layout",
        choices=("random", "fixed"),
        default="random",
        help="train on random layouts and play held-out ones, or train and play on paper-kcov's own layout",
    )
    p.add_argument("--layouts", type=int, default=1000, help="held-out layouts played (with --layout random)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--report", action="store_true", help="only rebuild the table from the saved runs")
    args = p.parse_args()
    if args.minutes <= 0 or args.layouts < 1:
        p.error(f"--minutes must be > 0 and --layouts >= 1, got {args.minutes} and {args.layouts}")
    saved_runs = [json.loads(line) for line in SAVED.read_text().splitlines()] if SAVED.is_file() else []
    if args.sweep:
        jobs = sweep_jobs(args.minutes, saved_runs)
    else:
        chosen = best_settings(saved_runs) if args.best else {}
        missing = [a for a in args.algorithms if args.best and a not in chosen]
        if missing:
            p.error(f"--best: no sweep rows for {', '.join(missing)} in {SAVED.name}; run --sweep first")
        jobs = [
            (a, chosen.get(a, args.settings), args.layout, args.minutes, args.layouts, s, TEST_SEED)
            for a in args.algorithms
            for s in args.seeds
        ]
    if not args.report:
        run_jobs(
            train_one,
            jobs,
            args.workers,
            lambda r: f"{r['algorithm']} {r['settings']} seed {r['seed']}: {r['ratio']:.3f}",
        )
        saved_runs = [json.loads(line) for line in SAVED.read_text().splitlines()]
    report(saved_runs)


def report(saved_runs: list[dict[str, Any]]) -> None:
    """The pages: held-out test runs beside dqtcp's rows and the baselines, then the sweep; the fixed layout's."""
    latest = {
        (r["algorithm"], _label(r), r.get("layout", "random"), r["seed"], r.get("layouts_seed", TEST_SEED)): r
        for r in saved_runs
    }
    rows = sorted(latest.values(), key=lambda r: (ALGORITHMS.index(r["algorithm"]), _label(r), r["seed"]))
    fixed = [r for r in rows if r.get("layout") == "fixed"]
    swept = [r for r in rows if r.get("layouts_seed") == VALIDATION_SEED]
    rows = [r for r in rows if r.get("layout", "random") == "random" and r.get("layouts_seed", TEST_SEED) == TEST_SEED]
    lines = _benchmarl_rows(rows)
    saved = RESULTS / "random_kcov.json"
    if saved.is_file():  # dqtcp's own rows and the baselines, from the same layouts (benchmarks.random_kcov)
        data = json.loads(saved.read_text())
        for config in dict.fromkeys(r["config"] for r in data["runs"]):
            runs = [r for r in data["runs"] if r["config"] == config]
            for which in ("kept", "last"):
                cells = _scores([r[which] for r in runs])
                episodes = int(np.mean([r["episodes"] for r in runs]))
                wall, cpu = np.mean([r["minutes"] for r in runs]), np.mean([r["cpu_minutes"] for r in runs])
                lines.append(
                    f"| dqtcp {config}, {which} weights | {len(runs)} | {' | '.join(cells)} | {episodes:,} | {wall:.1f} ({cpu:.1f}) |"
                )
        for base in data["baselines"]:
            lines.append(
                f"| {base['policy']} | - | {base['ratio']:.3f} | - | {base['full']:.3f} | {base['return']:.0f} | - | - |"
            )
    load = os.getloadavg()[0]
    best = best_settings(swept)
    at_best = [r for r in rows if r["seed"] != 0 and best.get(r["algorithm"]) == r.get("settings")]  # test runs
    tested = ", ".join(str(s) for s in sorted({r["seed"] for r in at_best}))
    untested = [a.upper() for a in best if a not in {r["algorithm"] for r in at_best}]  # swept after its test runs
    pending = (
        f" The sweep's best setting for {' and '.join(untested)}, found after their test runs, has not run on the "
        "test seeds yet: their rows there ran the setting that was best before it."
        if untested and tested
        else ""
    )
    text = (
        "# BenchMARL on random-layout paper-kcov\n\n"
        "BenchMARL's algorithms (MLP models, one torch thread; the settings in each row, over BenchMARL's YAML "
        "defaults), each for a wall-clock budget (its minutes, and CPU minutes, are in the table) two at a time "
        f"on this 2-core machine (load average {load:.1f} when the table was written), then one greedy episode on "
        f"each of 1000 held-out layouts (seed {TEST_SEED}), scored against each layout's oracle: the layouts and "
        "the scoring of `benchmarks/results/random_kcov.md`, whose dqtcp rows and baselines are copied below. "
        "Mean ± the half-width of the 95% Student-t interval over seeds; the IQM with its 95% stratified "
        f"bootstrap interval from 3 seeds. The rows at their swept best ran on seeds {tested or '-'}, which no "
        f"setting was tuned on (the sweep below used seed 0 and other layouts); the earlier rows ran on seed 0.{pending} "
        "Written by `python -m benchmarks.benchmarl_kcov` (in the `benchmarl` venv; `--report` rebuilds the "
        "page from `benchmarl_kcov.jsonl`).\n\n" + "\n".join(lines) + "\n"
    )
    if swept:
        text += (
            f"\n## Sweep: tuning seed 0, 200 validation layouts (seed {VALIDATION_SEED})\n\n"
            "`--sweep`: every swept algorithm at each setting that applies to it. What is swept: the learning "
            "rate (5e-4, 2e-3), the networks' width (256 x 256, 64 x 64), entropy 0.01 (MAPPO, IPPO) and "
            "epsilon's schedule (annealed over 50,000 or 150,000 frames; VDN, QMIX), and the training batch "
            "(minibatches of 400 or 1200 frames for MAPPO and IPPO, batches of 128 or 512 for VDN and QMIX, "
            "each at as many passes over the data); every setting collects 100 worlds per batch. `--best` trains "
            "each algorithm's best setting (in bold) on the test seeds.\n\n"
            "| algorithm | setting | k-coverage / oracle | layouts at the oracle's k-coverage | return | episodes "
            "| minutes (CPU) |\n|---|---|---|---|---|---|---|\n"
        )
        for r in sorted(swept, key=lambda r: (ALGORITHMS.index(r["algorithm"]), -r["ratio"])):
            name = f"**{_label(r)}**" if best.get(r["algorithm"]) == r["settings"] else _label(r)
            text += (
                f"| {r['algorithm'].upper()} | {name} | {r['ratio']:.3f} | {r['full']:.3f} | {r['return']:.0f} "
                f"| {r['episodes']:,} | {r['wall'] / 60:.1f} ({r['cpu'] / 60:.1f}) |\n"
            )
    text += "\n## Per run\n\n```json\n" + json.dumps(rows + swept + fixed, indent=1) + "\n```\n"
    (RESULTS / "benchmarl_kcov.md").write_text(text)
    if fixed:
        (RESULTS / "benchmarl_kcov_fixed.md").write_text(_fixed_section(fixed) + "\n")
    print(text)


if __name__ == "__main__":
    main()

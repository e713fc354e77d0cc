"""BenchMARL's MAPPO, IPPO, IQL, VDN and QMIX on paper-kcov, judged like dqtcp's own learners.

Each algorithm trains (MLP models, one torch thread) on the scenario of
``examples/random-kcov-teacher.toml`` (random layouts, team credit, the k-coverage objective) for the
same wall-clock budget as ``benchmarks.random_kcov``, two at a time on this 2-core machine, stepping the
engine's batch as one vectorised TorchRL env (``dqtcp.experiments.benchmarl_task``). Its greedy policy
then plays one episode on each of the same 1000 held-out layouts (seed 2026), scored against each
layout's oracle; with ``--layout fixed`` it trains and plays on paper-kcov's own layout instead.
``--settings`` picks BenchMARL's YAML defaults (tuned for VMAS: lr 5e-5, 10 worlds per
batch) or ``lr5e-4``: the learning rate MAPPO's authors use on discrete tasks (Yu et al. 2022, MPE and
SMAC) and 100 worlds per batch, which collects faster. Needs the ``benchmarl`` extra in an environment
of its own (``make benchmarl``). Writes ``benchmarks/results/benchmarl_kcov.md`` (and ``benchmarl_kcov_fixed.md``).

    .venv-benchmarl/bin/python -m benchmarks.benchmarl_kcov                 # 5 x 25 min, two at a time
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
from typing import Any

import numpy as np
from benchmarl.experiment import Callback

from benchmarks.common import RESULTS, Stopwatch, run_jobs
from dqtcp.world.metrics import mean_interval

ALGORITHMS = ("mappo", "ippo", "iql", "vdn", "qmix")
SETTINGS: dict[str, tuple[str, dict[str, Any]]] = {
    "defaults": ("defaults", {}),
    "lr5e-4": (
        "lr 5e-4, 100 worlds per batch",
        {
            "lr": 5e-4,
            "on_policy_n_envs_per_worker": 100,
            "off_policy_n_envs_per_worker": 100,
            "exploration_anneal_frames": 150_000,
        },
    ),
}
"""Experiment settings over BenchMARL's YAML, by name: (the table's label, the fields changed)."""
EPSILON_GREEDY = ("iql", "vdn", "qmix")
"""The algorithms that explore by epsilon-greedy, annealed over ``exploration_anneal_frames``."""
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


def train_one(job: tuple[str, str, str, float, int, int]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig, VdnConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from dqtcp.experiments.benchmarl_task import BenchmarlPolicy, DqtcpTask
    from dqtcp.judge.heldout import heldout_layouts, run, scores
    from dqtcp.world.layouts import fixed_layout

    algorithm, settings, layout, minutes, layouts, seed = job
    task = DqtcpTask.of("paper-kcov", credit="team", objective="k_coverage", **_layout(layout))
    clock = Stopwatch()

    config = ExperimentConfig.get_from_yaml()
    config.loggers, config.render, config.evaluation, config.create_json = [], False, False, False
    config.checkpoint_at_end, config.save_folder = False, os.environ.get("TMPDIR", "/tmp")
    if config.exploration_anneal_frames is None:  # a third of the YAML's frame budget, not of the 10**9 below
        config.exploration_anneal_frames = config.get_exploration_anneal_frames(on_policy=False)
    config.max_n_frames = 10**9  # the budget is the wall clock (Budget)
    for key, value in SETTINGS[settings][1].items():
        setattr(config, key, value)
    algorithms = {"mappo": MappoConfig, "ippo": IppoConfig, "iql": IqlConfig, "vdn": VdnConfig, "qmix": QmixConfig}
    experiment = Experiment(
        task=task,
        algorithm_config=algorithms[algorithm].get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=config,
        callbacks=[Budget(time.perf_counter() + 60 * minutes)],
    )
    with contextlib.suppress(OutOfTime):
        experiment.run()
    trained = {"wall": clock.wall, "cpu": clock.cpu, "frames": int(experiment.total_frames)}
    sc = task.scenario
    played = fixed_layout(sc)[None] if layout == "fixed" else heldout_layouts(sc, layouts, 2026)
    episodes = run(sc, BenchmarlPolicy(experiment), played)
    _, ratio = scores(episodes)
    row = {
        "algorithm": algorithm,
        "settings": settings,
        "layout": layout,
        "anneal_frames": config.exploration_anneal_frames,
        "seed": seed,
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
    """A run's settings as the table names them, with its epsilon schedule for the epsilon-greedy ones."""
    label = SETTINGS[row["settings"]][0] if "settings" in row else OLD_LABEL
    if row["algorithm"] not in EPSILON_GREEDY:
        return label
    if "anneal_frames" not in row:  # saved before the anneal was set: over a third of 10**9 frames
        return f"{label}; epsilon never annealed"
    return f"{label}, epsilon over {row['anneal_frames']:,} frames"


def _scores(rows: list[dict[str, Any]]) -> list[str]:
    """The table's k-coverage ratio, full share and return cells: mean ± 95% interval over the rows."""
    cells = []
    for key, fmt in (("ratio", ".3f"), ("full", ".3f"), ("return", ".0f")):
        mean, half = mean_interval([r[key] for r in rows])
        cells.append(f"{mean:{fmt}}" + ("" if np.isnan(half) else f" ± {half:{fmt}}"))
    return cells


HEADER = (
    "| policy | seeds | k-coverage / oracle | layouts at the oracle's k-coverage | return | episodes | minutes (CPU) |",
    "|---|---|---|---|---|---|---|",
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
        f"| greedy placement, k-coverage objective | - | {ratio[0]:.3f} | {float(ratio[0] >= 0.99):.3f} "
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=25.0, help="wall-clock budget per run (default 25)")
    p.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), choices=ALGORITHMS)
    p.add_argument("--settings", choices=list(SETTINGS), default="defaults")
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
    jobs = [(a, args.settings, args.layout, args.minutes, args.layouts, s) for a in args.algorithms for s in args.seeds]
    if not args.report:
        run_jobs(train_one, jobs, args.workers, lambda r: f"{r['algorithm']} seed {r['seed']}: {r['ratio']:.3f}")
    saved_runs = [json.loads(line) for line in SAVED.read_text().splitlines()]
    latest = {(r["algorithm"], _label(r), r.get("layout", "random"), r["seed"]): r for r in saved_runs}
    rows = sorted(latest.values(), key=lambda r: (ALGORITHMS.index(r["algorithm"]), _label(r), r["seed"]))
    fixed = [r for r in rows if r.get("layout") == "fixed"]
    rows = [r for r in rows if r.get("layout", "random") == "random"]
    kinds = list(dict.fromkeys((r["algorithm"], _label(r)) for r in rows))
    lines = _benchmarl_rows(rows)
    saved = RESULTS / "random_kcov.json"
    if saved.is_file():  # dqtcp's own rows and the baselines, from the same layouts (benchmarks.random_kcov)
        data = json.loads(saved.read_text())
        for config in ("random-kcov", "random-kcov-teacher", "random-kcov-assign"):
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
                f"| {base['policy']} | - | {base['ratio']:.3f} | {base['full']:.3f} | {base['return']:.0f} | - | - |"
            )
    load = os.getloadavg()[0]
    layouts = sorted({r.get("layouts", args.layouts) for r in rows})
    text = (
        "# BenchMARL on random-layout paper-kcov\n\n"
        f"BenchMARL's {', '.join(dict.fromkeys(a.upper() for a, _ in kinds))} (MLP models, one torch thread; the settings in each row: "
        "BenchMARL's YAML defaults, or those with a learning rate of 5e-4 and 100 worlds per batch), each for "
        "a wall-clock budget (its minutes, and CPU minutes, are in the table) two at a time on this 2-core "
        f"machine (load average {load:.1f} when the table was written), then one greedy episode on each of "
        f"{', '.join(map(str, layouts))} held-out layouts (seed 2026), scored against each layout's oracle: the "
        "layouts and the scoring of `benchmarks/results/random_kcov.md`, whose dqtcp rows and baselines are "
        "copied below. Written by `python -m benchmarks.benchmarl_kcov` (in the `benchmarl` venv; "
        "`--report` rebuilds the table from `benchmarl_kcov.jsonl`).\n\n"
        + "\n".join(lines)
        + "\n\n## Per run\n\n```json\n"
        + json.dumps(rows + fixed, indent=1)
        + "\n```\n"
    )
    (RESULTS / "benchmarl_kcov.md").write_text(text)
    if fixed:
        (RESULTS / "benchmarl_kcov_fixed.md").write_text(_fixed_section(fixed) + "\n")
    print(text)


if __name__ == "__main__":
    main()

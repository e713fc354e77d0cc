"""Zero-shot team sizes: policies trained on one (n, k, m, grid), played on others.

The team network (``agent.network = "team"``) and the assign learner's cover-set network have no
weight tied to n, m or the grid, so the weights a run learned on paper-kcov can drive 2 UAVs or 12,
over 3 targets or 15, on 16 x 16 or 32 x 32. Each combination is played on held-out layouts against
the greedy placement baseline (k-coverage objective), scan-in-place and random play, scored as
end-of-episode k-coverage over the oracle's maximum. Runs whose folder names differ only in a trailing
``-SEED`` are seeds of one recipe: its row is the mean over them ± the half-width of the 95% interval.
Writes ``benchmarks/results/team_sizes.md``.

    python -m benchmarks.team_sizes runs/random-kcov/random-kcov-assign-0 runs/random-kcov/random-kcov-teacher-1
    python -m benchmarks.team_sizes runs/ts/random-kcov-assign-{0,1,2,3,4} runs/ts/random-tasks-assign-{0,1,2,3,4}
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, interval, sized

REPORT = RESULTS / "team_sizes.md"
COMBINATIONS = [  # n, k, m, width = height, max_steps
    (4, 2, 5, 20, 30),
    (2, 1, 3, 16, 30),
    (3, 2, 4, 20, 30),
    (6, 2, 8, 24, 40),
    (8, 3, 10, 24, 40),
    (12, 3, 15, 32, 50),
]


def zero_shot(run: Path, scenario: Any, plan_search: bool | None = None, plan_samples: int | None = None) -> Any:
    """The greedy policy of ``run``'s learned weights on another scenario, unchanged (refused, with the
    reason, for a network tied to its team or grid); ``plan_search`` and ``plan_samples`` override the
    run's own."""
    from dqtcp.learn.train import load_learner

    return load_learner(run, scenario=scenario, plan_search=plan_search, plan_samples=plan_samples)[1].policy()


def recipe_of(run: Path) -> str:
    """The recipe a run folder is a seed of: its name without a trailing ``-SEED``."""
    return re.sub(r"-\d+$", "", run.name)


def seed_of(run: Path) -> int:
    """The seed a run folder's name ends in (``NAME-SEED``)."""
    found = re.search(r"-(\d+)$", run.name)
    if found is None:
        raise SystemExit(f"run folder {str(run)!r} does not end in -SEED (e.g. runs/swarm-kcov-1)")
    return int(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders of the assign learner or the team network")
    parser.add_argument("--layouts", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    import torch

    from dqtcp import config
    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy

    torch.set_num_threads(1)
    trained = config.load(args.runs[0] / "config.toml").scenario
    recipes: dict[str, list[Path]] = {}
    for run in args.runs:
        recipes.setdefault(recipe_of(run), []).append(run)
    rows = []
    for n, k, m, size, steps in COMBINATIONS:
        sc = sized(trained, n, k, m, size, steps)
        layouts = heldout.heldout_layouts(sc, args.layouts, args.seed)
        policies: dict[str, list[Any]] = {name: [zero_shot(run, sc) for run in runs] for name, runs in recipes.items()}
        policies.update(
            {
                "greedy placement": [PlacementPolicy(sc, "k_coverage")],
                "scan in place": [ScanInPlacePolicy()],
                "random": [RandomPolicy(0)],
            }
        )
        for name, seeds in policies.items():
            clock = time.perf_counter()
            ratios, full, returns = [], [], []
            for policy in seeds:
                episodes = heldout.run(sc, policy, layouts, seed=args.seed)
                ratio = episodes.k_coverage_ratio
                assert ratio is not None
                ratios.append(float(ratio.mean()))
                full.append(float((ratio >= 1 - 1e-9).mean()))
                returns.append(float(episodes.metrics["return"].mean()))
            label = f"{name} (zero-shot)" if name in recipes else name
            rows.append(
                (
                    f"n={n} k={k} m={m} {size}x{size} T={steps}",
                    label,
                    str(len(seeds)) if name in recipes else "-",
                    interval(ratios),
                    interval(full),
                    interval(returns, 0),
                    f"{(time.perf_counter() - clock) / len(seeds):.0f}",
                )
            )
            print(*rows[-1], flush=True)

    def described(name: str, runs: list[Path]) -> str:
        cfg = config.load(runs[0] / "config.toml")
        over = ", over a distribution of tasks around it" if cfg.tasks.active else ""
        return f"`{name}` ({cfg.train.learner}{over}, {len(runs)} seed{'s' * (len(runs) > 1)})"

    names = ", ".join(described(name, runs) for name, runs in recipes.items())
    header = (
        "# Zero-shot team sizes\n\n"
        f"The weights of {names}, trained with a base scenario of {trained.n_uavs} UAVs, k = {trained.k}, {trained.n_targets} targets, "
        f"{trained.width} x {trained.height}, played unchanged on {args.layouts} held-out layouts of each "
        f"combination (seed {args.seed}). A recipe's row is the mean over its seeds ± the half-width of the 95% "
        "Student-t interval; seconds are per seed and include the oracle's maximum of each layout the first time "
        "it is needed. Written by `python -m benchmarks.team_sizes RUN...`."
    )
    table = (
        "| combination | policy | seeds | k-coverage / oracle | layouts at the maximum | return | seconds |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    table += "\n".join("| " + " | ".join(r) + " |" for r in rows)
    REPORT.write_text(f"{header}\n\n{table}\n")
    print(f"wrote {REPORT}")


if __name__ == "__main__":
    main()

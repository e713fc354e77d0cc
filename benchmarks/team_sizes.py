"""Zero-shot team sizes: policies trained on one (n, k, m, grid), played on others.

The team network (``agent.network = "team"``) and the assign learner's cover-set network have no
weight tied to n, m or the grid, so the weights a run learned on paper-kcov can drive 2 UAVs or 12,
over 3 targets or 15, on 16 x 16 or 32 x 32. Each combination is played on held-out layouts against
the greedy placement baseline (k-coverage objective), scan-in-place and random play, scored as
end-of-episode k-coverage over the oracle's maximum. Runs whose folder names differ only in a trailing
``-SEED`` are seeds of one recipe: its row is the mean over them ± the half-width of the 95% interval.
Writes ``benchmarks/results/team_sizes.md`` and keeps the per-seed scores in ``team_sizes.json``.

    python -m benchmarks.team_sizes runs/random-kcov/random-kcov-assign-0 runs/random-kcov/random-kcov-teacher-1
    python -m benchmarks.team_sizes runs/ts/random-kcov-assign-{0,1,2,3,4} runs/ts/random-tasks-assign-{0,1,2,3,4}
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, interval, iqm_text, sized, update_saved

REPORT = RESULTS / "team_sizes.md"
SAVED = RESULTS / "team_sizes.json"
"""Every row's per-seed scores, from which ``--report-only`` rewrites the page."""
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
    parser.add_argument("runs", type=Path, nargs="*", help="run folders of the assign learner or the team network")
    parser.add_argument("--layouts", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--report-only", action="store_true", help="rewrite the page from team_sizes.json")
    args = parser.parse_args()
    if args.report_only:
        if not SAVED.is_file():
            parser.error(f"--report-only: no {SAVED.name} yet (a run of this benchmark writes it)")
        report(json.loads(SAVED.read_text()))
        return
    if not args.runs:
        parser.error("give the run folders to play (or --report-only)")
    measured = measure(args.runs, args.layouts, args.seed)
    report(update_saved(SAVED, lambda _: measured, None))  # replaces the file, never writes through a link


def measure(runs: list[Path], layouts_count: int, seed: int) -> dict[str, Any]:
    """Every recipe's seeds and the baselines on every combination: per-seed scores, kept for the page."""
    import torch

    from dqtcp import config
    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy

    torch.set_num_threads(1)
    trained = config.load(runs[0] / "config.toml").scenario
    recipes: dict[str, list[Path]] = {}
    for run in runs:
        recipes.setdefault(recipe_of(run), []).append(run)
    rows = []
    for n, k, m, size, steps in COMBINATIONS:
        sc = sized(trained, n, k, m, size, steps)
        layouts = heldout.heldout_layouts(sc, layouts_count, seed)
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
            row: dict[str, Any] = {"combination": [n, k, m, size, steps], "policy": name, "learned": name in recipes}
            row.update(ratios=[], full=[], returns=[])
            for policy in seeds:
                episodes = heldout.run(sc, policy, layouts, seed=seed)
                ratio = episodes.k_coverage_ratio
                assert ratio is not None
                row["ratios"].append(float(ratio.mean()))
                row["full"].append(float((ratio >= 1 - 1e-9).mean()))
                row["returns"].append(float(episodes.metrics["return"].mean()))
            row["seconds"] = (time.perf_counter() - clock) / len(seeds)
            rows.append(row)
            print(row["combination"], name, f"{sum(row['ratios']) / len(seeds):.3f}", flush=True)

    def described(name: str, runs: list[Path]) -> str:
        cfg = config.load(runs[0] / "config.toml")
        over = ", over a distribution of tasks around it" if cfg.tasks.active else ""
        return f"`{name}` ({cfg.train.learner}{over}, {len(runs)} seed{'s' * (len(runs) > 1)})"

    base = f"{trained.n_uavs} UAVs, k = {trained.k}, {trained.n_targets} targets, {trained.width} x {trained.height}"
    return {
        "recipes": ", ".join(described(name, runs) for name, runs in recipes.items()),
        "base": base,
        "layouts": layouts_count,
        "seed": seed,
        "rows": rows,
    }


def report(saved: dict[str, Any]) -> None:
    """The page from the saved per-seed scores: a row per combination and policy, and each recipe's IQM
    over every (seed, combination), stratified by combination."""
    header = (
        "# Zero-shot team sizes\n\n"
        f"The weights of {saved['recipes']}, trained with a base scenario of {saved['base']}, played unchanged "
        f"on {saved['layouts']} held-out layouts of each combination (seed {saved['seed']}). A recipe's row is "
        "the mean over its seeds ± the half-width of the 95% Student-t interval, beside the interquartile mean "
        "over its seeds with its 95% stratified bootstrap interval; seconds are per seed and include the "
        "oracle's maximum of each layout the first time it is needed. Written by "
        "`python -m benchmarks.team_sizes RUN...` (`--report-only` rewrites it from `team_sizes.json`)."
    )
    lines = [
        "| combination | policy | seeds | k-coverage / oracle | its IQM over seeds | layouts at the maximum | return "
        "| seconds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    strata: dict[str, list[list[float]]] = {}
    for row in saved["rows"]:
        n, k, m, size, steps = row["combination"]
        seeds = len(row["ratios"])
        if row["learned"]:
            strata.setdefault(row["policy"], []).append(row["ratios"])
        cells = [
            f"n={n} k={k} m={m} {size}x{size} T={steps}",
            f"{row['policy']} (zero-shot)" if row["learned"] else row["policy"],
            str(seeds) if row["learned"] else "-",
            interval(row["ratios"]),
            iqm_text([row["ratios"]]) if seeds > 2 else "-",
            interval(row["full"]),
            interval(row["returns"], 0),
            f"{row['seconds']:.0f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    over = "; ".join(f"{name} {iqm_text(rungs)}" for name, rungs in strata.items() if min(len(r) for r in rungs) > 2)
    summary = (
        f"Over every combination, the IQM of k-coverage / oracle over every (seed, combination), runs "
        f"resampled within each combination: {over}."
        if over
        else ""
    )
    REPORT.write_text("\n\n".join(part for part in (header, summary, "\n".join(lines)) if part) + "\n")
    print(f"wrote {REPORT}")


if __name__ == "__main__":
    main()

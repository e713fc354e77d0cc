"""Swarms: the ladder of team sizes from 4 to 64 UAVs, learned policies against the greedy placement baseline.

Each rung is played on held-out layouts (the same for every policy) by the learned runs given (their
weights unchanged, zero-shot on every rung they were not trained on, flown by the run's own pilot),
the greedy placement baseline (k-coverage objective) with the step pilot it has always flown with and
with the planned pilot, scan-in-place and random play. Scores: end-of-episode k-coverage over the
oracle's maximum, the return, and the CPU-seconds a policy takes to decide one layout's whole episode
(its integer program included for the greedy baseline; the engine's own steps excluded). Runs whose
folder names differ only in a trailing ``-SEED`` are seeds of one recipe: its row is the mean over them
± the half-width of the 95% interval. Writes ``benchmarks/results/swarm.md`` and ``swarm.png``.

    python -m benchmarks.swarm runs/swarm-kcov-0 runs/swarm-kcov-1 --layouts 200 --largest 50
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, interval, sized
from benchmarks.team_sizes import recipe_of, zero_shot

REPORT = RESULTS / "swarm.md"
FIGURE = RESULTS / "swarm.png"
CURVES = RESULTS / "swarm.json"
"""The figure's points, so that ``--plot-only`` draws it again without playing anything."""
LADDER = [  # n, k, m, width = height, max_steps
    (4, 2, 5, 20, 30),
    (8, 3, 10, 24, 40),
    (12, 3, 15, 32, 50),
    (16, 3, 30, 40, 60),
    (24, 2, 40, 40, 60),
    (32, 3, 60, 48, 80),
    (64, 3, 120, 64, 100),
]


class Timed:
    """A policy whose ``act`` calls are counted in CPU-seconds."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.cpu = 0.0

    def act(self, obs: Any, world: Any = None) -> Any:
        started = time.process_time()
        out = self.policy.act(obs, world)
        self.cpu += time.process_time() - started
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="*", help="run folders of the assign learner (seeds as NAME-SEED)")
    parser.add_argument("--layouts", type=int, default=200, help="held-out layouts per rung below 64 UAVs")
    parser.add_argument("--largest", type=int, default=50, help="held-out layouts at 64 UAVs")
    parser.add_argument("--rungs", type=int, nargs="*", help="team sizes to play (default: the whole ladder)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the held-out layouts")
    parser.add_argument("--plot-only", action="store_true", help=f"draw {FIGURE.name} again from {CURVES.name}")
    args = parser.parse_args()
    if args.plot_only:
        plot(json.loads(CURVES.read_text()))
        return
    import torch

    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy
    from dqtcp.world.scenario import Scenario

    torch.set_num_threads(1)
    recipes: dict[str, list[Path]] = {}
    for run in args.runs:
        recipes.setdefault(recipe_of(run), []).append(run)
    base = Scenario(layout="random", objective="k_coverage")
    rows: list[tuple[str, ...]] = []
    curves: dict[str, list[tuple[int, float, float]]] = {}
    for n, k, m, size, steps in LADDER:
        if args.rungs and n not in args.rungs:
            continue
        sc = sized(base, n, k, m, size, steps)
        count = args.largest if n >= 64 else args.layouts
        layouts = heldout.heldout_layouts(sc, count, args.seed)
        policies: dict[str, list[Any]] = {name: [zero_shot(run, sc) for run in runs] for name, runs in recipes.items()}
        step = PlacementPolicy(sc, "k_coverage")  # solves each layout's placement program once for both
        planned = PlacementPolicy(sc, "k_coverage", pilot="planned", placements=step.placements)
        policies["greedy placement, step pilot"] = [step]
        policies["greedy placement, planned pilot"] = [planned]
        policies["scan in place"] = [ScanInPlacePolicy()]
        policies["random"] = [RandomPolicy(0)]
        for name, seeds in policies.items():
            ratios, returns, seconds = [], [], []
            for policy in seeds:
                timed = Timed(policy)
                episodes = heldout.run(sc, timed, layouts, seed=args.seed)
                ratio = episodes.k_coverage_ratio
                assert ratio is not None
                ratios.append(float(ratio.mean()))
                returns.append(float(episodes.metrics["return"].mean()))
                shared = step.program_seconds if policy is planned else 0.0  # the programs it did not solve
                seconds.append((timed.cpu + shared) / count)
            label = f"{name} (zero-shot)" if name in recipes else name
            rows.append(
                (
                    f"n={n} k={k} m={m} {size}x{size} T={steps}",
                    label,
                    str(len(seeds)) if name in recipes else "-",
                    str(count),
                    interval(ratios),
                    interval(returns, 0),
                    f"{np.mean(seconds):.3f}",
                )
            )
            curves.setdefault(label, []).append(
                (n, float(np.mean(ratios)), float(np.mean(returns)) / (m * steps * sc.reward_k))
            )
            print(*rows[-1], flush=True)
    header = (
        "# Swarms: the ladder from 4 to 64 UAVs\n\n"
        "Held-out layouts of each rung (seed "
        f"{args.seed}; {args.layouts} per rung, {args.largest} at 64 UAVs), the same for every policy. A recipe's "
        "row is the mean over its seeds ± the half-width of the 95% Student-t interval. Decision seconds are "
        "CPU-seconds per layout of the policy's own calls over the whole episode (the greedy baseline's integer "
        "program included, the engine's steps not). Written by `python -m benchmarks.swarm RUN...`."
    )
    table = (
        "| rung | policy | seeds | layouts | k-coverage / oracle | return | decision CPU-s per layout |\n"
        "|---|---|---|---|---|---|---|\n" + "\n".join("| " + " | ".join(r) + " |" for r in rows)
    )
    REPORT.write_text(f"{header}\n\n{table}\n\n![the ladder](swarm.png)\n")
    CURVES.write_text(json.dumps(curves, indent=1) + "\n")
    plot(curves)
    print(f"wrote {REPORT} and {FIGURE}")


def plot(curves: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, points in curves.items():
        ns, ratios, returns = zip(*points)
        left.plot(ns, ratios, marker="o", label=label)
        right.plot(ns, returns, marker="o", label=label)
    left.set(xlabel="UAVs n", ylabel="k-coverage / oracle maximum", title="(a) k-coverage at the episode's end")
    right.set(xlabel="UAVs n", ylabel="return / (m T reward_k)", title="(b) return, as a share of the largest possible")
    for ax in (left, right):
        ax.set_xscale("log", base=2)
        ax.minorticks_off()
        ax.set_xticks([4, 8, 12, 16, 24, 32, 64], ["4", "8", "12", "16", "24", "32", "64"])
        ax.grid(alpha=0.3)
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(FIGURE, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()

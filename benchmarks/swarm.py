"""Swarms: the ladder of team sizes from 4 to 64 UAVs, learned policies against the greedy placement baseline.

Each rung is played on held-out layouts (the same for every policy) by the learned runs given (their
weights unchanged, zero-shot on every rung they were not trained on, flown by the run's own pilot),
the greedy placement baseline (k-coverage objective) with the step pilot it has always flown with and
with the planned pilot, scan-in-place and random play. Scores: end-of-episode k-coverage over the
oracle's maximum, the return, and the CPU-seconds a policy takes to decide one layout's whole episode
(its integer program included for the greedy baseline; the engine's own steps excluded). Runs whose
folder names differ only in a trailing ``-SEED`` are seeds of one recipe: its row is the mean over them
± the half-width of the 95% interval. Writes ``benchmarks/results/swarm.md`` and ``swarm.png``.

    python -m benchmarks.swarm runs/swarm-kcov-1 runs/swarm-kcov-2 --layouts 200 --largest 50

Rungs can be played by separate processes (``--rungs 4 8 --part a.json``, ``--rungs 64 --part b.json``)
and put together with ``--combine a.json b.json``. A recipe that plays with ``agent.plan_search`` also gets
a row without it, and ``--untrained N`` adds the plan search from N untrained networks: what the learning
adds to the search.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, interval, iqm_text, sized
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


def untrained(scenario: Any, seed: int) -> Any:
    """The assign policy of a network no gradient step touched, its plans finished by the plan search and
    flown by the planned pilot: the search's share of a learned row, without the learning."""
    import torch

    from dqtcp.learn.assignment import AssignmentPolicy, CandidateQNetwork

    torch.manual_seed(seed)
    return AssignmentPolicy(CandidateQNetwork(128), scenario, pilot="planned", search=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="*", help="run folders of the assign learner (seeds as NAME-SEED)")
    parser.add_argument("--layouts", type=int, default=200, help="held-out layouts per rung below 64 UAVs")
    parser.add_argument("--largest", type=int, default=50, help="held-out layouts at 64 UAVs")
    parser.add_argument("--rungs", type=int, nargs="*", help="team sizes to play (default: the whole ladder)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the held-out layouts")
    parser.add_argument(
        "--untrained", type=int, default=0, help="also play the plan search from this many untrained networks"
    )
    parser.add_argument(
        "--plan-samples",
        type=int,
        help="play only the recipes, each decoding this many plans per layout (the best flown), as its own rows",
    )
    parser.add_argument(
        "--searched-only",
        action="store_true",
        help="play only the rows the plan search decides (the recipes with agent.plan_search, the untrained networks)",
    )
    parser.add_argument("--part", type=Path, help="write this run's rungs to a JSON file, for --combine, and no table")
    parser.add_argument(
        "--bounds",
        type=Path,
        help="alone: compute each rung's reach bound on the episode return on its held-out layouts and write "
        "them to this file; with --combine: read them from it, for a column of each return's share of the bound",
    )
    parser.add_argument(
        "--combine",
        type=Path,
        nargs="+",
        help="write the table and figure from --part files (a later file's row replaces an earlier one's of the "
        "same rung, policy and layout count)",
    )
    parser.add_argument("--plot-only", action="store_true", help=f"draw {FIGURE.name} again from {CURVES.name}")
    args = parser.parse_args()
    if args.plot_only:
        plot(json.loads(CURVES.read_text()))
        return
    if args.combine:
        parts = [json.loads(path.read_text()) for path in args.combine]
        bounds = json.loads(args.bounds.read_text())["bounds"] if args.bounds else []
        write(combined(parts), parts[0]["seed"], bounds)
        return
    if args.bounds:
        write_bounds(args.bounds, args.rungs, args.layouts, args.largest, args.seed)
        return
    import torch

    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy
    from dqtcp.rundir.runs import load_config
    from dqtcp.world.scenario import Scenario

    torch.set_num_threads(1)
    recipes: dict[str, list[Path]] = {}
    for run in args.runs:
        recipes.setdefault(recipe_of(run), []).append(run)
    base = Scenario(layout="random", objective="k_coverage")
    records: list[dict[str, Any]] = []
    for n, k, m, size, steps in LADDER:
        if args.rungs and n not in args.rungs:
            continue
        sc = sized(base, n, k, m, size, steps)
        count = args.largest if n >= 64 else args.layouts
        layouts = heldout.heldout_layouts(sc, count, args.seed)
        policies: dict[str, list[Any]] = {}
        for name, runs in recipes.items():
            if args.plan_samples:  # only the multi-start rows: the rest are in the main table
                policies[f"{name}, {args.plan_samples} plans"] = [
                    zero_shot(run, sc, plan_samples=args.plan_samples) for run in runs
                ]
                continue
            searched = any(load_config(run).agent.plan_search for run in runs)
            if args.searched_only and not searched:
                continue
            policies[name] = [zero_shot(run, sc) for run in runs]
            if searched and not args.searched_only:  # what the search adds
                policies[f"{name}, plan alone"] = [zero_shot(run, sc, plan_search=False) for run in runs]
        if args.untrained:  # what the learning adds: the same search from an untrained network's plans
            policies["plan search, untrained network"] = [untrained(sc, s) for s in range(1, args.untrained + 1)]
        step = PlacementPolicy(sc, "k_coverage")  # solves each layout's placement program once for both
        planned = PlacementPolicy(sc, "k_coverage", pilot="planned", placements=step.placements)
        if not args.plan_samples and not args.searched_only:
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
            learned = name in recipes or name.split(",")[0] in recipes
            label = f"{name} (zero-shot)" if learned else name
            records.append(
                {
                    "rung": f"n={n} k={k} m={m} {size}x{size} T={steps}",
                    "n": n,
                    "scale": m * steps * sc.reward_k,
                    "policy": label,
                    "layouts": count,
                    "ratios": ratios,
                    "returns": returns,
                    "seconds": seconds,
                }
            )
            print(*_row(records[-1]), flush=True)
    if args.part is not None:
        args.part.write_text(json.dumps({"seed": args.seed, "records": records}, indent=1) + "\n")
        print(f"wrote {args.part}")
        return
    write(records, args.seed)


def write_bounds(path: Path, rungs: list[int] | None, layouts: int, largest: int, seed: int) -> None:
    """Each rung's reach bound (:mod:`dqtcp.judge.episode_bound`) on every held-out layout, and their mean."""
    from dqtcp.judge import heldout
    from dqtcp.judge.episode_bound import episode_bound
    from dqtcp.world.scenario import Scenario

    base = Scenario(layout="random", objective="k_coverage")
    out = []
    for n, k, m, size, steps in LADDER:
        if rungs and n not in rungs:
            continue
        sc = sized(base, n, k, m, size, steps)
        count = largest if n >= 64 else layouts
        started = time.process_time()
        found = [episode_bound(sc, layout) for layout in heldout.heldout_layouts(sc, count, seed)]
        seconds = (time.process_time() - started) / count
        values = [b.value for b in found]
        out.append(
            {
                "n": n,
                "layouts": count,
                "mean": float(np.mean(values)),
                "no_coverage": sc.no_coverage_return,
                "proven": sum(b.proven for b in found),
                "cpu_seconds": seconds,
                "values": values,
            }
        )
        print(
            f"{n} UAVs: mean bound {out[-1]['mean']:.0f} on {count} layouts, {seconds:.2f} CPU-s a layout", flush=True
        )
    path.write_text(json.dumps({"seed": seed, "bounds": out}, indent=1) + "\n")
    print(f"wrote {path}")


def combined(parts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records of several parts, in order, a later record replacing an earlier one of the same rung,
    policy and layout count (where it stood)."""
    records: dict[tuple[int, str, int], dict[str, Any]] = {}
    for part in parts:
        for r in part["records"]:
            records[(r["n"], r["policy"], r["layouts"])] = r
    return list(records.values())


def _row(record: dict[str, Any], bounds: Sequence[dict[str, Any]] = ()) -> tuple[str, ...]:
    seeds = len(record["ratios"])
    return (
        record["rung"],
        record["policy"],
        str(seeds) if seeds > 1 else "-",
        str(record["layouts"]),
        interval(record["ratios"]),
        iqm_text([record["ratios"]]) if seeds > 2 else "-",
        interval(record["returns"], 0),
        _share(record, bounds),
        f"{np.mean(record['seconds']):.3f}",
    )


def _shares(record: dict[str, Any], bounds: Sequence[dict[str, Any]]) -> list[float] | None:
    """The return's share of the reach bound on the same layouts, measured from never sensing anything:
    (mean return - R0) / (mean bound - R0), per seed (None where no bound was computed on them)."""
    for b in bounds:
        if (b["n"], b["layouts"]) == (record["n"], record["layouts"]):
            r0 = b["no_coverage"]
            return [(r - r0) / (b["mean"] - r0) for r in record["returns"]]
    return None


def _share(record: dict[str, Any], bounds: Sequence[dict[str, Any]]) -> str:
    shares = _shares(record, bounds)
    return "-" if shares is None else interval(shares)


def _over_the_ladder(records: list[dict[str, Any]]) -> str:
    """Each recipe of three seeds or more: its k-coverage IQM over every rung it played (its largest count
    of each), stratified by rung, with the stratified bootstrap interval."""
    strata: dict[str, dict[int, tuple[int, list[float]]]] = {}
    for r in records:
        if len(r["ratios"]) > 2:  # two runs give an interval no wider than their span
            mine = strata.setdefault(r["policy"], {})
            if r["layouts"] > mine.get(r["n"], (0, []))[0]:
                mine[r["n"]] = (r["layouts"], r["ratios"])
    parts = [
        f"{policy} {iqm_text([ratios for _, ratios in rungs.values()])} ({len(rungs)} rungs)"
        for policy, rungs in strata.items()
    ]
    return (
        "Over the ladder, the interquartile mean of k-coverage / oracle over every (seed, rung), runs resampled "
        "within each rung (the stratified bootstrap of rliable, 95% percentile interval): " + "; ".join(parts) + "."
    )


def write(records: list[dict[str, Any]], seed: int, bounds: Sequence[dict[str, Any]] = ()) -> None:
    """The table, the figure's points and the figure, from every rung's records (in ladder order)."""
    records = sorted(records, key=lambda r: r["n"])  # stable: each rung keeps its policies' order
    counts: dict[int, list[int]] = {}
    for r in records:
        if r["layouts"] not in counts.setdefault(r["n"], []):
            counts[r["n"]].append(r["layouts"])
    header = (
        "# Swarms: the ladder from 4 to 64 UAVs\n\n"
        f"Held-out layouts of each rung (seed {seed}; "
        + ", ".join(f"{n} UAVs: {' and '.join(map(str, c))}" for n, c in counts.items())
        + "; a second count on a rung is a part played apart, such as multi-start rows with the baselines "
        "beside them), the same for every policy on the same count. A recipe's "
        "row is the mean over its seeds ± the half-width of the 95% Student-t interval, and beside it the "
        "interquartile mean over the seeds with its 95% bootstrap interval (rliable's IQM; three seeds or more). Decision seconds are "
        "CPU-seconds per layout of the policy's own calls over the whole episode (the greedy baseline's integer "
        "program and the plan search included, the engine's steps not). The return's share of the reach bound "
        "(dqtcp.judge.episode_bound: each step's best placement on the cells the team can reach by then, an upper "
        "bound on any plan's return) is (return - R0) / (bound - R0) over the same layouts, R0 the return of never "
        "sensing. Written by `python -m benchmarks.swarm RUN...`."
    )
    table = (
        "| rung | policy | seeds | layouts | k-coverage / oracle | k-coverage IQM | return | return / reach bound | decision CPU-s per layout |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
        + "\n".join("| " + " | ".join(_row(r, bounds)) + " |" for r in records)
    )
    curves: dict[str, list[tuple[int, float, float]]] = {}
    most = {}  # a policy played twice on a rung (on fewer layouts, beside another part) is drawn once
    for r in records:
        most[r["n"], r["policy"]] = max(most.get((r["n"], r["policy"]), 0), r["layouts"])
    against_bound = bool(bounds)  # then panel (b) is each return's share of the reach bound
    for r in records:
        shares = _shares(r, bounds)
        if r["layouts"] == most[r["n"], r["policy"]] and (shares is not None or not against_bound):
            second = float(np.mean(shares)) if shares is not None else float(np.mean(r["returns"])) / r["scale"]
            curves.setdefault(r["policy"], []).append((r["n"], float(np.mean(r["ratios"])), second))
    REPORT.write_text(f"{header}\n\n{_over_the_ladder(records)}\n\n{table}\n\n![the ladder](swarm.png)\n")
    drawn = {"return_axis": RETURN_AXES[against_bound], "curves": curves}
    CURVES.write_text(json.dumps(drawn, indent=1) + "\n")
    plot(drawn)
    print(f"wrote {REPORT} and {FIGURE}")


def _learned(label: str) -> bool:
    """Whether a curve is a learned policy with its plan search: the rows the ladder is about."""
    return label.endswith("(zero-shot)") and "plan alone" not in label


RETURN_AXES = {
    True: "return / reach bound, from never sensing",
    False: "return / (m T reward_k)",
}
"""Panel (b)'s measure: the share of the reach bound where it was computed, else of the largest reward."""


def plot(drawn: dict[str, Any]) -> None:
    """The figure from what :func:`write` kept: the return axis and each policy's points (n, k-coverage
    ratio, return measure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves, return_axis = drawn["curves"], drawn["return_axis"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.8))
    colours = plt.get_cmap("tab10")
    for i, (label, points) in enumerate(curves.items()):
        ns, ratios, returns = zip(*points)
        style: dict[str, Any] = {"marker": "osD^v<>PX*"[i % 10], "color": colours(i % 10)}
        if _learned(label):  # on top, where the baselines reach the same score
            style.update(linewidth=2.4, markersize=8, zorder=3)
        else:
            style.update(linewidth=1.2, markersize=5, linestyle="--", zorder=2)
        left.plot(ns, ratios, label=label, **style)
        right.plot(ns, returns, label=label, **style)
    left.set(xlabel="UAVs n", ylabel="k-coverage / oracle maximum", title="(a) k-coverage at the episode's end")
    title = (
        "(b) return, as a share of the bound"
        if return_axis == RETURN_AXES[True]
        else "(b) return, as a share of the largest possible"
    )
    right.set(xlabel="UAVs n", ylabel=return_axis, title=title)
    for ax in (left, right):
        ax.set_xscale("log", base=2)
        ax.minorticks_off()
        ax.set_xticks([4, 8, 12, 16, 24, 32, 64], ["4", "8", "12", "16", "24", "32", "64"])
        ax.grid(alpha=0.3)
    handles, labels = left.get_legend_handles_labels()
    rows = -(-len(labels) // 4)
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05 * rows + 0.03, 1, 1))
    fig.savefig(FIGURE, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()

"""One k-coverage policy for any layout of paper-kcov (n = 4, k = 2, m = 5), judged on held-out layouts.

Each config trains with a new random layout every episode until its ``train.minutes`` budget (two runs
at a time, one torch thread each), then both its kept weights (keep_best on the run's own validation
layouts) and its last weights play one greedy episode on each of 1000 held-out layouts (seed 2026),
beside the greedy placement baseline with either objective, scan-in-place and random play. The score is
each layout's end-of-episode k-coverage over the oracle's maximum for that layout; "full" is the share
of layouts where it reaches that maximum. Writes ``benchmarks/results/random_kcov.md`` and ``.json``.

    python -m benchmarks.random_kcov                          # the recipe, seeds 0 and 1: about 35 minutes
    python -m benchmarks.random_kcov --configs examples/random-kcov-teacher.toml --seeds 0 1 2 3 4

Runs already in ``random_kcov.json`` for other configs or seeds are kept, so the table grows.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, Stopwatch, interval, iqm_text, run_jobs, update_saved, write_report

EXAMPLES = Path(__file__).parent.parent / "examples"
LAYOUTS, LAYOUT_SEED = 1000, 2026


def score(scenario: Any, policy: Any, layouts: Any) -> dict[str, float]:
    """Mean k-coverage ratio, share of layouts at the oracle's maximum, mean return and mean k-coverage."""
    from dqtcp.judge import heldout

    episodes = heldout.run(scenario, policy, layouts, seed=LAYOUT_SEED)
    ratio = episodes.k_coverage_ratio
    assert ratio is not None
    return {
        "ratio": float(ratio.mean()),
        "full": float((ratio >= 1 - 1e-9).mean()),
        "return": float(episodes.metrics["return"].mean()),
        "mean_k": float(episodes.metrics["mean_k_coverage"].mean()),
    }


def train_one(job: tuple[str, int, str]) -> dict[str, Any]:
    """Train one config with one seed to its time budget; score kept and last weights on held-out layouts."""
    path, seed, out = job
    import torch

    from dqtcp import config
    from dqtcp.experiments.training import train
    from dqtcp.judge import heldout

    torch.set_num_threads(1)
    cfg = config.load(Path(path), overrides=[f"train.seed={seed}"])
    last: dict[str, Any] = {}

    def remember(result: Any) -> bool:
        last["state"] = copy.deepcopy(result.learner.state_dict())
        return False

    clock = Stopwatch()
    result = train(cfg, out=Path(out) / f"{Path(path).stem}-{seed}", progress=False, stop=remember)
    cpu = clock.cpu
    layouts = heldout.heldout_layouts(cfg.scenario, LAYOUTS, LAYOUT_SEED)
    row: dict[str, Any] = {
        "config": Path(path).stem,
        "seed": seed,
        "episodes": result.episodes,
        "minutes": result.wall_time / 60,
        "cpu_minutes": cpu / 60,
        "kept_from": result.final.get("kept_from", result.episodes),
        "kept": score(cfg.scenario, result.learner.policy(), layouts),
    }
    result.learner.load_state_dict(last["state"])
    row["last"] = score(cfg.scenario, result.learner.policy(), layouts)
    row["curve"] = [(e["episode"], e["wall_time"], e["k_coverage_ratio"]) for e in result.evaluations]
    return row


def baselines() -> list[dict[str, Any]]:
    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy, ScanInPlacePolicy
    from dqtcp.world.scenario import preset

    sc = preset("paper-kcov").replace(layout="random")
    layouts = heldout.heldout_layouts(sc, LAYOUTS, LAYOUT_SEED)
    return [
        {"policy": name, **score(sc, policy, layouts)}
        for name, policy in (
            ("greedy placement, k-coverage objective", PlacementPolicy(sc, "k_coverage")),
            ("greedy placement, reward objective (default)", PlacementPolicy(sc, "reward")),
            ("scan in place", ScanInPlacePolicy()),
            ("random", RandomPolicy(0)),
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", type=Path, default=[EXAMPLES / "random-kcov.toml"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/random-kcov"))
    parser.add_argument("--report-only", action="store_true", help="write the table again from random_kcov.json")
    args = parser.parse_args()
    if args.report_only:
        saved_runs = json.loads((RESULTS / "random_kcov.json").read_text())
        report(saved_runs["runs"], saved_runs["baselines"])
        return
    jobs = [(str(path), seed, str(args.out)) for path in args.configs for seed in args.seeds]
    rows = run_jobs(
        train_one, jobs, args.workers, lambda r: f"{r['config']} seed {r['seed']}: {r['kept']['ratio']:.3f}"
    )
    base = baselines()
    fresh = {(r["config"], r["seed"]) for r in rows}

    def merged(saved: dict[str, Any]) -> dict[str, Any]:  # runs of other configs or seeds stay in the table
        runs = rows + [r for r in saved["runs"] if (r["config"], r["seed"]) not in fresh]
        return {"runs": sorted(runs, key=lambda r: (r["config"], r["seed"])), "baselines": base}

    rows = update_saved(RESULTS / "random_kcov.json", merged, {"runs": []}, indent=None)["runs"]
    report(rows, base)


def report(rows: list[dict[str, Any]], base: list[dict[str, Any]]) -> None:
    """Write ``random_kcov.md`` from the runs and the baselines (``random_kcov.json`` holds both)."""
    lines = [
        "| policy | seeds | k-coverage / oracle | k-coverage: IQM over seeds | layouts at the oracle's k-coverage | return "
        "| mean k-coverage | episodes | minutes (CPU) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in sorted({r["config"] for r in rows}):
        mine = [r for r in rows if r["config"] == name]
        for which in ("kept", "last"):
            lines.append(
                f"| {name}, {which} weights | {len(mine)} | {interval([r[which]['ratio'] for r in mine])} "
                f"| {iqm_text([[r[which]['ratio'] for r in mine]]) if len(mine) > 2 else '-'} "
                f"| {interval([r[which]['full'] for r in mine])} | {interval([r[which]['return'] for r in mine], 0)} "
                f"| {interval([r[which]['mean_k'] for r in mine])} | {sum(r['episodes'] for r in mine) / len(mine):,.0f} "
                f"| {sum(r['minutes'] for r in mine) / len(mine):.1f} ({sum(r['cpu_minutes'] for r in mine) / len(mine):.1f}) |"
            )
    for b in base:
        lines.append(
            f"| {b['policy']} | - | {b['ratio']:.3f} | - | {b['full']:.3f} | {b['return']:.0f} | {b['mean_k']:.3f} | - | - |"
        )
    header = (
        "# paper-kcov on random layouts: one policy for any layout\n\n"
        f"Each run trains with a new random layout every episode up to its `train.minutes`, two processes at a "
        f"time on this 2-core machine (one torch thread each), then plays one greedy episode on each of {LAYOUTS} "
        f"held-out layouts (seed {LAYOUT_SEED}) that training never draws. k-coverage / oracle: end-of-episode "
        "k-coverage over the oracle's maximum for the layout; intervals are 95% t-intervals over seeds, and beside "
        "them the interquartile mean over seeds with its 95% bootstrap interval (rliable's IQM; three seeds or more). Kept "
        "weights come from keep_best on the run's own validation layouts. Written by "
        "`python -m benchmarks.random_kcov`."
    )
    write_report(
        RESULTS / "random_kcov.md",
        header,
        "\n".join(lines),
        ("config", "seed", "episodes", "kept from", "kept: ratio / full / return", "last: ratio / full / return"),
        [
            (
                r["config"],
                r["seed"],
                r["episodes"],
                int(r["kept_from"]),
                f"{r['kept']['ratio']:.3f} / {r['kept']['full']:.3f} / {r['kept']['return']:.0f}",
                f"{r['last']['ratio']:.3f} / {r['last']['full']:.3f} / {r['last']['return']:.0f}",
            )
            for r in rows
        ],
    )


if __name__ == "__main__":
    main()

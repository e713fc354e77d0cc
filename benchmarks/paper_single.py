"""Does the DQN UAV find paper-single's optimum, how fast, and what makes it?

For each variant and seed, trains on ``paper-single`` with the given overrides (one torch thread per
run), evaluates the greedy policy every 20 episodes, and records the first evaluation at an optimality
score >= 0.99 (episodes and wall time) and the final score. Writes a Markdown table to
``benchmarks/results/paper_single.md`` and prints it.

    python -m benchmarks.paper_single                  # default agent on seeds 11-20 + ablations on 5 of them
    python -m benchmarks.paper_single --seeds 11 12 13 --variants default --workers 2
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import statistics
from pathlib import Path

from benchmarks.common import RESULTS, Stopwatch, iqm_text, run_jobs, write_report

VARIANTS: dict[str, list[str]] = {
    "default": [],
    "target copies every 200 steps": ["agent.target_update=200"],
    "n_step=3": ["agent.n_step=3"],
    "epsilon ladder (spread 4)": ["agent.epsilon_spread=4"],
    "no Double DQN": ["agent.double=false"],
    "huber loss": ["agent.loss=huber"],
}
REPORT = RESULTS / "paper_single.md"


def one_run(job: tuple[str, int]) -> dict[str, object]:
    from dqtcp import config
    from dqtcp.experiments.training import train

    variant, seed = job
    cfg = config.build(
        preset="paper-single", overrides=[f"train.seed={seed}", "train.eval_every=20", *VARIANTS[variant]]
    )
    result = train(cfg, progress=False)
    first = result.first_reaching("optimality", 0.99)
    return {
        "variant": variant,
        "seed": seed,
        "episodes_to_099": first["episode"] if first else None,
        "seconds_to_099": first["wall_time"] if first else None,
        "final": result.final["optimality"],
        "wall": result.wall_time,
        "episodes": result.episodes,
    }


def table(rows: list[dict[str, object]]) -> str:
    lines = [
        "| variant | seeds at >= 0.99 | median episodes to 0.99 | IQM of episodes to 0.99 | median s to 0.99 "
        "| max s to 0.99 | mean final score | IQM of final scores | s per run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for variant in VARIANTS:
        rs = [r for r in rows if r["variant"] == variant]
        if not rs:
            continue
        reached = [r for r in rs if r["episodes_to_099"] is not None]
        eps = [float(r["episodes_to_099"]) for r in reached]  # type: ignore[arg-type]
        secs = [float(r["seconds_to_099"]) for r in reached]  # type: ignore[arg-type]
        med_e = f"{statistics.median(eps):.0f}" if eps else "never"
        med_s = f"{statistics.median(secs):.1f}" if secs else "never"
        max_s = f"{max(secs):.1f}" if secs else "never"
        finals = [float(r["final"]) for r in rs]  # type: ignore[arg-type]
        wall = statistics.mean(float(r["wall"]) for r in rs)  # type: ignore[arg-type]
        lines.append(
            f"| {variant} | {len(reached)}/{len(rs)} | {med_e} | {_iqm(eps, len(rs), 0)} | {med_s} | {max_s} "
            f"| {statistics.mean(finals):.3f} | {_iqm(finals, len(rs), 3)} | {wall:.1f} |"
        )
    return "\n".join(lines)


def _iqm(values: list[float], runs: int, digits: int) -> str:
    """rliable's IQM over the seeds with its bootstrap interval; '-' under three seeds or where a run
    never got there (it has no episode count to average)."""
    return iqm_text([values], digits) if len(values) == runs and runs >= 3 else "-"


def _seconds(value: object) -> str:
    return "" if value is None else f"{float(value):.1f}"  # type: ignore[arg-type]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(range(11, 21)),
        help="seeds of the default variant (ablations run the first half); default 11-20: the recipe was tuned on 0-9",
    )
    p.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--workers", type=int, default=1, help="runs at once (each on one torch thread)")
    p.add_argument("--out", type=Path, default=REPORT)
    args = p.parse_args()
    half = args.seeds[: max(1, len(args.seeds) // 2)]
    jobs = [(v, s) for v in args.variants for s in (args.seeds if v == "default" else half)]
    clock = Stopwatch()
    rows = run_jobs(
        one_run,
        jobs,
        args.workers,
        lambda r: f"{r['variant']} seed {r['seed']}: 0.99 at {r['episodes_to_099']} episodes, final {r['final']:.3f}",
    )
    rows.sort(key=lambda r: (list(VARIANTS).index(str(r["variant"])), int(r["seed"])))  # type: ignore[call-overload]
    header = (
        f"# paper-single: episodes and seconds until the greedy policy scores >= 0.99\n\n"
        f"Machine: {platform.processor() or platform.machine()}, {mp.cpu_count()} cores; one torch thread per run, "
        f"{args.workers} run(s) at once; 600 training episodes per run (8 environments), greedy evaluation every 20 episodes. "
        f"Total {clock.wall:.0f} s. Seeds {', '.join(map(str, args.seeds))} (the recipe was tuned on 0-9). "
        f"Command: `python -m benchmarks.paper_single --workers {args.workers} --seeds {' '.join(map(str, args.seeds))}`.\n\n"
    )
    per_seed = [
        (r["variant"], r["seed"], r["episodes_to_099"], _seconds(r["seconds_to_099"]), f"{r['final']:.3f}")
        for r in rows
    ]
    write_report(
        args.out,
        header.rstrip(),
        table(rows),
        ("variant", "seed", "episodes to 0.99", "s to 0.99", "final score"),
        per_seed,
    )


if __name__ == "__main__":
    main()

"""Multi-UAV k-coverage on paper-kcov (n = 4, k = 2): every learner and both baselines, side by side.

Each learner trains on ``paper-kcov`` for each seed (one torch thread per run) with the settings in
``LEARNERS``; the greedy policy is evaluated every 100 episodes. The table gives, per learner, the
episodes until the greedy policy first k-covers 80% and 95% of what the oracle can (the largest
k-coverable fraction, 100% here), the final k-coverage at the last step and averaged over the steps,
and the wall time. Writes ``benchmarks/results/paper_kcov.md``.

    python -m benchmarks.paper_kcov --workers 2
    python -m benchmarks.paper_kcov --seeds 11 12 --learners vdn --episodes 1000
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, Stopwatch, interval, run_jobs, write_report

COMMON = [
    "train.teacher=none",
    "train.learning_starts=1000",
    "train.num_envs=16",
    "train.eval_every=100",
    "train.keep_best=true",
    "agent.lr=0.0003",
    "agent.tau=0.005",
    "agent.batch_size=256",
    "credit=difference",
]
# Explicit, since paper-kcov's recipe (a teacher, 300 episodes) is not what this benchmark compares: each
# learner learns on its own, as it was measured before the recipe existed.
LEARNERS: dict[str, list[str]] = {
    "independent": ["train.learner=independent", "train.updates_per_step=4", *COMMON],
    "shared": ["train.learner=shared", "train.updates_per_step=8", *COMMON],
    "vdn": ["train.learner=vdn", "train.updates_per_step=4", *[o for o in COMMON if not o.startswith("credit")]],
}
REPORT = RESULTS / "paper_kcov.md"


def one_run(job: tuple[str, int, int]) -> dict[str, object]:
    from dqtcp import config
    from dqtcp.experiments.training import train

    learner, seed, episodes = job
    overrides = [
        f"train.seed={seed}",
        f"train.episodes={episodes}",
        f"agent.epsilon_decay_episodes={episodes // 2}",
        *LEARNERS[learner],
    ]
    result = train(config.build(preset="paper-kcov", overrides=overrides), progress=False)
    k_max = result.final["k_coverage_max"]

    def first(fraction: float) -> float | None:
        hit = result.first_reaching("k_coverage", fraction * k_max - 1e-9)
        return None if hit is None else hit["episode"]

    last = result.evaluations[-2] if "kept_from" in result.final else result.final
    return {
        "learner": learner,
        "seed": seed,
        "to_80": first(0.8),
        "to_95": first(0.95),
        "final": result.final["k_coverage"] / k_max,
        "last": last["k_coverage"] / k_max,
        "mean_k": result.final["mean_k_coverage"],
        "return": result.final["return"],
        "wall": result.wall_time,
    }


def baselines() -> list[str]:
    from dqtcp.judge.evaluate import run_episodes
    from dqtcp.policies.baselines import PlacementPolicy, RandomPolicy
    from dqtcp.world.scenario import preset

    sc = preset("paper-kcov")
    rows = []
    for name, policy, episodes in (("random", RandomPolicy(0), 1000), ("greedy placement", PlacementPolicy(sc), 1)):
        s = run_episodes(sc, policy, episodes).summary()
        rows.append(
            f"| {name} (baseline) | - | - | - | {s['k_coverage_ratio']:.3f} | - | {s['mean_k_coverage']:.3f} | {s['return']:.0f} | - |"
        )
    return rows


def _median(values: list[float | None]) -> str:
    hits = [v for v in values if v is not None]
    if len(hits) < len(values):
        return (
            f"{len(values) - len(hits)}/{len(values)} never"
            if not hits
            else f"{statistics.median(hits):.0f} ({len(values) - len(hits)} never)"
        )
    return f"{statistics.median(hits):.0f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(5)), help="seeds to run (default 0-4)")
    p.add_argument("--episodes", type=int, default=3000)
    p.add_argument("--learners", nargs="*", default=list(LEARNERS), choices=list(LEARNERS))
    p.add_argument("--workers", type=int, default=1, help="runs at once (each on one torch thread)")
    p.add_argument("--out", type=Path, default=REPORT)
    args = p.parse_args()
    jobs = [(learner, seed, args.episodes) for learner in args.learners for seed in args.seeds]
    clock = Stopwatch()
    rows = run_jobs(
        one_run,
        jobs,
        args.workers,
        lambda r: (
            f"{r['learner']} seed {r['seed']}: {r['final']:.2f} of the oracle (last weights {r['last']:.2f}), {r['wall']:.0f} s"
        ),
    )
    lines = [
        "| learner | seeds | median episodes to 80% | median episodes to 95% | k-coverage / oracle, kept policy | same, last weights | mean k-coverage, kept | return, kept | s per run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for learner in args.learners:
        rs: list[dict[str, Any]] = [r for r in rows if r["learner"] == learner]
        lines.append(
            f"| {learner} | {len(rs)} | {_median([r['to_80'] for r in rs])} | {_median([r['to_95'] for r in rs])} "
            f"| {interval([r['final'] for r in rs])} | {interval([r['last'] for r in rs])} "
            f"| {interval([r['mean_k'] for r in rs])} | {interval([r['return'] for r in rs], 0)} "
            f"| {statistics.mean(r['wall'] for r in rs):.0f} |"
        )
    lines += baselines()
    per_seed = [
        (
            r["learner"],
            r["seed"],
            r["to_80"],
            r["to_95"],
            f"{r['final']:.2f}",
            f"{r['last']:.2f}",
            f"{r['return']:.0f}",
            f"{r['wall']:.0f}",
        )
        for r in sorted(rows, key=lambda r: (str(r["learner"]), str(r["seed"])))
    ]
    header = (
        "# paper-kcov: k-coverage achievement (k = 2, n = 4) against the oracle's maximum\n\n"
        f"{args.episodes} training episodes per run, seeds {', '.join(map(str, args.seeds))}, {args.workers} run(s) at once on {mp.cpu_count()} cores, "
        f"one torch thread each; settings per learner in `benchmarks/paper_kcov.py`. Total {clock.wall:.0f} s. "
        "Episodes to a threshold are medians over seeds; the other columns are means ± the half-width of "
        "their 95% Student-t interval over seeds. "
        f"Command: `python -m benchmarks.paper_kcov --workers {args.workers} --seeds {' '.join(map(str, args.seeds))}`."
    )
    columns = ("learner", "seed", "episodes to 80%", "episodes to 95%", "kept / oracle", "last / oracle", "return", "s")
    write_report(args.out, header, "\n".join(lines), columns, per_seed)


if __name__ == "__main__":
    main()

"""Tune paper-single's recipe for CPU time to 0.99, on tuning seeds only.

Each candidate is a set of overrides on top of the preset's recipe and ``benchmarks.training``'s
"dqtcp default" runner (evaluations every 20 episodes, stop at 0.99). Every candidate runs on the same
seeds (default 0-4: ``benchmarks.training`` reports on 11-15, which no setting here saw), interleaved seed
by seed, and the table ranks them by median CPU-seconds to 0.99 (a run that never got there counts as the
slowest). Writes ``benchmarks/results/paper_single_tuning.md``.

    python scripts/tune_paper_single.py --workers 2
    python scripts/tune_paper_single.py --only default "2 updates" --seeds 0 1
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent))

from benchmarks.common import RESULTS, Stopwatch, run_jobs
from benchmarks.training import OURS, to_quality

REPORT = RESULTS / "paper_single_tuning.md"
CANDIDATES: dict[str, list[str]] = {
    "default": [],
    "2 updates": ["train.updates_per_step=2"],
    "16 envs": ["train.num_envs=16"],
    "16 envs, 8 updates": ["train.num_envs=16", "train.updates_per_step=8"],
    "4 envs, 2 updates": ["train.num_envs=4", "train.updates_per_step=2"],
    "epsilon over 150": ["agent.epsilon_decay_episodes=150"],
    "epsilon over 200": ["agent.epsilon_decay_episodes=200"],
    "lr 2e-3": ["agent.lr=0.002"],
    "lr 5e-4": ["agent.lr=0.0005"],
    "batch 64": ["agent.batch_size=64"],
    "hidden 64": ["agent.hidden=[64, 64]"],
    "starts 500": ["train.learning_starts=500"],
    "target 50": ["agent.target_update=50"],
    "huber": ["agent.loss=huber"],
    "2 updates, epsilon 200": ["train.updates_per_step=2", "agent.epsilon_decay_episodes=200"],
    "2 updates, lr 2e-3": ["train.updates_per_step=2", "agent.lr=0.002"],
    "hidden 64, epsilon 200": ["agent.hidden=[64, 64]", "agent.epsilon_decay_episodes=200"],
    "hidden 64, 2 updates": ["agent.hidden=[64, 64]", "train.updates_per_step=2"],
    "batch 64, epsilon 200": ["agent.batch_size=64", "agent.epsilon_decay_episodes=200"],
    "hidden 64, batch 64, epsilon 200": [
        "agent.hidden=[64, 64]",
        "agent.batch_size=64",
        "agent.epsilon_decay_episodes=200",
    ],
    # The second round: the first round's best, combined.
    "2 updates, lr 2e-3, epsilon 200": [
        "train.updates_per_step=2",
        "agent.lr=0.002",
        "agent.epsilon_decay_episodes=200",
    ],
    "lr 2e-3, epsilon 200": ["agent.lr=0.002", "agent.epsilon_decay_episodes=200"],
    "2 updates, lr 3e-3": ["train.updates_per_step=2", "agent.lr=0.003"],
    "2 updates, lr 2e-3, starts 500": ["train.updates_per_step=2", "agent.lr=0.002", "train.learning_starts=500"],
    "16 envs, lr 2e-3": ["train.num_envs=16", "agent.lr=0.002"],
    "16 envs, epsilon 200": ["train.num_envs=16", "agent.epsilon_decay_episodes=200"],
    "epsilon 200, starts 500": ["agent.epsilon_decay_episodes=200", "train.learning_starts=500"],
    "2 updates, lr 2e-3, epsilon 250": [
        "train.updates_per_step=2",
        "agent.lr=0.002",
        "agent.epsilon_decay_episodes=250",
    ],
}
"""What was tried, each on top of the runner's own settings: a first round of one or two changes, then
combinations of its best (``--only`` picks some; the results page keeps each round)."""


def one(job: tuple[str, int]) -> dict[str, object]:
    name, seed = job
    return {"candidate": name, **to_quality([*OURS["dqtcp default"], *CANDIDATES[name]], seed)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="tuning seeds (default 0-4)")
    p.add_argument("--only", nargs="+", choices=CANDIDATES, default=list(CANDIDATES), metavar="CANDIDATE")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=REPORT)
    args = p.parse_args()
    jobs = [(c, s) for s in args.seeds for c in args.only]
    clock = Stopwatch()
    rows = run_jobs(one, jobs, args.workers, lambda r: f"{r['candidate']} seed {r['seed']}: {r['cpu_99']} CPU-s")

    def median(name: str, key: str) -> float:
        return statistics.median(
            math.inf if r[key] is None else float(r[key])  # type: ignore[arg-type]
            for r in rows
            if r["candidate"] == name
        )

    ranked = sorted(args.only, key=lambda c: median(c, "cpu_99"))
    lines = [
        "# Tuning paper-single's recipe: CPU-seconds to 0.99",
        "",
        f"Tuning seeds {', '.join(map(str, args.seeds))} (the training benchmark reports on 11-15), {args.workers} "
        f"run(s) at once, one torch thread each; {clock.wall:.0f} s in all, load average "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores when it ended. Each candidate adds its settings to "
        f"`benchmarks.training`'s dqtcp default ({' '.join(OURS['dqtcp default'])}). "
        f"Command: `python scripts/tune_paper_single.py --workers {args.workers}`.",
        "",
        "| candidate | settings | median CPU-s to 0.99 | median episodes to 0.99 | reached 0.99 |",
        "|---|---|---|---|---|",
    ]
    for name in ranked:
        hits = sum(r["cpu_99"] is not None for r in rows if r["candidate"] == name)
        total = sum(r["candidate"] == name for r in rows)
        lines.append(
            f"| {name} | {' '.join(CANDIDATES[name]) or '(none)'} | {median(name, 'cpu_99'):.2f} "
            f"| {median(name, 'episodes_99'):.0f} | {hits}/{total} |"
        )
    args.out.write_text("\n".join(lines) + "\n")
    print(args.out.read_text())


if __name__ == "__main__":
    main()

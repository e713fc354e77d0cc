"""Episode oracle scaling: the team's time-expanded program against team size, targets, steps and grid.

Each instance is one random layout (seed 0), solved by ``episode_optimum`` for the episode return and
for the end k-coverage, each within a time limit. Sizes grow one at a time from a small instance
(n = 2, m = 3, T = 10 on 10 x 10, k = 2, R = 4) towards the paper's (n = 4, m = 5, T = 30 on 20 x 20).
Past the limit the answer is the best plan found, with the bound HiGHS proved and the gap. Writes
``benchmarks/results/episode_oracle_scaling.md``.

    python -m benchmarks.episode_oracle_scaling                 # up to half an hour
    python -m benchmarks.episode_oracle_scaling --time-limit 5
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from benchmarks.common import RESULTS, Stopwatch

INSTANCES = (
    (2, 3, 10, 10),
    (3, 3, 10, 10),
    (4, 3, 10, 10),
    (2, 5, 10, 10),
    (2, 8, 10, 10),
    (2, 3, 10, 20),
    (2, 3, 10, 30),
    (2, 3, 15, 10),
    (2, 3, 20, 10),
    (4, 5, 20, 20),
    (4, 5, 20, 30),
)
"""(n, m, grid side, T)."""


def solve(n: int, m: int, side: int, steps: int, objective: str, limit: float) -> dict[str, object]:
    from dqtcp.judge.team_oracle import episode_optimum
    from dqtcp.world.layouts import draw_targets
    from dqtcp.world.scenario import Scenario

    sc = Scenario(width=side, height=side, n_uavs=n, k=2, n_targets=m, max_steps=steps, layout="random")
    targets = draw_targets(sc, np.random.default_rng(0), 1)[0]
    clock = Stopwatch()
    plan = episode_optimum(sc, targets, objective=objective, time_limit=limit)
    return {"wall": clock.wall, "cpu": clock.cpu, "plan": plan}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds per program (default 60)")
    args = p.parse_args()
    solve(2, 3, 10, 10, "reward", args.time_limit)  # the first call pays for importing SciPy's solver
    rows = []
    for n, m, side, steps in INSTANCES:
        for objective in ("reward", "k_coverage"):
            r = solve(n, m, side, steps, objective, args.time_limit)
            plan = r["plan"]
            rows.append(
                f"| {n} | {m} | {side} x {side} | {steps} | {objective} | {r['wall']:.1f} ({r['cpu']:.1f}) | "
                f"{plan.value:g} | {plan.bound:g} | {'optimal' if plan.optimal else f'{plan.gap:.1%}'} |"  # type: ignore[attr-defined]
            )
            print(rows[-1], flush=True)
    load = os.getloadavg()[0]
    text = (
        "# Team episode oracle against team size, targets, steps and grid\n\n"
        f"One random layout (seed 0) per instance, k = 2, R = 4, one core per process, load average {load:.1f} "
        f"at the end. Each program has a time limit of {args.time_limit:g} s; past it the answer is the best "
        "plan found (never worse than the greedy placement baseline's), with the bound HiGHS proved and the "
        "gap. Value: the episode return (reward) or the targets k-covered at the last step (k_coverage, "
        "ties by return). Command: `python -m benchmarks.episode_oracle_scaling`.\n\n"
        "| n | m | grid | T | objective | seconds, wall (CPU) | value | bound | gap |\n"
        "|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n"
    )
    (RESULTS / "episode_oracle_scaling.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

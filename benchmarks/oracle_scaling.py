"""Oracle scaling: the placement program against team and layout size, under a time limit.

Each instance is one random layout (seed 0) of a 40 x 40 grid (paper-kcov's 20 x 20 first), solved by
``best_placement`` with a time limit for the whole call: over every covering cell (the default, whose
ties the greedy baseline follows) and over the useful cells alone (``useful_only``, what the held-out
k-coverage count uses). An answer past the limit is the better of the program's best and the greedy
placement, with its proven bound and gap. Writes ``benchmarks/results/oracle_scaling.md``.

    python -m benchmarks.oracle_scaling                  # about five minutes
    python -m benchmarks.oracle_scaling --time-limit 2
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from benchmarks.common import RESULTS, Stopwatch

INSTANCES = ((4, 5, 20, 2), (4, 20, 40, 2), (8, 50, 40, 2), (16, 100, 40, 2), (16, 100, 40, 3), (32, 200, 40, 2))
INSTANCES += ((32, 200, 40, 3),)
"""(n, m, grid side, k)."""


def solve(n: int, m: int, side: int, k: int, objective: str, useful: bool, limit: float) -> dict[str, object]:
    from dqtcp.judge import oracle
    from dqtcp.world.layouts import draw_targets
    from dqtcp.world.scenario import Scenario

    sc = Scenario(width=side, height=side, n_uavs=n, k=k, n_targets=m, layout="random")
    targets = draw_targets(sc, np.random.default_rng(0), 1)[0]
    clock = Stopwatch()
    found = oracle.best_placement(sc, targets, objective, time_limit=limit, useful_only=useful)
    value = found.k_covered if objective == "k_coverage" else found.step_reward
    bound = value if found.bound is None else found.bound
    return {"wall": clock.wall, "cpu": clock.cpu, "value": value, "bound": bound, "optimal": found.optimal}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--time-limit", type=float, default=9.0, help="seconds per call (default 9)")
    args = p.parse_args()
    solve(4, 5, 20, 2, "k_coverage", False, args.time_limit)  # the first call pays for importing SciPy's solver
    rows = []
    for n, m, side, k in INSTANCES:
        for objective in ("k_coverage", "reward"):
            for useful in (False, True):
                r = solve(n, m, side, k, objective, useful, args.time_limit)
                gap = (float(r["bound"]) - float(r["value"])) / max(abs(float(r["bound"])), 1.0)  # type: ignore[arg-type]
                rows.append(
                    f"| {n} | {m} | {side} x {side} | {k} | {objective} | {'useful' if useful else 'all'} | "
                    f"{r['wall']:.2f} ({r['cpu']:.2f}) | {r['value']:g} | {r['bound']:g} | "
                    f"{'optimal' if r['optimal'] else f'{gap:.1%}'} |"
                )
                print(rows[-1], flush=True)
    load = os.getloadavg()[0]
    text = (
        "# Placement oracle against team and layout size\n\n"
        f"One random layout (seed 0) per instance, one core, load average {load:.1f} at the end. Each call has a "
        f"time limit of {args.time_limit:g} s for the whole call; past it the answer is the better of the "
        "program's best and the greedy placement, with the bound HiGHS proved. Value: targets k-covered "
        "(k_coverage) or the team reward of one step (reward). Cells: the program over every covering cell "
        "(what the greedy baseline flies to) or over the useful cells alone (no cell that n others dominate; "
        "the held-out k-coverage count). Command: `python -m benchmarks.oracle_scaling`.\n\n"
        "| n | m | grid | k | objective | cells | seconds, wall (CPU) | value | bound | gap |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n"
    )
    (RESULTS / "oracle_scaling.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

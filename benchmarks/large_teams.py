"""Large teams: memory and time of a step and every UAV's observation, the full one against the nearest K.

Each case runs in a fresh process (so its peak resident memory is its own): a batch of B worlds with n
UAVs and m targets on a grid with room for them, a few steps under random actions, each followed by the
observation. The table gives the process's peak memory (imports included; the first row is the imports
alone) and the CPU milliseconds of one step + observation. The nearest K of a large team are found ring
by ring around each UAV, so that time grows about as n K. Writes benchmarks/results/large_teams.md.

    python -m benchmarks.large_teams              # about a minute
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from benchmarks.common import RESULTS

CASES = [(64, 0), (64, 8), (256, 0), (256, 8), (256, 32), (1024, 8)]
"""(n, observe_nearest): 0 is the full observation."""


def child(n: int, nearest: int, batch: int, targets: int, steps: int) -> dict[str, float]:
    """One case, in this process: peak memory (MB) and CPU ms per step + observation."""
    import resource
    import time

    import numpy as np

    from dqtcp.world.engine import World
    from dqtcp.world.observation import observe
    from dqtcp.world.scenario import Scenario

    side = 2 * int(np.ceil(np.sqrt(n + targets))) + 8
    sc = Scenario(width=side, height=side, n_uavs=n, n_targets=targets, k=2, layout="random", observe_nearest=nearest)
    world = World(sc, batch=batch, seed=0)
    rng = np.random.default_rng(0)
    size = observe(world).shape[-1]
    start = time.process_time()
    for _ in range(steps):
        world.step(rng.integers(0, 6, size=(batch, n)))
        observe(world)
    cpu = (time.process_time() - start) / steps
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"peak_mb": peak, "cpu_ms": 1000 * cpu, "obs_size": size, "side": side}


def imports_only() -> dict[str, float]:
    import resource

    import dqtcp.world.observation  # noqa: F401

    return {"peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run(args: list[str]) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.large_teams", "--child", *args],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--targets", type=int, default=5)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--child", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        result = imports_only() if not args.child else child(*map(int, args.child))
        print(json.dumps(result))
        return
    load = os.getloadavg()[0]
    base = run([])
    rows = [f"| imports only | | | {base['peak_mb']:.0f} | |"]
    for n, nearest in CASES:
        r = run([str(n), str(nearest), str(args.batch), str(args.targets), str(args.steps)])
        what = "full" if nearest == 0 else f"nearest {nearest}"
        rows.append(
            f"| n = {n}, {what} | {int(r['obs_size'])} | {int(r['side'])}² | {r['peak_mb']:.0f} | {r['cpu_ms']:.0f} |"
        )
        print(rows[-1], flush=True)
    text = "\n".join(
        [
            "# Large teams: the full observation against the nearest K",
            "",
            f"B = {args.batch} environments, m = {args.targets} targets, k = 2, random layouts, {args.steps} steps "
            "of random actions, each followed by every UAV's observation; one process per row, one thread. "
            "Peak memory is the process's peak resident set (imports included) and does not depend on load; "
            f"CPU times do (load average {load:.1f} on 2 cores when it started). "
            "Command: `python -m benchmarks.large_teams`.",
            "",
            "| case | observation size | grid | peak memory (MB) | CPU ms per step + observation |",
            "|---|---|---|---|---|",
            *rows,
        ]
    )
    (RESULTS / "large_teams.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()

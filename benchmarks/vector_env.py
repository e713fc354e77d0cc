"""Steps per second of the batched Gymnasium vector env against Gymnasium's SyncVectorEnv of single
envs, interleaved in one process, with CPU seconds beside wall seconds. Writes ``results/vector_env.md``.

    python -m benchmarks.vector_env
"""

from __future__ import annotations

import argparse
import os

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from benchmarks.common import RESULTS, Stopwatch

ENV = "dqtcp/TargetCoverage-v0"


def rate(envs: gym.vector.VectorEnv, steps: int, rng: np.random.Generator) -> tuple[float, float]:
    """Environment steps per wall second and per CPU second over ``steps`` batched steps."""
    envs.reset(seed=0)
    actions = rng.integers(0, 6, size=(steps, envs.num_envs))
    clock = Stopwatch()
    for a in actions:
        envs.step(a)
    return steps * envs.num_envs / clock.wall, steps * envs.num_envs / clock.cpu


def main() -> None:
    import dqtcp  # noqa: F401  (registers the environment)

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", type=int, default=[16, 256, 4096])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for n in args.sizes:
        batched = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point")
        looped = SyncVectorEnv([lambda: gym.make(ENV) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
        steps = max(20, 200_000 // n // 10)
        results: dict[str, list[tuple[float, float]]] = {"batched": [], "sync": []}
        for _ in range(args.repeats):  # interleaved, so a load on the machine hits both alike
            results["batched"].append(rate(batched, steps, rng))
            results["sync"].append(rate(looped, max(4, steps // 20), rng))
        best = {k: max(v) for k, v in results.items()}
        rows.append((n, best["batched"], best["sync"]))
        print(n, best, flush=True)
    load = os.getloadavg()[0]
    lines = [
        "| envs | make_vec (vector_entry_point) steps/s | per CPU-s | SyncVectorEnv steps/s | per CPU-s | speed-up |",
        "|---|---|---|---|---|---|",
    ]
    for n, (bw, bc), (sw, sc) in rows:
        lines.append(f"| {n:,} | {bw:,.0f} | {bc:,.0f} | {sw:,.0f} | {sc:,.0f} | {bw / sw:.0f}x |")
    text = (
        "# Gymnasium vector env: batched engine against SyncVectorEnv\n\n"
        "paper-single, random actions, SAME_STEP autoreset for both, best of "
        f"{args.repeats} interleaved repeats, one process (load average {load:.1f} on 2 cores). "
        "Written by `python -m benchmarks.vector_env`.\n\n" + "\n".join(lines) + "\n"
    )
    (RESULTS / "vector_env.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

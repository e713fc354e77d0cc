"""Steps per second of the batched Gymnasium vector env against Gymnasium's SyncVectorEnv of single
envs, interleaved in one process, with CPU seconds beside wall seconds. Writes ``results/vector_env.md``.

    python -m benchmarks.vector_env
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from benchmarks.common import RESULTS, Rate, Stopwatch, best_rates, rates_table

ENV = "dqtcp/TargetCoverage-v1"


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

    def timers(n: int) -> tuple[Callable[[], Rate], Callable[[], Rate]]:
        batched = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point")
        looped = SyncVectorEnv([lambda: gym.make(ENV) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
        steps = max(20, 200_000 // n // 10)
        return lambda: rate(batched, steps, rng), lambda: rate(looped, max(4, steps // 20), rng)

    rows = best_rates(args.sizes, args.repeats, timers)
    load = os.getloadavg()[0]
    table = rates_table("envs", "make_vec (vector_entry_point)", "SyncVectorEnv", rows)
    text = (
        "# Gymnasium vector env: batched engine against SyncVectorEnv\n\n"
        "paper-single, random actions, SAME_STEP autoreset for both, best of "
        f"{args.repeats} interleaved repeats, one process (load average {load:.1f} on 2 cores). "
        "Written by `python -m benchmarks.vector_env`.\n\n" + table + "\n"
    )
    (RESULTS / "vector_env.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""Team steps per second of the batched TorchRL env against TorchRL's PettingZoo wrapper of one env,
random actions on paper-kcov, interleaved in one process, with CPU seconds beside wall seconds. Writes
``results/torchrl_env.md``. Needs the ``torchrl`` extra.

    python -m benchmarks.torchrl_env
"""

from __future__ import annotations

import argparse
import os
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

from benchmarks.common import RESULTS, Rate, Stopwatch, best_rates, rates_table

if TYPE_CHECKING:
    from torchrl.envs import EnvBase


def rate(env: EnvBase, steps: int) -> tuple[float, float]:
    """Team steps (one per world) per wall second and per CPU second over a rollout of ``steps``."""
    env.reset()
    clock = Stopwatch()
    env.rollout(steps, break_when_any_done=False)
    worlds = env.batch_size.numel()
    return steps * worlds / clock.wall, steps * worlds / clock.cpu


def main() -> None:
    import torch
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import dqtcp
    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", type=int, default=[16, 256, 4096])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")  # TorchRL's note that it was tested with another PettingZoo
    single = PettingZooWrapper(dqtcp.parallel_env("paper-kcov", metrics_info=False), use_mask=False, seed=0)

    def timers(n: int) -> tuple[Callable[[], Rate], Callable[[], Rate]]:
        batched = TargetCoverageTorchEnv("paper-kcov", num_envs=n, seed=0)
        return lambda: rate(batched, max(60, 200_000 // n // 10)), lambda: rate(single, 300)

    rows = best_rates(args.sizes, args.repeats, timers)
    load = os.getloadavg()[0]
    table = rates_table("worlds", "TargetCoverageTorchEnv team", "PettingZooWrapper (one world) team", rows)
    text = (
        "# TorchRL: the batched env against the PettingZoo wrapper\n\n"
        "paper-kcov (4 UAVs), random actions through `env.rollout(..., break_when_any_done=False)` (finished "
        f"worlds reset as they end), best of {args.repeats} interleaved repeats, one process, one torch thread "
        f"(load average {load:.1f} on 2 cores). Written by `python -m benchmarks.torchrl_env`.\n\n" + table + "\n"
    )
    (RESULTS / "torchrl_env.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

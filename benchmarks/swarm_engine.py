"""Swarms on the batched engine: the swarm ladder's speed and memory, and where a training run's time goes.

Two tables, for every rung of the swarm ladder (``benchmarks.swarm.LADDER``, 4 to 64 UAVs):

- **Engine.** A batch of B = 1, 64 and 1024 worlds of the rung (random layouts), stepped under random
  actions, each step followed by every UAV's observation: UAV-steps per CPU-second, the share of the
  step in it, the observation's size, and the process's peak memory, for the full observation (every
  other UAV and target, n + m entries a UAV) and for the nearest 8 of each (``observe_nearest``, 16 a
  UAV). Each case runs in a fresh process, so the peak resident set is its own.
- **Training.** ``examples/swarm-kcov.toml``'s learner trained on the rung itself (no task
  distribution, no evaluations, a fixed number of episodes): decisions and UAV-steps per CPU-second,
  and each part's share of the CPU time, timed by wrapping the parts (exclusive times, so a part
  that calls another does not count it twice): the assign network's decisions, the planned pilot,
  the engine's step, the learner's updates, and the rest of the loop.

One torch thread, one process at a time. Writes ``benchmarks/results/swarm_engine.md``.

    python -m benchmarks.swarm_engine                       # about 15 minutes
    python -m benchmarks.swarm_engine --rungs 4 16 --batches 1 64 --episodes 128
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS
from benchmarks.swarm import LADDER

REPORT = RESULTS / "swarm_engine.md"
RECIPE = Path(__file__).parent.parent / "examples" / "swarm-kcov.toml"
NEAREST = 8
"""The nearest others and targets a UAV sees in the engine table's second observation."""
PARTS = ("decisions", "pilot", "engine step", "updates")
"""The training run's parts, timed exclusively; the rest of the loop is what they leave."""


def rung(n: int) -> tuple[int, int, int, int, int]:
    found = [r for r in LADDER if r[0] == n]
    if not found:
        raise SystemExit(f"no rung of {n} UAVs; the ladder has {', '.join(str(r[0]) for r in LADDER)}")
    return found[0]


def engine_case(n: int, batch: int, nearest: int, seconds: float) -> dict[str, float]:
    """In this process: UAV-steps per CPU-s of step + observation, the step's share, size and peak memory."""
    import resource

    import numpy as np

    from dqtcp.world.engine import World
    from dqtcp.world.observation import observe
    from dqtcp.world.scenario import Scenario

    _, k, m, side, steps = rung(n)
    sc = Scenario(
        width=side, height=side, n_uavs=n, k=k, n_targets=m, max_steps=steps, layout="random", observe_nearest=nearest
    )
    world = World(sc, batch=batch, seed=0)
    rng = np.random.default_rng(0)
    size = observe(world).shape[-1]
    stepping = observing = 0.0
    count = 0
    while count < 3 or stepping + observing < seconds:
        actions = rng.integers(0, 6, size=(batch, n))
        start = time.process_time()
        result = world.step(actions)
        if result.done.any():
            world.reset(result.done)
        middle = time.process_time()
        observe(world)
        stepping, observing = stepping + middle - start, observing + time.process_time() - middle
        count += 1
    return {
        "rate": count * batch * n / (stepping + observing),
        "step_share": stepping / (stepping + observing),
        "obs_size": size,
        "obs_mb": batch * n * size * 4 / 2**20,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


class Parts:
    """Exclusive CPU seconds of wrapped methods: time in a wrapped call that another wrapped call spent
    counts for the inner one only."""

    def __init__(self, clock: Callable[[], float] = time.process_time) -> None:
        self.clock = clock
        self.seconds: dict[str, float] = {}
        self._stack: list[float] = []

    def wrap(self, owner: Any, name: str, part: str) -> None:
        inner: Callable[..., Any] = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            with self._timing(part):
                return inner(*args, **kwargs)

        setattr(owner, name, timed)

    @contextmanager
    def _timing(self, part: str) -> Iterator[None]:
        start = self.clock()
        self._stack.append(0.0)
        try:
            yield
        finally:
            spent = self.clock() - start
            nested = self._stack.pop()
            self.seconds[part] = self.seconds.get(part, 0.0) + spent - nested
            if self._stack:
                self._stack[-1] += spent


def training_case(n: int, episodes: int) -> dict[str, float]:
    """In this process: the swarm recipe trained on one rung; decisions and UAV-steps per CPU-s, part shares."""
    import resource

    import torch

    from dqtcp import config
    from dqtcp.learn import assignment, train
    from dqtcp.policies import pilot
    from dqtcp.world import engine

    torch.set_num_threads(1)
    _, k, m, side, steps = rung(n)
    data = config.read_toml(RECIPE)
    data.pop("tasks")
    data["scenario"].update(n_uavs=n, k=k, n_targets=m, width=side, height=side, max_steps=steps)
    data["train"].update(
        minutes=0, episodes=episodes, eval_every=0, eval_episodes=1, checkpoint_every=0, learning_starts=256
    )
    cfg = config.build(data)
    parts = Parts()
    parts.wrap(assignment.AssignmentLearner, "act", "decisions")
    parts.wrap(pilot.PlannedPilot, "fly", "pilot")
    parts.wrap(engine.World, "step", "engine step")
    parts.wrap(assignment.AssignmentLearner, "update", "updates")
    start = time.process_time()
    result = train.train(cfg, progress=False)
    cpu = time.process_time() - start
    return {
        "episodes": result.episodes,
        "cpu": cpu,
        "decisions": result.episodes * n / cpu,
        "uav_steps": result.episodes * n * steps / cpu,
        **{f"share {p}": parts.seconds.get(p, 0.0) / cpu for p in PARTS},
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def child(args: list[str]) -> dict[str, Any]:
    return {"engine": engine_case, "training": training_case}[args[0]](*map(_number, args[1:]))  # type: ignore[operator]


def _number(text: str) -> int | float:
    return float(text) if "." in text else int(text)


def run(*args: object) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.swarm_engine", "--child", *map(str, args)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rungs", type=int, nargs="+", default=[r[0] for r in LADDER], help="team sizes")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    parser.add_argument("--seconds", type=float, default=1.0, help="CPU seconds per engine case")
    parser.add_argument("--episodes", type=int, default=256, help="episodes per training case")
    parser.add_argument("--out", type=Path, default=REPORT)
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return
    load = os.getloadavg()[0]
    engine_rows, training_rows = [], []
    for n in args.rungs:
        _, k, m, side, steps = rung(n)
        for batch in args.batches:
            cells = []
            for nearest in (0, NEAREST):
                r = run("engine", n, batch, nearest, args.seconds)
                cells.append(
                    f"{r['rate']:,.0f} | {r['step_share']:.0%} | {int(r['obs_size'])} | {r['obs_mb']:,.1f} "
                    f"| {r['peak_mb']:,.0f}"
                )
            engine_rows.append(f"| {n}, {k}, {m}, {side}², {steps} | {batch:,} | {' | '.join(cells)} |")
            print(engine_rows[-1], flush=True)
        t = run("training", n, args.episodes)
        rest = 1 - sum(t[f"share {p}"] for p in PARTS)
        shares = " | ".join(f"{t[f'share {p}']:.0%}" for p in PARTS)
        training_rows.append(
            f"| {n}, {k}, {m}, {side}², {steps} | {int(t['episodes'])} | {t['cpu']:.0f} | {t['decisions']:,.0f} "
            f"| {t['uav_steps']:,.0f} | {shares} | {rest:.0%} | {t['peak_mb']:,.0f} |"
        )
        print(training_rows[-1], flush=True)
    command = "python -m benchmarks.swarm_engine" + (
        "" if args.rungs == [r[0] for r in LADDER] else f" --rungs {' '.join(map(str, args.rungs))}"
    )
    text = "\n".join(
        [
            "# Swarms on the batched engine",
            "",
            f"The swarm ladder (n, k, m, grid, steps), random layouts, one torch thread, one process per case; load "
            f"average {load:.2f} on {os.cpu_count()} cores at the start. Peak memory is the case's process "
            f"(imports included). Command: `{command}`.",
            "",
            "## Engine: step + every UAV's observation, random actions",
            "",
            f'About {args.seconds:g} CPU-s per case. "full": every other UAV and target; "nearest {NEAREST}": '
            f"the {NEAREST} nearest of each. Step share: the step's part of the CPU time (the observation has "
            "the rest).",
            "",
            "| rung | B | full: UAV-steps per CPU-s | step share | obs size | obs MB | peak MB "
            f"| nearest {NEAREST}: UAV-steps per CPU-s | step share | obs size | obs MB | peak MB |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            *engine_rows,
            "",
            "## Training: the swarm recipe on the rung",
            "",
            f"`examples/swarm-kcov.toml`'s assign learner and planned pilot, trained on the rung alone for "
            f"{args.episodes} episodes (its 128 environments, learning from 256 stored decisions, no evaluations). "
            "A decision is one UAV's choice of where to watch, made at an episode's start; the shares are "
            "exclusive CPU times of each part.",
            "",
            "| rung | episodes | CPU-s | decisions per CPU-s | UAV-steps per CPU-s | decisions (network) "
            "| pilot | engine step | updates | rest of the loop | peak MB |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
            *training_rows,
        ]
    )
    args.out.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()

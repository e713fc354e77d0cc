"""Engine throughput: UAV-steps per second under random actions, against the loops users would write.

Measures, on one core, the vectorised engine (a step, and a step plus every UAV's observation) at
B = 1, 64, 1024, 8192 and 16384 environments for n = 1 and n = 4 UAVs (for n = 1 also on random
layouts, a new one at every reset), beside one environment at a time through our Gymnasium
environment (n = 1, on the fixed layout and on random layouts, reading its steps from tables and,
interleaved with that, computing them, and beside a plain Gymnasium env written over the reference
world, the bar) or our PettingZoo environment (n = 1 and 4), and beside the pure-Python reference
implementation of the same rules (``benchmarks/reference.py``). Writes
``benchmarks/results/engine.md`` and ``engine.png``.

    python -m benchmarks.engine_throughput            # about half a minute
    python -m benchmarks.engine_throughput --seconds 0.2
"""

from __future__ import annotations

import argparse
import os
import platform
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from benchmarks.common import RESULTS, Stopwatch, read_tables

BATCHES = (1, 64, 1024, 8192, 16384)
ACTIONS_DRAWN = 4096
"""One environment at a time plays actions drawn beforehand, so its rate is the env's, not the generator's."""


class Rate(NamedTuple):
    """UAV-steps per second of wall time and per CPU-second of this process."""

    wall: float
    cpu: float


def rate(step: Callable[[], int], seconds: float) -> Rate:
    """The rate of ``step`` (which returns how many UAV-steps it made), over about ``seconds``."""
    done, clock = 0, Stopwatch()
    while True:
        done += step()
        elapsed = clock.wall
        if elapsed >= seconds:
            return Rate(done / elapsed, done / max(clock.cpu, 1e-9))


def engine_rate(n: int, batch: int, seconds: float, with_obs: bool, **overrides: Any) -> Rate:
    from dqtcp.world.engine import World
    from dqtcp.world.observation import observe
    from dqtcp.world.scenario import preset

    sc = preset("paper-single" if n == 1 else "paper-kcov").replace(**overrides)
    world = World(sc, batch=batch, seed=0)
    rng = np.random.default_rng(0)

    def step() -> int:
        res = world.step(rng.integers(0, 6, size=(batch, n)))
        if with_obs:
            observe(world)
        if res.done.any():
            world.reset(res.done)
        return batch * n

    return rate(step, seconds)


def one_at_a_time(env: Any) -> Callable[[], int]:
    """One step of a Gymnasium env under random actions drawn beforehand, resetting at an episode's end."""
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, size=ACTIONS_DRAWN).tolist()
    i = 0

    def step() -> int:
        nonlocal i
        _, _, term, trunc, _ = env.step(actions[i % ACTIONS_DRAWN])
        i += 1
        if term or trunc:
            env.reset()
        return 1

    return step


def gym_env(tables: bool = True, **overrides: object) -> Callable[[], int]:
    """One step of our Gymnasium env (made as users make it) under random actions. ``tables = True``
    reads its steps from tables wherever they fit, even on random layouts where they may not pay (on
    paper-single they do, so that is what users get); ``False`` computes every step, as a world of one
    did before it read them from tables."""
    import gymnasium as gym

    import dqtcp  # noqa: F401
    from dqtcp.world import table

    entries, pays = table.TABLE_ENTRIES, table.TABLE_PAYS_BELOW
    table.TABLE_ENTRIES, table.TABLE_PAYS_BELOW = (entries, 1 << 62) if tables else (0, pays)
    try:
        env = gym.make("dqtcp/TargetCoverage-v1", **overrides)
    finally:
        table.TABLE_ENTRIES, table.TABLE_PAYS_BELOW = entries, pays
    return one_at_a_time(env)


def plain_env(layout: str = "fixed") -> Callable[[], int]:
    """One step of the plain Gymnasium env on the reference world (``benchmarks.reference.ReferenceEnv``),
    behind the wrappers ``gymnasium.make`` puts around ours, so the two are compared alike."""
    import gymnasium as gym

    from benchmarks.reference import ReferenceEnv
    from dqtcp.world.layouts import fixed_layout
    from dqtcp.world.scenario import preset

    sc = preset("paper-single").replace(layout=layout)
    targets = None if layout == "random" else [(int(x), int(y)) for x, y in fixed_layout(sc)]
    env = gym.wrappers.OrderEnforcing(gym.wrappers.PassiveEnvChecker(ReferenceEnv(sc, targets)))
    return one_at_a_time(env)


PLAIN_ROWS: dict[str, str] = {
    "plain Gymnasium env on the reference world, n = 1": "fixed",
    "plain Gymnasium env on the reference world (random layouts), n = 1": "random",
}
"""The bar for one environment at a time: what one would write without the engine (same observation, info keys)."""

GYM_ROWS: dict[str, dict[str, Any]] = {
    "one environment at a time (Gymnasium), n = 1": {},
    "one environment at a time (Gymnasium, steps computed), n = 1": {"tables": False},
    "one environment at a time (Gymnasium, random layouts), n = 1": {"layout": "random"},
    "one environment at a time (Gymnasium, random layouts, steps computed), n = 1": {
        "layout": "random",
        "tables": False,
    },
}


def gym_rates(seconds: float, rounds: int = 3) -> dict[str, Rate]:
    """The best of ``rounds`` interleaved measurements of each of GYM_ROWS and PLAIN_ROWS (by wall rate)."""
    steps = {name: gym_env(**kwargs) for name, kwargs in GYM_ROWS.items()}
    steps |= {name: plain_env(layout) for name, layout in PLAIN_ROWS.items()}
    best = dict.fromkeys(steps, Rate(0.0, 0.0))
    for _ in range(rounds):
        for name, step in steps.items():
            best[name] = max(best[name], rate(step, seconds))
    return best


def pettingzoo_rate(seconds: float, scenario: str = "paper-kcov") -> Rate:
    import dqtcp

    env = dqtcp.parallel_env(scenario)
    env.reset(seed=0)
    n = env.max_num_agents
    joint = np.random.default_rng(0).integers(0, 6, size=(ACTIONS_DRAWN, n)).tolist()
    actions = [dict(zip(env.possible_agents, row, strict=True)) for row in joint]
    i = 0

    def step() -> int:
        nonlocal i
        env.step(actions[i % ACTIONS_DRAWN])
        i += 1
        if not env.agents:
            env.reset()
        return n

    return rate(step, seconds)


def reference_rate(n: int, seconds: float) -> Rate:
    from benchmarks.reference import ReferenceWorld
    from dqtcp.world.scenario import preset

    sc = preset("paper-single" if n == 1 else "paper-kcov")
    world = ReferenceWorld(sc, list(sc.targets))
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=(ACTIONS_DRAWN, n)).tolist()
    i = 0

    def step() -> int:
        nonlocal i
        _, _, _, done = world.step(actions[i % ACTIONS_DRAWN])
        i += 1
        if done:
            world.reset()
        return n

    return rate(step, seconds)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--plot-only", action="store_true", help="draw engine.png again from engine.md, measuring nothing")
    args = p.parse_args()
    if args.plot_only:
        plot(rows_of(args.out / "engine.md"), args.out / "engine.png")
        return
    load = os.getloadavg()[0]
    measured: dict[str, dict[int, Rate]] = {}
    for n in (1, 4):
        if n == 1:
            measured.update({name: {1: value} for name, value in gym_rates(args.seconds).items()})
            measured["one environment at a time (PettingZoo), n = 1"] = {
                1: pettingzoo_rate(args.seconds, "paper-single")
            }
        else:
            measured[f"one environment at a time (PettingZoo), n = {n}"] = {1: pettingzoo_rate(args.seconds)}
        measured[f"pure-Python reference, n = {n}"] = {1: reference_rate(n, args.seconds)}
        measured[f"engine step, n = {n}"] = {b: engine_rate(n, b, args.seconds, with_obs=False) for b in BATCHES}
        measured[f"engine step + observations, n = {n}"] = {
            b: engine_rate(n, b, args.seconds, with_obs=True) for b in BATCHES
        }
        if n == 1:
            measured[f"engine step + observations, random layouts (resets included), n = {n}"] = {
                b: engine_rate(n, b, args.seconds, with_obs=True, layout="random") for b in BATCHES
            }
        for name, values in measured.items():
            if name.endswith(f"n = {n}"):
                print(name, {b: f"{v.wall:,.0f}" for b, v in values.items()}, flush=True)
    rows = {name: {b: v.wall for b, v in values.items()} for name, values in measured.items()}
    lines = [
        "| implementation | "
        + " | ".join(f"B = {b}" for b in BATCHES)
        + " | B = 1 per CPU-s | x one-at-a-time loop at B = 8192 |",
        "|---|" + "---|" * (len(BATCHES) + 2),
    ]
    for name, values in rows.items():
        n = 1 if name.endswith("n = 1") else 4
        base = next(v[1] for k, v in rows.items() if k.startswith("one environment") and k.endswith(f"n = {n}"))
        cells = [f"{values[b]:,.0f}" if b in values else "" for b in BATCHES]
        cells.append(f"{measured[name][1].cpu:,.0f}")
        ratio = f"{values[8192] / base:,.0f}x" if 8192 in values else ""
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {ratio} |")
    header = (
        "# Engine throughput: UAV-steps per second, random actions\n\n"
        f"One process on one core ({platform.machine()}, numpy {np.__version__}); paper-single for n = 1, "
        f"paper-kcov for n = 4; about {args.seconds:g} s of wall time per cell, UAV-steps per second of wall time "
        "(and, at B = 1, per CPU-second of the process, which tells load from work); "
        f"load average {load:.1f} on {os.cpu_count()} cores at the start. "
        "Command: `python -m benchmarks.engine_throughput`.\n"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    text = header + "\n" + "\n".join(lines) + "\n"
    (args.out / "engine.md").write_text(text)
    print(text)

    plot(rows, args.out / "engine.png")


def rows_of(page: Path) -> dict[str, dict[int, float]]:
    """The measured rates (UAV-steps per wall second) of ``engine.md``, by implementation and B."""
    (_, header, body), *_ = read_tables(page)
    batches = [int(h.split("=")[1]) for h in header if h.startswith("B = ") and h[4:].isdigit()]
    return {row[0]: {b: float(cell.replace(",", "")) for b, cell in zip(batches, row[1:]) if cell} for row in body}


def plot(rows: dict[str, dict[int, float]], path: Path) -> None:
    """One panel per team size: the batched engine as lines against B, the one-at-a-time environments
    and the reference as marked points at B = 1 (spread sideways); each series its own colour and
    marker, the legend under the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), dpi=110, sharey=True)
    markers = "osD^v<>PX*hp"
    for ax, n in zip(axes, (1, 4)):
        mine = {name: values for name, values in rows.items() if name.endswith(f"n = {n}")}
        colours = plt.get_cmap("tab10" if len(mine) <= 10 else "tab20")
        singles = [name for name, values in mine.items() if len(values) == 1]
        for i, (name, values) in enumerate(mine.items()):
            xs = sorted(values)
            ys = [values[x] for x in xs]
            if name in singles:  # B = 1 only: spread sideways a little, so that no point hides another
                xs = [1.18 ** (singles.index(name) - (len(singles) - 1) / 2)]
            ax.plot(
                xs,
                ys,
                linestyle="-" if len(values) > 1 else "none",
                marker=markers[i % len(markers)],
                color=colours(i),
                label=name.removesuffix(f", n = {n}"),
                ms=6,
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("environments stepped together (B)")
        ax.set_title("one UAV (paper-single)" if n == 1 else "four UAVs (paper-kcov)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    axes[0].set_ylabel("UAV-steps per second (one core)")
    fig.suptitle("Engine throughput, random actions")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main()

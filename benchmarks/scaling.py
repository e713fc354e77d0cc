"""Scaling: engine cost per environment-step as n, m and the grid grow, and oracle time as n grows.

The engine is timed at B = 1024 environments (a step alone, and a step with every UAV's observation,
whose size grows with n + m per UAV). The growth order is the slope of log(time) against log(size)
fitted over the larger half of the sizes. Writes ``benchmarks/results/scaling.md`` and ``scaling.png``.

    python -m benchmarks.scaling                 # about a minute
    python -m benchmarks.scaling --seconds 0.05
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, Stopwatch, read_tables

BATCH = 1024
N_VALUES = (1, 2, 4, 8, 16, 32, 64)
M_VALUES = (5, 20, 50, 100, 200, 500)
GRIDS = (20, 50, 100, 200)
ORACLE_N = (1, 2, 4, 8, 16)


def step_cost(seconds: float, with_obs: bool, **scenario: object) -> float:
    """Microseconds per environment-step at B = 1024 for a scenario with random layouts."""
    from dqtcp.world.engine import World
    from dqtcp.world.observation import observe
    from dqtcp.world.scenario import Scenario

    sc = Scenario(layout="random", **scenario)  # type: ignore[arg-type]
    world = World(sc, batch=BATCH, seed=0)
    rng = np.random.default_rng(0)
    steps, clock = 0, Stopwatch()
    while steps == 0 or clock.wall < seconds:  # at least one step, however busy the machine
        res = world.step(rng.integers(0, 6, size=(BATCH, sc.n_uavs)))
        if with_obs:
            observe(world)
        if res.done.any():
            world.reset(res.done)
        steps += 1
    return 1e6 * clock.wall / (steps * BATCH)


def oracle_cost(n: int) -> float:
    """Seconds to solve the exact placement of n UAVs on paper-kcov's targets."""
    from dqtcp.judge import oracle
    from dqtcp.world.scenario import preset

    sc = preset("paper-kcov").replace(n_uavs=n, k=min(2, n))
    clock = Stopwatch()
    oracle.best_placement(sc, objective="k_coverage")
    return clock.wall


def growth(xs: tuple[int, ...], ys: list[float]) -> float:
    """Slope of log(y) against log(x) over the larger half of the points."""
    half = len(xs) // 2
    return float(np.polyfit(np.log(xs[half:]), np.log(ys[half:]), 1)[0])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--plot-only", action="store_true", help="draw scaling.png again from scaling.md, measuring nothing")
    args = p.parse_args()
    if args.plot_only:
        plot(*read(args.out / "scaling.md"), args.out)
        return
    t = args.seconds
    sweeps = {
        "n (UAVs; m = 5, 20 x 20, k = 1)": (N_VALUES, lambda v, o: step_cost(t, o, n_uavs=v, k=1)),
        "m (targets; n = 4, 40 x 40, k = 2)": (
            M_VALUES,
            lambda v, o: step_cost(t, o, n_uavs=4, k=2, n_targets=v, width=40, height=40),
        ),
        "grid side (n = 4, m = 5, k = 2)": (GRIDS, lambda v, o: step_cost(t, o, n_uavs=4, k=2, width=v, height=v)),
    }
    results: dict[str, dict[str, list[float]]] = {}
    for name, (values, fn) in sweeps.items():
        results[name] = {"step": [fn(v, False) for v in values], "step + observations": [fn(v, True) for v in values]}
        print(name, {k: [f"{x:.2f}" for x in v] for k, v in results[name].items()}, flush=True)
    oracle_cost(1)  # the first call pays for importing SciPy's solver
    oracle_times = [oracle_cost(n) for n in ORACLE_N]

    lines = [
        "# Scaling of the engine and the oracle\n",
        f"One core; engine timed at B = {BATCH} environments with random layouts and random actions, about "
        f"{t:g} s per point. Cost is microseconds (µs) per environment-step. Command: `python -m benchmarks.scaling`.\n",
    ]
    for name, (values, _) in sweeps.items():
        lines.append(f"## Cost against {name}\n")
        lines.append("| size | " + " | ".join(str(v) for v in values) + " | growth order |")
        lines.append("|---|" + "---|" * (len(values) + 1))
        for kind, ys in results[name].items():
            lines.append(f"| {kind} (µs) | " + " | ".join(f"{y:.2f}" for y in ys) + f" | {growth(values, ys):.2f} |")
        lines.append("")
    lines.append("## Exact placement oracle (integer program, HiGHS) against n, paper-kcov's targets\n")
    lines.append("| n | " + " | ".join(str(n) for n in ORACLE_N) + " | growth order |")
    lines.append("|---|" + "---|" * (len(ORACLE_N) + 1))
    lines.append(
        "| seconds | " + " | ".join(f"{s:.3f}" for s in oracle_times) + f" | {growth(ORACLE_N, oracle_times):.2f} |"
    )
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scaling.md").write_text(text)
    print(text)

    plot(
        {name: (list(values), results[name]) for name, (values, _) in sweeps.items()},
        list(ORACLE_N),
        oracle_times,
        args.out,
    )


def read(page: Path) -> tuple[dict[str, tuple[list[int], dict[str, list[float]]]], list[int], list[float]]:
    """What ``scaling.md`` holds: each sweep's sizes and costs (µs per environment-step), and the
    placement oracle's seconds against n."""
    sweeps: dict[str, tuple[list[int], dict[str, list[float]]]] = {}
    oracle_n: list[int] = []
    oracle_s: list[float] = []
    for heading, header, body in read_tables(page):
        sizes = [int(h) for h in header[1:-1]]
        if heading.startswith("Cost against "):
            costs = {row[0].rsplit(" (", 1)[0]: [float(c) for c in row[1:-1]] for row in body}
            sweeps[heading.removeprefix("Cost against ")] = (sizes, costs)
        elif heading.startswith("Exact placement oracle"):
            oracle_n, oracle_s = sizes, [float(c) for c in body[0][1:-1]]
    return sweeps, oracle_n, oracle_s


def plot(
    sweeps: dict[str, tuple[list[int], dict[str, list[float]]]],
    oracle_n: list[int],
    oracle_s: list[float],
    out: Path,
) -> None:
    """One panel per sweep (each titled, its sizes as its ticks) and one for the placement oracle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    fig, axes = plt.subplots(1, len(sweeps) + 1, figsize=(4.2 * (len(sweeps) + 1), 3.9), dpi=100)
    for ax, (name, (sizes, costs)) in zip(axes, sweeps.items()):
        for kind, ys in costs.items():
            ax.plot(sizes, ys, "o-", label=kind, ms=4)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(sizes, [str(v) for v in sizes])
        ax.xaxis.set_minor_locator(NullLocator())
        what, setting = name.split(" (", 1)
        ax.set_title(f"cost against {what}\n({setting}", fontsize=10)
        ax.set_xlabel(what.split(" ")[0] if what != "grid side" else "grid side (cells)")
        ax.set_ylabel("µs per environment-step")
        every = [y for ys in costs.values() for y in ys]
        if max(every) < 10 * min(every):  # less than a decade: a linear axis from zero reads better
            ax.set_yscale("linear")
            ax.set_ylim(0, max(every) * 1.3)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="best")
    oracle = axes[-1]
    oracle.plot(oracle_n, oracle_s, "o-", color="#c33", ms=4)
    oracle.set_xscale("log")
    oracle.set_xticks(oracle_n, [str(v) for v in oracle_n])
    oracle.xaxis.set_minor_locator(NullLocator())
    oracle.set_ylim(0, max(oracle_s) * 1.3)
    oracle.set_title("exact placement oracle\n(paper-kcov's targets)", fontsize=10)
    oracle.set_xlabel("n (UAVs placed)")
    oracle.set_ylabel("seconds per program")
    oracle.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "scaling.png")
    plt.close(fig)


if __name__ == "__main__":
    main()

"""Where reading steps from tables stops paying with random layouts: the measurement behind TABLE_PAYS_BELOW.

One environment at a time (our Gymnasium env, random actions, a new random layout at every reset), with
the steps read from tables and, interleaved with that, computed, on square grids of growing size with
paper-single's 30 steps, scanning (a new layout re-steps its W H scan entries) and sensing always (it
re-steps all W H 6). The column that decides is the entries a new layout re-steps per step of an episode.
Writes ``benchmarks/results/table_crossover.md`` and ``table_crossover.png``.

    python -m benchmarks.table_crossover              # about two minutes
    python -m benchmarks.table_crossover --seconds 0.5
    python -m benchmarks.table_crossover --plot-only  # the picture again from the saved table
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, read_tables
from benchmarks.engine_throughput import Rate, gym_env, rate
from dqtcp.world.scenario import preset
from dqtcp.world.table import TABLE_PAYS_BELOW, resteps

GRIDS: dict[str, tuple[int, ...]] = {"scan": (20, 36, 52, 64, 76, 90), "always": (12, 16, 20, 28, 36)}
"""Square grid sides measured for each sensing mode (90 x 90 with 5 targets is the largest table)."""
STEPS = 30
"""Steps per episode, paper-single's."""


def scenario_of(sensing: str, side: int) -> dict[str, object]:
    """paper-single's overrides for one measurement: random layouts on a square grid of ``side``."""
    return {"layout": "random", "sensing": sensing, "width": side, "height": side, "max_steps": STEPS}


def measured(sensing: str, side: int, seconds: float, rounds: int) -> tuple[Rate, Rate]:
    """The best of ``rounds`` interleaved rates of the env reading tables and computing, by wall rate."""
    scenario = scenario_of(sensing, side)
    tabled, computed = gym_env(**scenario), gym_env(tables=False, **scenario)
    best = [Rate(0.0, 0.0), Rate(0.0, 0.0)]
    for _ in range(rounds):
        best = [max(best[0], rate(tabled, seconds)), max(best[1], rate(computed, seconds))]
    return best[0], best[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    p.add_argument("--rounds", type=int, default=3, help="interleaved measurements of each, the best kept")
    p.add_argument("--out", type=Path, default=RESULTS)
    p.add_argument("--plot-only", action="store_true", help="draw the picture again from the saved table")
    args = p.parse_args()
    if args.seconds <= 0 or args.rounds < 1:
        p.error(f"--seconds must be > 0 and --rounds >= 1, got {args.seconds} and {args.rounds}")
    page = args.out / "table_crossover.md"
    if args.plot_only:
        plot(page, args.out / "table_crossover.png")
        return
    load = os.getloadavg()[0]
    lines = [
        "| sensing | grid | entries re-stepped per step | tables (steps/s) | computed (steps/s) "
        "| tables per CPU-s | computed per CPU-s | tables faster by |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sensing, sides in GRIDS.items():
        for side in sides:
            tabled, computed = measured(sensing, side, args.seconds, args.rounds)
            per_step = resteps(preset("paper-single").replace(**scenario_of(sensing, side))) / STEPS
            line = (
                f"| {sensing} | {side} x {side} | {per_step:,.0f} | {tabled.wall:,.0f} | {computed.wall:,.0f} "
                f"| {tabled.cpu:,.0f} | {computed.cpu:,.0f} | {tabled.cpu / computed.cpu:.2f}x |"
            )
            lines.append(line)
            print(line, flush=True)
    header = (
        "# Tables against computed steps with random layouts\n\n"
        f"One environment at a time, one process ({platform.machine()}, numpy {np.__version__}), paper-single's "
        f"rules and {STEPS} steps on square grids; the best of {args.rounds} interleaved measurements of about "
        f"{args.seconds:g} s each; load average {load:.1f} on {os.cpu_count()} cores at the start. "
        f"`TABLE_PAYS_BELOW` is {TABLE_PAYS_BELOW} entries re-stepped per step. "
        "Command: `python -m benchmarks.table_crossover`.\n"
    )
    text = header + "\n" + "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    page.write_text(text)
    print(text)
    plot(page, args.out / "table_crossover.png")


def plot(page: Path, path: Path) -> None:
    """How much faster tables are against the entries a new layout steps again per step, a line per
    sensing mode, with the limit tables are built up to."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (_, _, body), *_ = read_tables(page)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for sensing, marker, below in (("scan", "o", -12), ("always", "s", 5)):
        rows = [row for row in body if row[0] == sensing]
        xs = [float(row[2].replace(",", "")) for row in rows]
        ys = [float(row[-1].rstrip("x")) for row in rows]
        ax.plot(xs, ys, marker=marker, label=f"sensing = {sensing}")
        for x, y, row in zip(xs, ys, rows):
            ax.annotate(row[1].replace(" ", ""), (x, y), textcoords="offset points", xytext=(5, below), fontsize=7)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.axvline(TABLE_PAYS_BELOW, color="grey", ls="--", lw=0.8, label=f"TABLE_PAYS_BELOW = {TABLE_PAYS_BELOW}")
    ax.set_xlabel("entries a new layout steps again, per step of an episode")
    ax.set_ylabel("tables faster than computed steps (CPU time)")
    ax.set_title("One env, random layouts: where tables pay")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main()

"""Team optima on random paper-kcov layouts: how often the episode program proves the optimum, how long
it takes, and how close the path bound comes, in how long.

Per held-out layout (4 UAVs, k = 2, 5 targets, 20 x 20, 30 steps):

- the path bound (:mod:`dqtcp.judge.path_bound`), its CPU-seconds, and the return of its own plan
  played in the engine (blocking may cost it there);
- the episode program (:func:`dqtcp.judge.team_oracle.episode_optimum`) with its default limits, given
  that path bound (so its CPU-seconds are its own), its value, bound and what stopped it;
- the greedy placement baseline's episode.

The path bound is set against the best plan found by any of them. Nothing is cached. Writes
``benchmarks/results/team_optima.md`` and ``team_optima.json`` (the rows, to write the report again
with ``--report-only``).

    python -m benchmarks.team_optima --layouts 100 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, Stopwatch, run_jobs

REPORT = RESULTS / "team_optima.md"
ROWS = RESULTS / "team_optima.json"
SEED = 2026
"""The held-out layouts reported on. The path bound's one tuned setting (its smoothing) was chosen on
20 layouts of seed 3."""


def scenario() -> Any:
    from dqtcp.world.scenario import preset

    return preset("paper-kcov").replace(layout="random")


def timed(sc: Any, layout: Any = None) -> dict[str, Any]:
    """The path bound and the episode program on one layout (the scenario's own by default), each timed
    in CPU-seconds, and the path bound's own plan played in the engine."""
    from dqtcp.judge.path_bound import path_bound
    from dqtcp.judge.team_oracle import episode_optimum, replay

    clock = Stopwatch()
    bound = path_bound(sc, layout)
    bound_cpu = clock.cpu
    clock = Stopwatch()
    plan = episode_optimum(sc, layout, precomputed=bound)
    return {
        "path_bound": bound.value,
        "path_rounds": bound.rounds,
        "path_converged": bound.converged,
        "path_cpu": bound_cpu,
        "path_plan": replay(sc, layout, bound.paths.T)[0] if layout is not None else None,
        "program_value": plan.value,
        "program_bound": plan.bound,
        "program_stopped_by": plan.stopped_by,
        "program_cpu": clock.cpu,
        "program_wall": clock.wall,
    }


def solve(job: tuple[int, list[list[int]]]) -> dict[str, object]:
    """One held-out layout: the path bound, the episode program and the greedy episode."""
    from dqtcp.judge.team_oracle import greedy_plan, replay

    index, targets = job
    sc = scenario()
    layout = np.asarray(targets, dtype=np.int64)
    return {
        "layout": index,
        "targets": targets,
        **timed(sc, layout),
        "greedy": replay(sc, layout, greedy_plan(sc, layout, "reward"))[0],
    }


def preset_row() -> dict[str, Any]:
    """The paper-kcov preset's own layout, timed."""
    from dqtcp.world.scenario import preset

    return timed(preset("paper-kcov"))


def report(rows: list[dict[str, Any]], preset: dict[str, Any], load: float) -> str:
    rows = sorted(rows, key=lambda r: r["layout"])
    count = len(rows)
    best = np.array([max(r["program_value"], r["path_plan"], r["greedy"]) for r in rows])
    bound = np.array([r["path_bound"] for r in rows])
    proven = np.array([r["program_stopped_by"] == "proven" for r in rows])
    program_cpu = np.array([r["program_cpu"] for r in rows])
    path_cpu = np.array([r["path_cpu"] for r in rows])
    over = (bound - best) / np.maximum(1.0, np.abs(best))
    nothing = scenario().no_coverage_return
    over_r0 = (bound - best) / (bound - nothing)
    in_time = proven & (program_cpu <= 60.0)

    def pct(mask: np.ndarray) -> str:
        return f"{int(mask.sum())} of {count} ({mask.mean():.0%})"

    lines = [
        "# Team optima on random paper-kcov layouts",
        "",
        f"{count} held-out layouts of seed {SEED} (4 UAVs, k = 2, 5 targets, 20 x 20, 30 steps), each solved in "
        "one process on one core, nothing cached; load average "
        f"{load:.1f} on 2 cores at the end. Command: `python -m benchmarks.team_optima --layouts {count} "
        "--workers 2`. The path bound's smoothing was chosen on 20 layouts of seed 3, not these.",
        "",
        "| | result |",
        "|---|---|",
        f"| episode program proven optimal (default limits: 5000 nodes, 60 s cap) | {pct(proven)} |",
        f"| ... and within 60 CPU-s | {pct(in_time)} |",
        f"| episode program CPU-s per layout, median (max) | {np.median(program_cpu):.1f} ({program_cpu.max():.1f}) |",
        f"| path bound within 5% of the best plan | {pct(over <= 0.05)} |",
        f"| ... and within 10 CPU-s | {pct((over <= 0.05) & (path_cpu <= 10.0))} |",
        f"| path bound above the best plan, mean (max) | {over.mean():.2%} ({over.max():.2%}) |",
        f"| ... as a share of the bound above never sensing (R0), mean (max) | "
        f"{over_r0.mean():.2%} ({over_r0.max():.2%}) |",
        f"| path bound CPU-s per layout, median (max) | {np.median(path_cpu):.2f} ({path_cpu.max():.2f}) |",
        f"| path bound converged (its LP optimum) | {pct(np.array([r['path_converged'] for r in rows]))} |",
        f"| the path bound's own plan, played, at the best plan | "
        f"{pct(np.array([r['path_plan'] for r in rows]) >= best)} |",
        f"| the greedy baseline's episode at the best plan | {pct(np.array([r['greedy'] for r in rows]) >= best)} |",
        "",
        "The paper-kcov preset's own layout: episode optimum "
        f"{preset['program_value']:g} ({preset['program_stopped_by']}, {preset['program_cpu']:.1f} CPU-s, "
        f"{preset['program_wall']:.1f} s wall); path bound {preset['path_bound']:g} in {preset['path_cpu']:.2f} CPU-s.",
        "",
        "## Per layout",
        "",
        "| layout | best plan | path bound | over | path CPU-s | program | stopped by | program CPU-s | greedy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r, b, o in zip(rows, best, over):
        lines.append(
            f"| {r['layout']} | {b:g} | {r['path_bound']:.1f} | {o:.2%} | {r['path_cpu']:.2f} | {r['program_value']:g} | "
            f"{r['program_stopped_by']} | {r['program_cpu']:.1f} | {r['greedy']:g} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=100)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--report-only", action="store_true", help=f"write the report again from {ROWS.name}")
    args = parser.parse_args()
    if args.report_only:
        saved = json.loads(ROWS.read_text())
        REPORT.write_text(report(saved["rows"], saved["preset"], saved["load"]))
        print(REPORT.read_text())
        return
    from dqtcp.judge.heldout import heldout_layouts

    layouts = heldout_layouts(scenario(), args.layouts, SEED)
    preset = preset_row()
    print(f"preset: {preset}", flush=True)
    rows = run_jobs(
        solve,
        [(i, layout.tolist()) for i, layout in enumerate(layouts)],
        args.workers,
        lambda r: (
            f"layout {r['layout']}: bound {r['path_bound']:.1f} in {r['path_cpu']:.2f} s, "
            f"program {r['program_value']:g} ({r['program_stopped_by']}) in {r['program_cpu']:.1f} s"
        ),
    )
    load = os.getloadavg()[0]
    ROWS.write_text(json.dumps({"rows": rows, "preset": preset, "load": load}, indent=1) + "\n")
    REPORT.write_text(report(rows, preset, load))
    print(REPORT.read_text())


if __name__ == "__main__":
    main()

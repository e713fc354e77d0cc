"""Sweep speed: 8 short trials one after another, then as a 2-worker sweep on each backend.

The trials are paper-single runs over seeds 0-7, of 300 episodes (about 7 s each) and of 600 (the
default run, about 15 s). "Serial" trains them in this process one after another, with no process to
start; the sweeps start their own workers (and, for Ray, a local Ray instance with 2 CPUs, whose start
and stop are timed apart as well). Also checks that both backends wrote the same metrics. Writes
``benchmarks/results/sweep.md``.

    python -m benchmarks.sweep_speed                  # about seven minutes
    python -m benchmarks.sweep_speed --episodes 300
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks.common import RESULTS, Stopwatch, write_report

SWEEP = """preset = "paper-single"
seeds = [0, 1, 2, 3, 4, 5, 6, 7]
[set]
"train.episodes" = {episodes}
"train.eval_every" = 100
"""


def ray_start_stop() -> float:
    import ray

    clock = Stopwatch()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    ray.shutdown()
    return clock.wall


def measure(episodes: int, root: Path) -> dict[str, object]:
    """Wall times of the serial loop and of both 2-worker sweeps, and whether the backends agree."""
    from dqtcp.experiments import sweep
    from dqtcp.experiments.training import train

    path = root / f"speed{episodes}.toml"
    path.write_text(SWEEP.format(episodes=episodes))
    plan = sweep.load(path, out=root / f"serial{episodes}")
    clock = Stopwatch()
    for trial in plan.trials:
        train(trial.config, out=plan.trial_folder(trial), progress=False)
    row: dict[str, object] = {"episodes": episodes, "serial": clock.wall}
    metrics = {}
    for backend in ("local", "ray"):
        plan = sweep.load(path, out=root / f"{backend}{episodes}")
        clock = Stopwatch()
        outcomes = sweep.run(plan, backend, workers=2)  # type: ignore[arg-type]
        row[backend] = clock.wall
        assert all(o.status == "done" for o in outcomes), outcomes
        metrics[backend] = [(plan.trial_folder(t) / "metrics.csv").read_text() for t in plan.trials]
        print(f"{episodes} episodes, {backend}: {row[backend]:.1f} s", flush=True)
    row["same"] = metrics["local"] == metrics["ray"]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, nargs="+", default=[300, 600])
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [measure(e, Path(tmp)) for e in args.episodes]
    ray_cost = ray_start_stop()
    lines = [
        "| trials | one after another | `--backend local --workers 2` | `--backend ray --workers 2` | same metrics |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        serial, local, ray_ = (float(r[k]) for k in ("serial", "local", "ray"))  # type: ignore[arg-type]
        lines.append(
            f"| 8 x {r['episodes']} episodes | {serial:.1f} s | {local:.1f} s ({local / serial:.2f}x) "
            f"| {ray_:.1f} s ({ray_ / serial:.2f}x) | {'yes' if r['same'] else 'NO'} |"
        )
    header = (
        "# Sweep speed\n\n"
        "8 trials of paper-single (seeds 0-7) on this 2-core machine, one after another in one process and as "
        f"2-worker sweeps; the ratio is to the serial time. Ray's own start and stop cost {ray_cost:.1f} s of "
        "each Ray sweep. Written by `python -m benchmarks.sweep_speed`."
    )

    per_run = [(r["episodes"], *(f"{float(r[k]):.1f}" for k in ("serial", "local", "ray"))) for r in rows]  # type: ignore[arg-type]
    write_report(RESULTS / "sweep.md", header, "\n".join(lines), ("episodes", "serial s", "local s", "ray s"), per_run)


if __name__ == "__main__":
    main()

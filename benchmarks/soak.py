"""Soak: a 100,000-episode training run whose memory must stay flat once the replay buffer is full.

Trains paper-single for many episodes with checkpoints and metrics on disk, sampling the process's
resident memory after every greedy evaluation. Memory grows while the replay buffer fills (100,000
transitions) and must not grow after it. Also times the cost of checkpointing on the default run.
Writes ``benchmarks/results/soak.md`` and ``soak.png``.

    python -m benchmarks.soak                      # about ten minutes
    python -m benchmarks.soak --episodes 20000
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

from benchmarks.common import RESULTS, Stopwatch, write_report


def rss_mb() -> float:
    """Resident memory now, in MB (Linux /proc; the peak where /proc is missing)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak(episodes: int, folder: Path) -> tuple[list[tuple[int, float]], float]:
    """(episode, RSS MB) samples of one long run, and its wall time."""
    from dqtcp import config
    from dqtcp.experiments.training import train

    cfg = config.build(
        overrides=[
            f"train.episodes={episodes}",
            "train.num_envs=64",
            "train.updates_per_step=1",
            f"train.eval_every={max(1, episodes // 200)}",
            f"train.checkpoint_every={max(1, episodes // 20)}",
            "agent.epsilon_decay_episodes=2000",
        ]
    )
    samples: list[tuple[int, float]] = []

    def sample(result: object) -> bool:
        samples.append((result.episodes, rss_mb()))  # type: ignore[attr-defined]
        return False

    clock = Stopwatch()
    train(cfg, out=folder / "soak", progress=True, stop=sample)
    return samples, clock.wall


def checkpoint_cost(folder: Path) -> tuple[float, float]:
    """Wall time of the default paper-single run with its checkpoints, and with one at the end only."""
    from dqtcp import config
    from dqtcp.experiments.training import train

    times = []
    for every in (100, 0):
        cfg = config.build(overrides=[f"train.checkpoint_every={every}"])
        clock = Stopwatch()
        train(cfg, out=folder / f"every{every}", progress=False)
        times.append(clock.wall)
    return times[0], times[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100_000)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        with_ckpt, without = checkpoint_cost(Path(tmp))
        samples, wall = soak(args.episodes, Path(tmp))
        checkpoint_mb = (Path(tmp) / "soak" / "checkpoint.pt").stat().st_size / 2**20
    settled = [m for e, m in samples if e >= args.episodes // 5]
    growth = settled[-1] - settled[0]
    peak = max(m for _, m in samples)
    table = (
        "| measure | value |\n|---|---|\n"
        f"| episodes | {args.episodes:,} |\n"
        f"| wall time | {wall / 60:.1f} min |\n"
        f"| memory at 20% of the run | {settled[0]:.0f} MB |\n"
        f"| memory at the end | {settled[-1]:.0f} MB |\n"
        f"| growth over the last 80% | {growth:+.1f} MB ({growth / settled[0]:+.1%}) |\n"
        f"| peak | {peak:.0f} MB |\n"
        f"| final checkpoint | {checkpoint_mb:.1f} MB |\n"
        f"| default paper-single run, checkpoint every 100 episodes | {with_ckpt:.1f} s |\n"
        f"| the same, one checkpoint at the end | {without:.1f} s |"
    )
    header = (
        "# Soak: memory over a long run\n\n"
        f"paper-single, 64 environments, one gradient step per batch step, {args.episodes:,} episodes, "
        "a checkpoint (with the replay buffer) every 5% and metrics for every episode on disk. Resident memory "
        "is sampled at each of 200 greedy evaluations; the replay buffer (100,000 transitions) is full "
        "long before 20% of the run. Written by `python -m benchmarks.soak`."
    )

    write_report(RESULTS / "soak.md", header, table, ("episode", "RSS MB"), [(e, f"{m:.1f}") for e, m in samples[::20]])
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot([e for e, _ in samples], [m for _, m in samples])
    ax.set(xlabel="episode", ylabel="resident memory (MB)", title="soak: paper-single", ylim=(0, peak * 1.2))
    fig.tight_layout()
    fig.savefig(RESULTS / "soak.png", dpi=120)


if __name__ == "__main__":
    main()

"""What a checkpoint writes for the replay: the whole buffer (checkpoint version 2) or only its changed chunks.

    python -m benchmarks.replay_checkpoints [--configs examples/random-single.toml ...] [--checkpoints 80]

For each config the buffers of its learner are filled as its run fills them: a checkpoint every
``train.checkpoint_every`` episodes, each adding that many episodes' rows. At every checkpoint both
ways of saving run, one after the other (interleaved), into a scratch folder, with the same fsync'd
atomic writes training uses. The table gives bytes and seconds per checkpoint once the ring is full (the
steady state of a long run) and the total over the config's whole run. Writes to
benchmarks/results/replay_checkpoints.md.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import RESULTS, Stopwatch
from dqtcp import config as config_mod
from dqtcp.files import atomic_write
from dqtcp.learn.memory import replay_layout
from dqtcp.learn.replay import ReplayBuffer
from dqtcp.rundir.checkpoints import tensors
from dqtcp.rundir.replay_files import ReplayFiles

EXAMPLES = Path(__file__).parent.parent / "src" / "dqtcp" / "examples"


def measure(path: Path, checkpoints: int, scratch: Path) -> dict[str, object]:
    cfg = config_mod.load(path)
    tc, sc = cfg.train, cfg.scenario
    buffers = [ReplayBuffer(cap, width, obs, act) for cap, width, obs, act in replay_layout(cfg)]
    rows_each = max(1, round(tc.checkpoint_every * sc.max_steps / tc.num_envs))
    rng = np.random.default_rng(0)
    store = ReplayFiles(scratch)
    whole, chunked = [], []  # (bytes, wall, cpu) per checkpoint once every ring is full
    for _ in range(checkpoints):
        for buffer in buffers:
            for _ in range(rows_each):
                obs = rng.random(buffer.obs.shape[1:], dtype=np.float32)
                actions = rng.integers(0, 6, buffer.actions.shape[1:])
                ends = rng.random(buffer.width) < 0.03
                buffer.add(obs, actions, rng.random(buffer.width), obs, ends, ends)
        full = all(b.filled == b.rows for b in buffers)

        clock = Stopwatch()
        data = io.BytesIO()
        torch.save(tensors([b.state_dict() for b in buffers]), data)
        atomic_write(scratch / "whole.pt", data.getvalue())
        sample = (len(data.getvalue()), clock.wall, clock.cpu)
        if full:
            whole.append(sample)

        before = _sizes(scratch / "replay")
        clock = Stopwatch()
        manifests = store.save(buffers)
        store.committed(manifests)
        written = sum(size for name, size in _sizes(scratch / "replay").items() if name not in before)
        if full:
            chunked.append((written, clock.wall, clock.cpu))
    if not whole:
        raise SystemExit(f"{path}: the replay is not full after {checkpoints} checkpoints; pass more --checkpoints")
    runs = math.ceil(tc.episodes / tc.checkpoint_every)
    return {
        "config": path.name,
        "replay_mb": sum(b.obs.nbytes + b.next_obs.nbytes for b in buffers) / 2**20,
        "rows_each": rows_each,
        "checkpoints": runs,
        "whole": [float(np.median([s[i] for s in whole])) for i in range(3)],
        "chunked": [float(np.median([s[i] for s in chunked])) for i in range(3)],
    }


def _sizes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_size for p in folder.iterdir()} if folder.exists() else {}


def report(rows: list[dict[str, object]], checkpoints: int, load: float) -> str:
    lines = [
        "# Replay in checkpoints: the whole buffer against changed chunks",
        "",
        f"`python -m benchmarks.replay_checkpoints --checkpoints {checkpoints}`. Per checkpoint, medians over "
        "the checkpoints after every ring is full; both ways timed at each checkpoint, one after the other, "
        "with fsync'd atomic writes. The run total multiplies by the config's checkpoints "
        "(`train.episodes / train.checkpoint_every`). Bytes do not depend on the machine; seconds do "
        f"(load average {load:.1f} on 2 cores while it ran).",
        "",
        "| config | replay | rows per checkpoint | whole: MB, s (CPU s) | chunked: MB, s (CPU s) | whole run: whole → chunked |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        w, c = r["whole"], r["chunked"]  # type: ignore[index]
        total = r["checkpoints"]  # type: ignore[index]
        lines.append(
            f"| {r['config']} | {r['replay_mb']:.0f} MB | {r['rows_each']} | "
            f"{w[0] / 2**20:.1f}, {w[1]:.3f} ({w[2]:.3f}) | {c[0] / 2**20:.2f}, {c[1]:.3f} ({c[2]:.3f}) | "
            f"{w[0] * total / 2**30:.1f} GB → {c[0] * total / 2**30:.2f} GB |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", type=Path, default=[EXAMPLES / "random-single.toml"])
    parser.add_argument("--checkpoints", type=int, default=80)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows, load = [], os.getloadavg()[0]
    for path in args.configs:
        with tempfile.TemporaryDirectory() as scratch:
            rows.append(measure(path, args.checkpoints, Path(scratch)))
        print(rows[-1])
    text = report(rows, args.checkpoints, load)
    (RESULTS / "replay_checkpoints.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

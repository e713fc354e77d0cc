"""Regenerate the README's pictures: the two paper-style plots, a heat map and two episode GIFs.

    .venv/bin/python scripts/readme_media.py        # about two minutes on one core

Trains ``paper-single`` (600 episodes) and ``examples/paper-kcov.toml`` (3000 episodes) into
``runs/readme-*`` and copies the figures into ``docs/``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from dqtcp import cli, config
from dqtcp.envs import render
from dqtcp.experiments.training import load_learner, train
from dqtcp.policies.baselines import PlacementPolicy
from dqtcp.world.engine import World
from dqtcp.world.scenario import preset

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def main() -> None:
    render.headless()
    DOCS.mkdir(exist_ok=True)
    single = ROOT / "runs" / "readme-single"
    kcov = ROOT / "runs" / "readme-kcov"
    for folder in (single, kcov):
        shutil.rmtree(folder, ignore_errors=True)
    train(config.build(preset="paper-single"), out=single)
    train(config.load(ROOT / "examples" / "paper-kcov.toml"), out=kcov)
    for folder in (single, kcov):  # as `dqtcp plot` draws them: with the lines that need a program
        assert cli.main(["plot", str(folder)]) == 0
    shutil.copy(single / "reward.png", DOCS / "reward.png")
    shutil.copy(kcov / "kcoverage.png", DOCS / "kcoverage.png")
    shutil.copy(kcov / "heatmap.png", DOCS / "heatmap.png")
    cfg, learner = load_learner(kcov)
    frames = render.record(
        World(cfg.scenario, batch=1), learner.policy(), episodes=1, renderer=render.Renderer(cell_px=16)
    )
    render.write_gif(frames, DOCS / "episode-kcov.gif")
    energy = preset("energy-kcov")
    frames = render.record(
        World(energy, batch=1), PlacementPolicy(energy), episodes=1, renderer=render.Renderer(cell_px=16)
    )
    render.write_gif(frames, DOCS / "energy-kcov.gif", fps=8)
    for name in ("reward.png", "kcoverage.png", "heatmap.png", "episode-kcov.gif", "energy-kcov.gif"):
        print(DOCS / name, f"{(DOCS / name).stat().st_size // 1024} KiB")


if __name__ == "__main__":
    main()

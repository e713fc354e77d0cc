import os

# Headless before anything imports matplotlib or pygame.
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import pytest

from dqtcp.scenario import Scenario


@pytest.fixture
def small() -> Scenario:
    """A small single-UAV world whose optimum needs a few moves: quick to learn, not trivial."""
    return Scenario(
        width=9,
        height=9,
        n_targets=3,
        radius=2.0,
        max_steps=16,
        layout="explicit",
        targets=((7, 7), (8, 5), (1, 1)),
        base=(4, 4),
    )

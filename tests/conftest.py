import os
import tempfile

# Headless before anything imports matplotlib or pygame.
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# Team optima the tests solve are kept in a folder of this session's, not in the user's cache.
os.environ.setdefault("DQTCP_CACHE", tempfile.mkdtemp(prefix="dqtcp-test-cache-"))

import pytest
from hypothesis import HealthCheck, settings

from dqtcp.world.scenario import Scenario

# Fuzz budgets: a fixed number of examples from a fixed seed in the test command, more with
# --hypothesis-profile=long.
_fuzz = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]}
settings.register_profile("ci", max_examples=500, derandomize=True, **_fuzz)
settings.register_profile("long", max_examples=20000, **_fuzz)
settings.load_profile("ci")


SMALL = Scenario(
    width=9,
    height=9,
    n_targets=3,
    radius=2.0,
    max_steps=16,
    layout="explicit",
    targets=((7, 7), (8, 5), (1, 1)),
    base=(4, 4),
)
"""A small single-UAV world whose optimum needs a few moves: quick to learn, not trivial."""


@pytest.fixture
def small() -> Scenario:
    return SMALL

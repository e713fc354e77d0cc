"""dqtcp: deep Q-learning for target k-coverage by UAVs (DQTCP), with exact oracles to judge it.

Importing the package registers the Gymnasium environment ``dqtcp/TargetCoverage-v0`` (one UAV) and,
with PettingZoo's registry, the parallel environment of the same id (n UAVs); ``dqtcp.parallel_env``
builds the latter directly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pettingzoo
from gymnasium.envs.registration import register, registry

from dqtcp.errors import CheckpointError, ConfigError, DqtcpError, RunError
from dqtcp.scenario import PRESETS, Scenario, preset

if TYPE_CHECKING:
    from dqtcp.pettingzoo_env import TargetCoverageParallelEnv

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "CheckpointError",
    "ConfigError",
    "DqtcpError",
    "RunError",
    "Scenario",
    "__version__",
    "parallel_env",
    "preset",
]

if "dqtcp/TargetCoverage-v0" not in registry:
    register(id="dqtcp/TargetCoverage-v0", entry_point="dqtcp.gym_env:TargetCoverageEnv")

if hasattr(pettingzoo, "register") and "dqtcp/TargetCoverage-v0" not in getattr(pettingzoo, "parallel_registry", {}):
    pettingzoo.register(
        "parallel", "dqtcp/TargetCoverage-v0", entry_point="dqtcp.pettingzoo_env:TargetCoverageParallelEnv"
    )


def parallel_env(
    scenario: Scenario | str | None = "paper-kcov", render_mode: str | None = None, **overrides: Any
) -> TargetCoverageParallelEnv:
    """The PettingZoo ParallelEnv of n UAVs; ``scenario`` is a Scenario or a preset name."""
    from dqtcp.pettingzoo_env import parallel_env as make

    return make(scenario, render_mode=render_mode, **overrides)

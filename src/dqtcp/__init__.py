"""dqtcp: deep Q-learning for target k-coverage by UAVs (DQTCP), with exact oracles to judge it.

Importing the package registers the Gymnasium environment ``dqtcp/TargetCoverage-v1`` (one UAV; with
``gymnasium.make_vec`` the batched :class:`~dqtcp.envs.vector_env.TargetCoverageVectorEnv`) and, with
PettingZoo's registry where it has one, the parallel environment of n UAVs, ``dqtcp/TeamCoverage-v1``;
``dqtcp.parallel_env`` builds the latter directly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pettingzoo
from gymnasium.envs.registration import register, registry

from dqtcp.errors import CheckpointError, ConfigError, DqtcpError, RunError, UnknownSettingError
from dqtcp.version import __version__
from dqtcp.world.scenario import PRESETS, Scenario, preset

if TYPE_CHECKING:
    from dqtcp.envs.pettingzoo_env import TargetCoverageParallelEnv


ENV_ID = "dqtcp/TargetCoverage-v1"
"""The Gymnasium environment's id: one UAV (v0 reported the step limit as truncated)."""
TEAM_ENV_ID = "dqtcp/TeamCoverage-v1"
"""The PettingZoo parallel environment's id: n UAVs."""

__all__ = [
    "ENV_ID",
    "PRESETS",
    "TEAM_ENV_ID",
    "CheckpointError",
    "ConfigError",
    "DqtcpError",
    "RunError",
    "Scenario",
    "UnknownSettingError",
    "__version__",
    "parallel_env",
    "preset",
]

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="dqtcp.envs.gym_env:TargetCoverageEnv",
        vector_entry_point="dqtcp.envs.vector_env:TargetCoverageVectorEnv",
    )

if hasattr(pettingzoo, "register") and TEAM_ENV_ID not in getattr(pettingzoo, "parallel_registry", {}):
    pettingzoo.register("parallel", TEAM_ENV_ID, entry_point="dqtcp.envs.pettingzoo_env:TargetCoverageParallelEnv")


def parallel_env(
    scenario: Scenario | str | None = "paper-kcov",
    render_mode: str | None = None,
    metrics_info: bool = True,
    **overrides: Any,
) -> TargetCoverageParallelEnv:
    """The PettingZoo ParallelEnv of n UAVs; ``scenario`` is a Scenario or a preset name
    (``metrics_info=False`` for TorchRL, see the class)."""
    from dqtcp.envs.pettingzoo_env import parallel_env as make

    return make(scenario, render_mode=render_mode, metrics_info=metrics_info, **overrides)

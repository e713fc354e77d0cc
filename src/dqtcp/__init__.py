"""dqtcp: deep Q-learning for target k-coverage by UAVs (DQTCP), with exact oracles to judge it.

Importing the package registers the Gymnasium environment ``dqtcp/TargetCoverage-v0``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from dqtcp.errors import CheckpointError, ConfigError, DqtcpError, RunError
from dqtcp.scenario import PRESETS, Scenario, preset

__version__ = "0.1.0"

__all__ = ["PRESETS", "CheckpointError", "ConfigError", "DqtcpError", "RunError", "Scenario", "__version__", "preset"]

if "dqtcp/TargetCoverage-v0" not in registry:
    register(id="dqtcp/TargetCoverage-v0", entry_point="dqtcp.gym_env:TargetCoverageEnv")

"""The project's own errors: one clear message that names the problem and its fix."""

from __future__ import annotations


class DqtcpError(Exception):
    """Base of every error ``dqtcp`` raises on purpose; the CLI prints it as one line."""


class ConfigError(DqtcpError, ValueError):
    """A configuration key or value that does not exist or lies outside its allowed range."""

    def __init__(self, key: str, problem: str | None = None) -> None:
        if problem is None:  # one message, as libraries that re-raise an error with more text build it
            self.key, self.problem = "", key
            super().__init__(key)
            return
        self.key = key
        self.problem = problem
        super().__init__(f"config key '{key}': {problem}")


class UnknownSettingError(ConfigError, TypeError):
    """A setting that does not exist. Also a TypeError, as an unexpected keyword argument is in Python,
    so wrappers that probe an env's keywords (TorchRL's GymEnv, for one) see what they expect."""


class RunError(DqtcpError):
    """A run folder that is missing, incomplete or not a ``dqtcp`` run."""


class CheckpointError(DqtcpError):
    """A checkpoint that is truncated, corrupt, foreign or of another version."""


class TrainingDiverged(DqtcpError):
    """Training produced a non-finite loss or weight; the last good checkpoint is kept."""


class TrainingInterrupted(DqtcpError):
    """Training was stopped by Ctrl-C after writing a checkpoint to resume from."""

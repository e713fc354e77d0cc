"""What tests of learners ask of a trained learner."""

from __future__ import annotations

from typing import Any


def gradient_steps(learner: Any) -> int:
    """How many gradient steps a learner took (each DQN agent's, or the one counter of a joint learner)."""
    agents = getattr(learner, "agents", None) or ([learner.agent] if hasattr(learner, "agent") else [])
    return sum(a.updates for a in agents) if agents else int(learner.updates)

"""Older checkpoints in today's shape, in one place: every reader of a checkpoint sees only the current format.

By version where the version tells (version 1 holds no training state; versions before 4 hold no run id
and no digests, and :mod:`dqtcp.rundir.runs` checks them only from 4 on; version 2 holds replay rows in
the checkpoint, version 3 on in chunk files). Four fields arrived within a version, so their absence is
what marks the older file:

- ``best.merit``: before objective ``k_coverage``, keep_best kept the return alone;
- ``rngs.teacher``: before teachers, no teacher stream (and no teaching flags) was saved;
- a replay's ``advice``: before advice, a flag marked the transitions a teacher drove (``expert``);
- a replay's ``added``: before chunk files were named by it, buffers did not count rows ever added.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def training_state(training: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's ``training`` entry in the current shape (a copy where anything changed)."""
    training = dict(training)
    best = training.get("best")
    if isinstance(best, dict) and "merit" not in best and "return" in best:
        training["best"] = {"merit": [best["return"]], "state": best["state"]}
    rngs = training.get("rngs")
    if isinstance(rngs, dict) and "teacher" not in rngs:
        training["rngs"] = {**rngs, "teacher": None}
    return training


def replay_state(state: dict[str, Any], rows: int, no_advice: int | None = None) -> dict[str, Any]:
    """A replay buffer's saved state in the current shape: ``added`` counted, and for buffers that keep
    advice (``no_advice``: the value of a transition no teacher labelled) the teacher's actions in
    ``advice``. ``rows`` is the buffer's capacity in rows."""
    state = dict(state)
    if "added" not in state:  # every row then counts as changed at the next checkpoint
        filled, cursor = int(state["filled"]), int(state["cursor"])
        state["added"] = filled if filled < rows else rows + cursor
    fields = dict(state["fields"])
    if no_advice is not None and "advice" not in fields:
        expert = np.asarray(fields.get("expert", np.zeros(np.shape(fields["rewards"]), dtype=bool)))
        actions = np.asarray(fields["actions"])
        fields["advice"] = np.where(expert.reshape(expert.shape + (1,) * (actions.ndim - 2)), actions, no_advice)
    state["fields"] = fields
    return state

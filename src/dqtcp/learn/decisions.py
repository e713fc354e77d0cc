"""What the assign learner keeps of each decision: its candidates' features, in a replay of decisions.

Apart from :mod:`dqtcp.learn.assignment` so that the memory estimate can size it without importing
the learner (imports point one way: the replay and its estimate below the learners).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from dqtcp.rundir import migrations
from dqtcp.rundir.replay_files import whole_state
from dqtcp.world.scenario import Scenario

FEATURES = 17
"""Features of one candidate cover set, as UAV i sees it (column 0: 1 for a candidate, 0 for padding)."""


def candidate_cap(scenario: Scenario) -> int:
    """Candidates kept per decision in the replay (the largest first): about twice the targets, more
    than random layouts of the presets ever offer at once."""
    return 2 * scenario.n_targets + 4


class DecisionReplay:
    """A ring of decisions; the decisions of one episode lie in consecutive rows, the last of them
    holding the episode's return, so a decision's successor is the next row."""

    FIELDS: ClassVar[tuple[str, ...]] = ("features", "actions", "rewards", "last", "chain")

    def __init__(self, capacity: int, candidates: int) -> None:
        self.capacity = capacity
        self.features = np.zeros((capacity, candidates, FEATURES), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.last = np.zeros(capacity, dtype=bool)
        self.chain = np.full(capacity, -1, dtype=np.int64)
        self.cursor = 0
        self.filled = 0
        self.chains = 0
        self.added = 0

    def __len__(self) -> int:
        return self.filled

    def add(
        self,
        features: NDArray[np.float32],
        actions: NDArray[np.int64],
        reward: float,
        own: NDArray[np.float32] | None = None,
    ) -> None:
        """One episode's decisions (L, C, FEATURES) and choices (L,), its return (earned after the last
        decision) and what each decision earns of its own (L,), if anything."""
        rows = (self.cursor + np.arange(len(actions))) % self.capacity
        self.features[rows], self.actions[rows] = features, actions
        self.rewards[rows], self.last[rows] = 0.0 if own is None else own, False
        self.rewards[rows[-1]] += reward
        self.last[rows[-1]] = True
        self.chain[rows] = self.chains
        self.chains += 1
        self.cursor = int(rows[-1] + 1) % self.capacity
        self.filled = min(self.capacity, self.filled + len(actions))
        self.added += len(actions)

    def sample(self, size: int, rng: np.random.Generator) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Rows and their successors; a row whose successor was overwritten is left out."""
        rows = rng.integers(0, self.filled, size)
        following = (rows + 1) % self.capacity
        whole = self.last[rows] | (self.chain[following] == self.chain[rows])
        return rows[whole], following[whole]

    def counters(self) -> dict[str, int]:
        return {"cursor": self.cursor, "filled": self.filled, "added": self.added, "chains": self.chains}

    def state_dict(self) -> dict[str, Any]:
        return whole_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        filled, cursor = int(state["filled"]), int(state["cursor"])
        if not (0 <= filled <= self.capacity and 0 <= cursor < self.capacity):
            raise ValueError(f"decision replay holds {filled} rows at cursor {cursor}; this one has {self.capacity}")
        state = migrations.replay_state(state, self.capacity)
        for name in self.FIELDS:
            value, target = np.asarray(state["fields"][name]), getattr(self, name)
            if value.shape != (filled, *target.shape[1:]):
                raise ValueError(
                    f"decision replay {name!r} has shape {value.shape}, expected {(filled, *target.shape[1:])}"
                )
            target[:filled] = value
        self.cursor, self.filled, self.chains = cursor, filled, int(state["chains"])
        self.added = int(state["added"])

"""Experience replay for a batch of environments, with n-step returns computed at sampling time.

Transitions are stored as rows of B (one row per step of the vectorised engine), so each environment's
steps lie in one column and an n-step return is a short walk down that column, stopped at the end of
an episode. Every episode end is terminal: the time left is in the observation, so the state at the
step limit is terminal too, and no return bootstraps past an end. (Buffers saved before 0.2.0 held a
second flag, ``no_bootstrap``, always equal to ``ends``; loading one ignores it.)
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
import torch
from numpy.typing import NDArray

from dqtcp.learn.memory import rows_for
from dqtcp.rundir import migrations
from dqtcp.rundir.replay_files import whole_state


@dataclasses.dataclass(frozen=True)
class Batch:
    """A sampled minibatch, ready for a TD update."""

    obs: torch.Tensor
    actions: torch.Tensor
    returns: torch.Tensor
    """Discounted sum of the next L rewards (L <= n, fewer when the episode ends)."""
    next_obs: torch.Tensor
    """The observation L steps later, to bootstrap from."""
    discount: torch.Tensor
    """gamma ** L, or 0 where the episode ended with nothing to bootstrap."""
    advice: torch.Tensor | None = None
    """A teacher's action in each transition's state (shaped like ``actions``; NO_ADVICE where it gave
    none), the demonstrations; None where no stored transition has any."""


NO_ADVICE = -1
"""The advice of a transition no teacher labelled."""


class ReplayBuffer:
    """A ring of ``capacity`` transitions in rows of ``width`` environments.

    Args:
        capacity: transitions kept (rounded up to whole rows).
        width: environments per row (the engine's batch times the UAVs learning from it).
        obs_shape: shape of one stored observation: (D,) for one agent, (n, D) for a team.
        action_shape: shape of one stored action: () for one agent, (n,) for a team.
    """

    def __init__(
        self, capacity: int, width: int, obs_shape: int | tuple[int, ...], action_shape: tuple[int, ...] = ()
    ) -> None:
        obs_shape = (obs_shape,) if isinstance(obs_shape, int) else tuple(obs_shape)
        self.rows = rows_for(capacity, width)
        self.width = width
        self.obs = np.zeros((self.rows, width, *obs_shape), dtype=np.float32)
        self.next_obs = np.zeros((self.rows, width, *obs_shape), dtype=np.float32)
        self.actions = np.zeros((self.rows, width, *action_shape), dtype=np.int64)
        self.rewards = np.zeros((self.rows, width), dtype=np.float32)
        self.ends = np.zeros((self.rows, width), dtype=bool)
        self.advice = np.full((self.rows, width, *action_shape), NO_ADVICE, dtype=np.int64)
        self.cursor = 0
        self.filled = 0
        self.added = 0
        """Rows ever added: the rows changed since a checkpoint are the ``added - then`` after its cursor."""
        self._advised = False

    def __len__(self) -> int:
        return self.filled * self.width

    def add(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        rewards: NDArray[np.floating],
        next_obs: NDArray[np.float32],
        ends: NDArray[np.bool_],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        """Store one row: a step of every environment; ``ends`` marks episodes that ended on it (their
        value there is zero) and ``advice`` holds a teacher's actions (NO_ADVICE where it gave none)."""
        i = self.cursor
        self.advice[i] = NO_ADVICE if advice is None else advice
        self._advised = self._advised or advice is not None
        self.obs[i] = obs
        self.actions[i] = actions
        self.rewards[i] = rewards
        self.next_obs[i] = next_obs
        self.ends[i] = ends
        self.cursor = (i + 1) % self.rows
        self.filled = min(self.filled + 1, self.rows)
        self.added += 1

    FIELDS: ClassVar[tuple[str, ...]] = ("obs", "next_obs", "actions", "rewards", "ends", "advice")

    def counters(self) -> dict[str, int]:
        """Where the ring stands: its state apart from the rows themselves."""
        return {"cursor": self.cursor, "filled": self.filled, "added": self.added}

    def state_dict(self) -> dict[str, Any]:
        """The stored rows (only the filled ones) and the counters, for an exact resume."""
        return whole_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved into a buffer of the same shape."""
        filled, cursor = int(state["filled"]), int(state["cursor"])
        if not (0 <= filled <= self.rows and 0 <= cursor < self.rows):
            raise ValueError(f"replay state holds {filled} rows at cursor {cursor}; this buffer has {self.rows} rows")
        state = migrations.replay_state(state, self.rows, NO_ADVICE)
        fields = state["fields"]
        for name in self.FIELDS:
            value = np.asarray(fields[name])
            target = getattr(self, name)
            if value.shape != (filled, *target.shape[1:]):
                raise ValueError(
                    f"replay state {name!r} has shape {value.shape}, expected {(filled, *target.shape[1:])}"
                )
            target[:filled] = value
            target[filled:] = NO_ADVICE if name == "advice" else 0
        self.filled, self.cursor = filled, cursor
        self.added = int(state["added"])
        self._advised = bool((self.advice[:filled] != NO_ADVICE).any())

    def sample(self, size: int, rng: np.random.Generator, n_step: int, gamma: float) -> Batch:
        """``size`` transitions drawn uniformly, each with its n-step return."""
        usable = self.filled - (n_step - 1)
        if usable <= 0:
            raise ValueError("not enough rows stored for an n-step sample")
        oldest = (self.cursor - self.filled) % self.rows
        logical = rng.integers(0, usable, size=size)
        col = rng.integers(0, self.width, size=size)
        if n_step == 1:
            return self._one_step((oldest + logical) % self.rows, col, gamma)
        return self._window(oldest + logical, col, n_step, gamma)

    def _window(self, start: NDArray[np.int64], col: NDArray[np.int64], n_step: int, gamma: float) -> Batch:
        """Transitions from rows ``start`` (mod the ring) of columns ``col``, each with its n-step return."""
        size = len(start)
        offsets = np.arange(n_step)
        rows = (start[:, None] + offsets[None, :]) % self.rows  # (S, n)
        rewards = self.rewards[rows, col[:, None]]
        ends = self.ends[rows, col[:, None]]
        # Step j counts while no earlier step of the window ended the episode.
        alive = np.ones_like(ends)
        alive[:, 1:] = ~np.cumsum(ends[:, :-1], axis=1, dtype=np.int64).astype(bool)
        powers = gamma ** offsets.astype(np.float64)
        returns = (rewards * alive * powers).sum(1)
        length = alive.sum(1)
        last = rows[np.arange(size), length - 1]
        discount = np.where(self.ends[last, col], 0.0, gamma**length)
        return Batch(
            obs=torch.from_numpy(self.obs[rows[:, 0], col]),
            actions=torch.from_numpy(self.actions[rows[:, 0], col]),
            returns=torch.from_numpy(returns.astype(np.float32)),
            next_obs=torch.from_numpy(self.next_obs[last, col]),
            discount=torch.from_numpy(discount.astype(np.float32)),
            advice=torch.from_numpy(self.advice[rows[:, 0], col]) if self._advised else None,
        )

    def _one_step(self, rows: NDArray[np.int64], col: NDArray[np.int64], gamma: float) -> Batch:
        """The n = 1 case of :meth:`sample`, without the window: the same numbers, in a third of the time."""
        discount = np.where(self.ends[rows, col], np.float32(0.0), np.float32(gamma))
        return Batch(
            obs=torch.from_numpy(self.obs[rows, col]),
            actions=torch.from_numpy(self.actions[rows, col]),
            returns=torch.from_numpy(self.rewards[rows, col]),
            next_obs=torch.from_numpy(self.next_obs[rows, col]),
            discount=torch.from_numpy(discount),
            advice=torch.from_numpy(self.advice[rows, col]) if self._advised else None,
        )

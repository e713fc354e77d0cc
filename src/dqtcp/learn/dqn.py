"""A DQN agent: how it explores (epsilon-greedy, its schedules) and acts, over the one Q-learning core.

The TD update lives in :mod:`dqtcp.learn.qlearning`, the networks in :mod:`dqtcp.learn.networks`, replay
in :mod:`dqtcp.learn.replay`, the loop that feeds them in :mod:`dqtcp.learn.train`.
"""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray

from dqtcp.config import AgentConfig
from dqtcp.learn.networks import TargetFeatures, network_for
from dqtcp.learn.qlearning import QLearning, TDBatch
from dqtcp.learn.replay import Batch


def _linear(start: float, end: float, episode: float, over: int) -> float:
    return start + min(1.0, max(0.0, episode / over)) * (end - start)


def linear_epsilon(config: AgentConfig, episode: float) -> float:
    """The exploration rate after ``episode`` episodes: a linear fall from start to end."""
    return _linear(config.epsilon_start, config.epsilon_end, episode, config.epsilon_decay_episodes)


def learning_rate(config: AgentConfig, episode: float) -> float:
    """The learning rate after ``episode`` episodes: lr, or a linear fall to lr_end when that is set.
    A smaller step late in training lets the Q-values settle on differences the noise of a large one
    hides (one step of detour is 4% of an episode's range on paper-single)."""
    if config.lr_end <= 0:
        return config.lr
    return _linear(config.lr, config.lr_end, episode, config.lr_decay_episodes)


def epsilon_greedy(
    greedy: NDArray[np.integer], epsilon: NDArray[np.float64] | float, n_actions: int, rng: np.random.Generator
) -> NDArray[np.int64]:
    """Each greedy action, replaced by a uniformly random one with probability epsilon (per row)."""
    explore = rng.random(len(greedy)) < epsilon
    random_actions = rng.integers(0, n_actions, size=len(greedy))
    return np.where(explore, random_actions, greedy).astype(np.int64)


def epsilon_ladder(epsilon: float, count: int, spread: float) -> NDArray[np.float64]:
    """Per-environment rates epsilon ** (1 + spread * i / (count - 1)): from epsilon down to near zero.

    Ape-X's idea: a batch of explorers at different rates sees both wide exploration and the greedy
    path, so the replay never loses either.
    """
    if count == 1 or spread == 0:
        return np.full(count, epsilon)
    return epsilon ** (1.0 + spread * np.arange(count) / (count - 1))


class DQNAgent:
    """One DQN learner with its own parameters: a Q-learning core over one network, and how it acts.

    Args:
        obs_shape: shape of one observation, (D,) or (C, W, H).
        n_actions: number of discrete actions.
        config: learning parameters.
        seed: seed of the network's initial weights.
        reward_scale: factor applied to rewards before learning (returns are reported unscaled).
    """

    def __init__(
        self,
        obs_shape: int | tuple[int, ...],
        n_actions: int,
        config: AgentConfig,
        seed: int,
        reward_scale: float = 1.0,
        targets: TargetFeatures | None = None,
    ) -> None:
        self.config = config
        self.n_actions = n_actions
        self.reward_scale = reward_scale
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            online = network_for(config, obs_shape, n_actions, targets)
        self.core = QLearning([online], config)
        self.online, self.target = self.core.online[0], self.core.target[0]
        self.optimizer = self.core.optimizer

    @property
    def updates(self) -> int:
        return self.core.updates

    @torch.no_grad()
    def q_values(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """Q-values of a batch of observations, shape (batch, n_actions)."""
        return self.online(torch.as_tensor(obs)).numpy()

    def act(
        self, obs: NDArray[np.float32], epsilon: NDArray[np.float64] | float, rng: np.random.Generator
    ) -> NDArray[np.int64]:
        """Epsilon-greedy actions for a batch of observations (one rate per row, or one for all)."""
        return epsilon_greedy(self.q_values(obs).argmax(-1), epsilon, self.n_actions, rng)

    def update(self, batch: Batch) -> float:
        """One gradient step on the TD error of ``batch``; returns the loss."""
        return self.core.td_step(
            TDBatch(
                obs=[batch.obs],
                actions=[batch.actions],
                next_obs=[batch.next_obs],
                returns=batch.returns * self.reward_scale,
                discount=batch.discount,
                advice=None if batch.advice is None else [batch.advice],
            )
        )

    def state_dict(self) -> dict[str, object]:
        """Tensors and plain containers only, so checkpoints load with ``weights_only=True``."""
        return self.core.state_dict(single=True)

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.core.load_state_dict(state)

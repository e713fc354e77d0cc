"""A DQN agent: Q-network, target network, epsilon-greedy acting, and the TD update.

The update is written once, as small functions (the bootstrapped value of the next state, the TD loss,
the gradient step, the target sync) that :class:`DQNAgent` calls for one network and the VDN learner
sums over the team's. The networks live in :mod:`dqtcp.learn.networks`, replay in
:mod:`dqtcp.learn.replay`, the loop that feeds them in :mod:`dqtcp.learn.train`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from dqtcp.config import AgentConfig
from dqtcp.learn.networks import TargetFeatures, network_for
from dqtcp.learn.optimizer import Adam, gradient_step
from dqtcp.learn.replay import NO_ADVICE, Batch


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


def sync_targets(online: Sequence[nn.Module], target: Sequence[nn.Module], config: AgentConfig, updates: int) -> None:
    """Polyak-average the target networks, or copy them every ``target_update`` steps when tau = 1."""
    if config.tau < 1.0:
        with torch.no_grad():
            for net, tgt in zip(online, target):
                for p_t, p in zip(tgt.parameters(), net.parameters()):
                    p_t.lerp_(p, config.tau)
    elif updates % config.target_update == 0:
        for net, tgt in zip(online, target):
            tgt.load_state_dict(net.state_dict())


@torch.no_grad()
def next_values(online: nn.Module, target: nn.Module, next_obs: torch.Tensor, double: bool) -> torch.Tensor:
    """The value the TD target bootstraps from: max over a' of the target network's Q(s', a'), or, with
    Double DQN, the target network's value of the action the online network picks."""
    next_q = target(next_obs)
    if double:
        best = online(next_obs).argmax(-1, keepdim=True)
        return next_q.gather(1, best).squeeze(1)
    return next_q.max(-1).values


def chosen(q_all: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Q(s, a) of the actions taken, from all the actions' values."""
    return q_all.gather(1, actions[:, None]).squeeze(1)


def td_loss(q: torch.Tensor, target: torch.Tensor, kind: str) -> torch.Tensor:
    """The paper's squared TD error, or Huber's (``agent.loss``)."""
    return nn.functional.smooth_l1_loss(q, target) if kind == "huber" else nn.functional.mse_loss(q, target)


def demonstration_loss(q_all: torch.Tensor, advice: torch.Tensor | None, config: AgentConfig) -> torch.Tensor:
    """DQfD's large-margin loss (Hester et al. 2018) on the transitions a teacher labelled (``advice``,
    (B,), NO_ADVICE elsewhere): the teacher's action must be worth ``demo_margin`` more than any other,
    or pay the shortfall. It pulls the greedy policy to the teacher's where TD learning has not yet
    learned better, and vanishes where it has."""
    if advice is None or config.demo_weight == 0:
        return q_all.new_zeros(())
    rows = advice != NO_ADVICE
    if not bool(rows.any()):
        return q_all.new_zeros(())
    q, actions = q_all[rows], advice[rows]
    margins = torch.full_like(q, config.demo_margin).scatter(1, actions[:, None], 0.0)
    chosen = q.gather(1, actions[:, None]).squeeze(1)
    shortfall = (q + margins).max(-1).values - chosen
    return config.demo_weight * shortfall.sum() / q_all.shape[0]


class DQNAgent:
    """One DQN learner with its own parameters.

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
            self.online = network_for(config, obs_shape, n_actions, targets)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        self.optimizer = Adam(self.online.parameters(), config.lr)
        self.updates = 0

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
        cfg = self.config
        bootstrap = next_values(self.online, self.target, batch.next_obs, cfg.double)
        target = batch.returns * self.reward_scale + batch.discount * bootstrap
        q_all = self.online(batch.obs)
        loss = td_loss(chosen(q_all, batch.actions), target, cfg.loss) + demonstration_loss(q_all, batch.advice, cfg)
        value = gradient_step(self.optimizer, loss, cfg.grad_clip)
        self.updates += 1
        sync_targets([self.online], [self.target], cfg, self.updates)
        return value

    def state_dict(self) -> dict[str, object]:
        """Tensors and plain containers only, so checkpoints load with ``weights_only=True``."""
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.online.load_state_dict(state["online"])  # type: ignore[arg-type]
        self.target.load_state_dict(state["target"])  # type: ignore[arg-type]
        self.optimizer.load_state_dict(state["optimizer"])  # type: ignore[arg-type]
        self.updates = int(state["updates"])  # type: ignore[call-overload]

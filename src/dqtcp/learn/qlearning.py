"""One Q-learning core: online and target networks, their optimiser, and the one TD step every learner takes.

The learners differ only in what they hand the core, never in how it learns:

- one network per UAV (``independent``): a core per UAV, each fed its UAV's transitions;
- one network shared by all UAVs (``shared``): one core, fed every UAV's transitions with its index;
- the team's networks summed (``vdn``): one core over n networks, whose chosen values add up;
- a plan's decisions (``assign``): one core whose rows earn their share and bootstrap until the plan's
  last decision, which earns the episode's return and bootstraps from nothing.

The step: ``target = return + discount * sum_i bootstrap_i(next_i)``, ``q = sum_i Q_i(x_i, a_i)``, the TD
loss between them plus DQfD's margin loss on each network where a teacher labelled the rows, one
gradient step, and the target networks' sync.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from dqtcp.config import AgentConfig
from dqtcp.learn.optimizer import Adam, gradient_step
from dqtcp.learn.replay import NO_ADVICE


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


@dataclasses.dataclass(frozen=True)
class TDBatch:
    """A minibatch as the core sees it: one input per network, and each row's return and discount."""

    obs: Sequence[torch.Tensor]
    """What each network rates, one tensor per network."""
    actions: Sequence[torch.Tensor]
    """The action each network's row took, (B,) per network."""
    next_obs: Sequence[torch.Tensor]
    """What each network bootstraps from."""
    returns: torch.Tensor
    """(B,) what the rows earned before bootstrapping, in learning units (scaled)."""
    discount: torch.Tensor
    """(B,) the bootstrap's weight: gamma ** L, or 0 where there is nothing to bootstrap from."""
    advice: Sequence[torch.Tensor | None] | None = None
    """A teacher's action for each network's rows (NO_ADVICE where it gave none), or None."""


class QLearning:
    """Online networks, their frozen targets, one Adam over all of them and the update count."""

    def __init__(self, online: Sequence[nn.Module], config: AgentConfig) -> None:
        self.config = config
        self.online = list(online)
        self.target = copy.deepcopy(self.online)
        for net in self.target:
            net.requires_grad_(False)
        self.optimizer = Adam([p for net in self.online for p in net.parameters()], config.lr)
        self.updates = 0

    def td_step(self, batch: TDBatch) -> float:
        """One gradient step on the TD error of ``batch``; returns the loss."""
        cfg = self.config
        nets = zip(self.online, self.target, batch.next_obs)
        bootstrap = sum(next_values(on, tg, x, cfg.double) for on, tg, x in nets)
        target = batch.returns + batch.discount * bootstrap
        q_all = [net(x) for net, x in zip(self.online, batch.obs)]
        q = sum(chosen(q_i, a) for q_i, a in zip(q_all, batch.actions))
        loss = td_loss(q, target, cfg.loss)  # type: ignore[arg-type]
        if batch.advice is not None:
            for q_i, advice in zip(q_all, batch.advice):
                loss = loss + demonstration_loss(q_i, advice, cfg)
        value = gradient_step(self.optimizer, loss, cfg.grad_clip)
        self.updates += 1
        sync_targets(self.online, self.target, cfg, self.updates)
        return value

    def state_dict(self, single: bool = False) -> dict[str, Any]:
        """Tensors and plain containers only, so checkpoints load with ``weights_only=True``; ``single``
        writes the one network's states bare, not in a list (the per-UAV and plan formats)."""
        online = [net.state_dict() for net in self.online]
        target = [net.state_dict() for net in self.target]
        return {
            "online": online[0] if single else online,
            "target": target[0] if single else target,
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved (either form)."""
        for nets, key in ((self.online, "online"), (self.target, "target")):
            for net, saved in zip(nets, _states(state[key], len(nets))):
                net.load_state_dict(saved)
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])

    def load_weights(self, state: dict[str, Any]) -> None:
        """Only the online networks (what greedy play needs) from a :meth:`state_dict`."""
        for net, saved in zip(self.online, _states(state["online"], len(self.online))):
            net.load_state_dict(saved)


def _states(saved: Any, count: int) -> list[dict[str, Any]]:
    states = [saved] if isinstance(saved, dict) else list(saved)
    if len(states) != count:
        raise ValueError(f"the run has {len(states)} networks, one for each of its UAVs; this team needs {count}")
    return states

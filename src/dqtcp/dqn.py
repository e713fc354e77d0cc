"""A DQN agent: Q-network, target network, epsilon-greedy acting and the TD update.

Replay lives in :mod:`dqtcp.replay`, the loop that feeds both in :mod:`dqtcp.train`.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from dqtcp.config import AgentConfig
from dqtcp.replay import Batch

CONV_CHANNELS = (16, 32, 32)
SET_WIDTH = 128
PAIR_WIDTH = 32


@dataclasses.dataclass(frozen=True)
class TargetFeatures:
    """Where the targets' features lie in the vector observation (``count`` rows of 4 from ``start``),
    and the grid their offsets are scaled by: an offset v stands for round(v * span) cells."""

    start: int
    count: int
    span: tuple[int, int] = (1, 1)
    size: int = 0
    """Length of the scenario's own vector (features past it, such as a UAV index, are the learner's)."""


class TargetSetQNetwork(nn.Module):
    """Q-values from the vector observation with its targets read as a set (Deep Sets): each target's
    features go through one shared encoder and the sum joins the rest of the vector. The sum of rich
    per-target codes is a density of targets around the UAV, which is what "where to go" depends on,
    and no order of the targets has to be learned.

    ``relational`` (``network = "relational"``) first shows each target the others: a second shared
    encoder reads every pair's offset (and the other's degree), summed over the others, so a target's
    code can say how many targets one cell near it would cover. The codes are then pooled by sum and
    by max, the max picking out the best such cluster, which is what the optimal plan flies to.

    ``embedding`` > 0 gives every exact cell offset (target from UAV, and target from target) a learned
    vector of that width beside the offset's two numbers. Which cells a sensor reaches is a disc on the
    lattice, a function with a sharp edge that an MLP of two coordinates learns slowly and only
    roughly; a table learns it cell by cell.
    """

    def __init__(
        self,
        obs_size: int,
        targets: TargetFeatures,
        n_actions: int,
        hidden: tuple[int, ...],
        relational: bool = False,
        embedding: int = 0,
    ) -> None:
        super().__init__()
        self.start, self.m = targets.start, targets.count
        self.span = targets.span
        offsets = (2 * self.span[0] + 1) * (2 * self.span[1] + 1)
        self.embed = nn.Embedding(offsets, embedding) if embedding else None
        self.embed_pair = nn.Embedding(offsets, embedding) if embedding and relational else None
        self.relate = (
            nn.Sequential(nn.Linear(3 + embedding, PAIR_WIDTH), nn.ReLU(), nn.Linear(PAIR_WIDTH, PAIR_WIDTH), nn.ReLU())
            if relational
            else None
        )
        width = 4 + embedding + (PAIR_WIDTH if relational else 0)
        self.encode = nn.Sequential(nn.Linear(width, SET_WIDTH), nn.ReLU(), nn.Linear(SET_WIDTH, SET_WIDTH), nn.ReLU())
        pooled = SET_WIDTH * (2 if relational else 1)
        self.head = _mlp(obs_size - 4 * self.m + pooled, n_actions, hidden)

    def _cell(self, offsets: torch.Tensor) -> torch.Tensor:
        """Index of each exact offset (..., 2) in the embedding tables."""
        sx, sy = self.span
        ix = torch.round(offsets[..., 0] * sx).long().clamp(-sx, sx) + sx
        iy = torch.round(offsets[..., 1] * sy).long().clamp(-sy, sy) + sy
        return ix * (2 * sy + 1) + iy

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        end = self.start + 4 * self.m
        per_target = x[..., self.start : end].reshape(*x.shape[:-1], self.m, 4)
        offsets = per_target[..., :2]
        features = per_target if self.embed is None else torch.cat([per_target, self.embed(self._cell(offsets))], -1)
        if self.relate is None:
            pooled = self.encode(features).sum(-2)
        else:
            pairs = offsets.unsqueeze(-3) - offsets.unsqueeze(-2)  # [j, k] = target k - target j
            degree = per_target[..., 3:4].unsqueeze(-3).expand(*pairs.shape[:-1], 1)
            parts = [pairs, degree] + ([] if self.embed_pair is None else [self.embed_pair(self._cell(pairs))])
            context = self.relate(torch.cat(parts, dim=-1)).sum(-2)
            codes = self.encode(torch.cat([features, context], dim=-1))
            pooled = torch.cat([codes.sum(-2), codes.amax(-2)], dim=-1)
        return self.head(torch.cat([x[..., : self.start], x[..., end:], pooled], dim=-1))


TEAM_REACH = 12
"""Cell offsets up to this far on each axis get their own embedding row in the team network; farther
ones share the row of the nearest edge ("far, that way"), so the table fits any grid."""
TEAM_SCALE = 10.0
"""Offsets enter the team network in cells / TEAM_SCALE, the same for every grid size."""


class TeamQNetwork(nn.Module):
    """Q-values for one UAV of a team from entities, not slots: the targets and the other UAVs are
    sets, so no weight belongs to one n, one m or one grid size.

    Each target reads three things through shared encoders: its own offset from the UAV (with its
    in-range flag and coverage degree), every other target's offset from it (how many a cell near it
    would cover, as in the relational network), and every *other UAV's* offset from it. The last is
    what k-coverage turns on: whether a target needs this UAV depends on how many others are already
    close to it, and on whether this UAV is nearer to it than they are. The target codes are pooled by
    sum and max; the other UAVs, read from this UAV, by sum and max too (for spacing and blocking). The
    head adds the UAV's own cell, its energy features and the time left. Offsets are in cells, scaled by
    a constant, and every exact offset up to TEAM_REACH cells has a learned vector (the sensor's disc,
    learned cell by cell).
    """

    def __init__(self, targets: TargetFeatures, n_actions: int, hidden: tuple[int, ...], embedding: int = 16) -> None:
        super().__init__()
        self.start, self.m, self.size = targets.start, targets.count, targets.size
        self.span: torch.Tensor
        self.register_buffer("span", torch.tensor(targets.span, dtype=torch.float32), persistent=False)
        rows = (2 * TEAM_REACH + 1) ** 2
        self.embed_target = nn.Embedding(rows, embedding)
        self.embed_pair = nn.Embedding(rows, embedding)
        self.embed_uav = nn.Embedding(rows, embedding)
        self.embed_other = nn.Embedding(rows, embedding)

        def encoder(width: int, out: int) -> nn.Sequential:
            return nn.Sequential(nn.Linear(width, out), nn.ReLU(), nn.Linear(out, out), nn.ReLU())

        self.relate = encoder(3 + embedding, PAIR_WIDTH)
        self.relate_uav = encoder(2 + embedding, PAIR_WIDTH)
        self.encode = encoder(4 + embedding + 2 * PAIR_WIDTH, SET_WIDTH)
        self.encode_other = encoder(2 + embedding, PAIR_WIDTH)
        rest = self.size - self.start - 4 * self.m
        self.head = _mlp(2 + rest + 2 * SET_WIDTH + 2 * PAIR_WIDTH, n_actions, hidden)

    def _cells(self, scaled: torch.Tensor) -> torch.Tensor:
        """Offsets (..., 2) scaled by the grid back in whole cells (not saved: weights fit any grid)."""
        return torch.round(scaled * self.span)

    def _rows(self, cells: torch.Tensor) -> torch.Tensor:
        c = cells.long().clamp(-TEAM_REACH, TEAM_REACH) + TEAM_REACH
        return c[..., 0] * (2 * TEAM_REACH + 1) + c[..., 1]

    def _part(self, cells: torch.Tensor, table: nn.Embedding) -> torch.Tensor:
        return torch.cat([cells / TEAM_SCALE, table(self._rows(cells))], dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch = x.shape[:-1]
        end = self.start + 4 * self.m
        per_target = x[..., self.start : end].reshape(*batch, self.m, 4)
        targets = self._cells(per_target[..., :2])  # (..., m, 2) target - self
        others = self._cells(x[..., 2 : self.start].reshape(*batch, -1, 2))  # (..., n - 1, 2) other - self
        pairs = targets.unsqueeze(-3) - targets.unsqueeze(-2)  # [j, l] = target l - target j
        degree = per_target[..., 3:4].unsqueeze(-3).expand(*pairs.shape[:-1], 1)
        context = self.relate(torch.cat([self._part(pairs, self.embed_pair), degree], dim=-1)).sum(-2)
        from_uavs = others.unsqueeze(-3) - targets.unsqueeze(-2)  # [j, o] = other o - target j
        watched = self.relate_uav(self._part(from_uavs, self.embed_uav)).sum(-2)
        own = torch.cat([self._part(targets, self.embed_target), per_target[..., 2:4]], dim=-1)
        codes = self.encode(torch.cat([own, context, watched], dim=-1))
        mates = self.encode_other(self._part(others, self.embed_other))
        if mates.shape[-2] == 0:
            mates = torch.zeros(*batch, 1, mates.shape[-1], dtype=x.dtype)
        parts = [x[..., 0:2], x[..., end : self.size], codes.sum(-2), codes.amax(-2), mates.sum(-2), mates.amax(-2)]
        return self.head(torch.cat(parts, dim=-1))


def _mlp(width: int, n_actions: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, n_actions))
    return nn.Sequential(*layers)


def q_network(
    obs_shape: int | tuple[int, ...],
    n_actions: int,
    hidden: tuple[int, ...],
    targets: TargetFeatures | None = None,
    relational: bool = False,
    embedding: int = 0,
    team: bool = False,
) -> nn.Module:
    """A Q-network: an MLP for an observation vector (D,), a :class:`TargetSetQNetwork` when
    ``targets`` (where the targets start in the vector, and m) is given, or for planes (C, W, H) a small
    CNN (3x3 convolutions, the last two of stride 2) under the same MLP head."""
    shape = (obs_shape,) if isinstance(obs_shape, int) else tuple(obs_shape)
    if team and targets is not None:
        return TeamQNetwork(targets, n_actions, hidden, embedding or 16)
    if targets is not None and len(shape) == 1:
        return TargetSetQNetwork(shape[0], targets, n_actions, hidden, relational, embedding)
    layers: list[nn.Module] = []
    if len(shape) == 3:
        channels, w, h = shape
        for i, out in enumerate(CONV_CHANNELS):
            stride = 1 if i == 0 else 2
            layers += [nn.Conv2d(channels, out, 3, stride=stride, padding=1), nn.ReLU()]
            channels = out
            if stride == 2:
                w, h = (w + 1) // 2, (h + 1) // 2
        layers.append(nn.Flatten())
        return nn.Sequential(*layers, *_mlp(channels * w * h, n_actions, hidden))
    return _mlp(shape[0], n_actions, hidden)


def network_for(
    config: AgentConfig, obs_shape: int | tuple[int, ...], n_actions: int, targets: TargetFeatures | None = None
) -> nn.Module:
    """The Q-network ``config`` asks for (``network``, ``hidden``, ``offset_embedding``)."""
    return q_network(
        obs_shape,
        n_actions,
        config.hidden,
        targets,
        relational=config.network == "relational",
        embedding=config.offset_embedding,
        team=config.network == "team",
    )


def adam(params: Iterable[nn.Parameter], lr: float) -> torch.optim.Optimizer:
    """Adam, fused into one kernel where this torch has it on the CPU (about a quarter faster for
    small networks, and as deterministic); the plain loop elsewhere."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr)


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


def set_learning_rate(optimizer: torch.optim.Optimizer, lr: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = lr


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


def demonstration_loss(q_all: torch.Tensor, batch: Batch, config: AgentConfig) -> torch.Tensor:
    """DQfD's large-margin loss (Hester et al. 2018) on the transitions a teacher chose: the teacher's
    action must be worth ``demo_margin`` more than any other, or pay the shortfall. It pulls the greedy
    policy to the teacher's where TD learning has not yet learned better, and vanishes where it has."""
    if batch.expert is None or config.demo_weight == 0 or not bool(batch.expert.any()):
        return q_all.new_zeros(())
    rows = batch.expert
    q, actions = q_all[rows], batch.actions[rows]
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
        self.optimizer = adam(self.online.parameters(), config.lr)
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
        with torch.no_grad():
            next_q = self.target(batch.next_obs)
            if cfg.double:
                best = self.online(batch.next_obs).argmax(-1, keepdim=True)
                bootstrap = next_q.gather(1, best).squeeze(1)
            else:
                bootstrap = next_q.max(-1).values
            target = batch.returns * self.reward_scale + batch.discount * bootstrap
        q_all = self.online(batch.obs)
        q = q_all.gather(1, batch.actions[:, None]).squeeze(1)
        loss = nn.functional.smooth_l1_loss(q, target) if cfg.loss == "huber" else nn.functional.mse_loss(q, target)
        loss = loss + demonstration_loss(q_all, batch, cfg)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.online.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        sync_targets([self.online], [self.target], cfg, self.updates)
        return float(loss.item())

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

"""The Q-networks, one class each, and the registry that builds the one ``agent.network`` names.

Every network maps one observation to the values of the six actions. The set networks read the
targets' rows of the vector observation (:class:`TargetFeatures` says where they lie) as a set.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import get_args

import torch
from torch import nn

from dqtcp.config import AgentConfig, NetworkName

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


class _OffsetTable(nn.Module):
    """Rows of a learned table for exact cell offsets, for the set networks' ``offset_embedding``."""

    span: tuple[int, int]

    def _cell(self, offsets: torch.Tensor) -> torch.Tensor:
        """Index of each exact offset (..., 2) in the embedding tables."""
        sx, sy = self.span
        ix = torch.round(offsets[..., 0] * sx).long().clamp(-sx, sx) + sx
        iy = torch.round(offsets[..., 1] * sy).long().clamp(-sy, sy) + sy
        return ix * (2 * sy + 1) + iy


class TargetSetQNetwork(_OffsetTable):
    """Q-values from the vector observation with its targets read as a set (Deep Sets): each target's
    features go through one shared encoder and the sum joins the rest of the vector. The sum of rich
    per-target codes is a density of targets around the UAV, which is what "where to go" depends on,
    and no order of the targets has to be learned.

    ``embedding`` > 0 gives every exact cell offset of a target from the UAV a learned vector of that
    width beside the offset's two numbers. Which cells a sensor reaches is a disc on the lattice, a
    function with a sharp edge that an MLP of two coordinates learns slowly and only roughly; a table
    learns it cell by cell.
    """

    def __init__(
        self, obs_size: int, targets: TargetFeatures, n_actions: int, hidden: tuple[int, ...], embedding: int = 0
    ) -> None:
        super().__init__()
        self.start, self.m = targets.start, targets.count
        self.span = targets.span
        offsets = (2 * self.span[0] + 1) * (2 * self.span[1] + 1)
        self.embed = nn.Embedding(offsets, embedding) if embedding else None
        self.encode = _encoder(4 + embedding, SET_WIDTH)
        self.head = _mlp(obs_size - 4 * self.m + SET_WIDTH, n_actions, hidden)

    def _targets(self, x: torch.Tensor) -> torch.Tensor:
        per_target = x[..., self.start : self.start + 4 * self.m].reshape(*x.shape[:-1], self.m, 4)
        return per_target

    def _features(self, per_target: torch.Tensor) -> torch.Tensor:
        if self.embed is None:
            return per_target
        return torch.cat([per_target, self.embed(self._cell(per_target[..., :2]))], -1)

    def _head(self, x: torch.Tensor, pooled: torch.Tensor) -> torch.Tensor:
        end = self.start + 4 * self.m
        return self.head(torch.cat([x[..., : self.start], x[..., end:], pooled], dim=-1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._head(x, self.encode(self._features(self._targets(x))).sum(-2))


class RelationalQNetwork(TargetSetQNetwork):
    """The set network that first shows each target the others (``network = "relational"``): a second
    shared encoder reads every pair's offset (and the other's degree), summed over the others, so a
    target's code can say how many targets one cell near it would cover. The codes are then pooled by
    sum and by max, the max picking out the best such cluster, which is what the optimal plan flies to.
    With ``embedding`` > 0, target-from-target offsets get a table of their own.
    """

    def __init__(
        self, obs_size: int, targets: TargetFeatures, n_actions: int, hidden: tuple[int, ...], embedding: int = 0
    ) -> None:
        nn.Module.__init__(self)
        self.start, self.m = targets.start, targets.count
        self.span = targets.span
        offsets = (2 * self.span[0] + 1) * (2 * self.span[1] + 1)
        # Built in this order so a seed gives the weights (and checkpoint keys) it gave before the split.
        self.embed = nn.Embedding(offsets, embedding) if embedding else None
        self.embed_pair = nn.Embedding(offsets, embedding) if embedding else None
        self.relate = _encoder(3 + embedding, PAIR_WIDTH)
        self.encode = _encoder(4 + embedding + PAIR_WIDTH, SET_WIDTH)
        self.head = _mlp(obs_size - 4 * self.m + 2 * SET_WIDTH, n_actions, hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        per_target = self._targets(x)
        offsets = per_target[..., :2]
        pairs = offsets.unsqueeze(-3) - offsets.unsqueeze(-2)  # [j, k] = target k - target j
        degree = per_target[..., 3:4].unsqueeze(-3).expand(*pairs.shape[:-1], 1)
        parts = [pairs, degree] + ([] if self.embed_pair is None else [self.embed_pair(self._cell(pairs))])
        context = self.relate(torch.cat(parts, dim=-1)).sum(-2)
        codes = self.encode(torch.cat([self._features(per_target), context], dim=-1))
        return self._head(x, torch.cat([codes.sum(-2), codes.amax(-2)], dim=-1))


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

        self.relate = _encoder(3 + embedding, PAIR_WIDTH)
        self.relate_uav = _encoder(2 + embedding, PAIR_WIDTH)
        self.encode = _encoder(4 + embedding + 2 * PAIR_WIDTH, SET_WIDTH)
        self.encode_other = _encoder(2 + embedding, PAIR_WIDTH)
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


class Layers(nn.Sequential):
    """Linear and ReLU layers, called straight through: the same numbers and checkpoint keys as
    ``nn.Sequential``, without ``nn.Module``'s per-call machinery for every layer (hooks nothing here
    sets), a tenth of a small network's gradient step."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self._modules.values():
            if isinstance(layer, nn.Linear):
                x = nn.functional.linear(x, layer.weight, layer.bias)
            elif isinstance(layer, nn.ReLU):
                x = torch.relu(x)
            else:
                x = layer(x)
        return x


def _encoder(width: int, out: int) -> Layers:
    """The shared per-element encoder of the set networks: two ReLU layers."""
    return Layers(nn.Linear(width, out), nn.ReLU(), nn.Linear(out, out), nn.ReLU())


def _mlp(width: int, n_actions: int, hidden: tuple[int, ...]) -> Layers:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, n_actions))
    return Layers(*layers)


def _cnn(shape: tuple[int, int, int], n_actions: int, hidden: tuple[int, ...]) -> nn.Sequential:
    """For planes (C, W, H): 3x3 convolutions, the last two of stride 2, under the MLP head."""
    channels, w, h = shape
    layers: list[nn.Module] = []
    for i, out in enumerate(CONV_CHANNELS):
        stride = 1 if i == 0 else 2
        layers += [nn.Conv2d(channels, out, 3, stride=stride, padding=1), nn.ReLU()]
        channels = out
        if stride == 2:
            w, h = (w + 1) // 2, (h + 1) // 2
    layers.append(nn.Flatten())
    return nn.Sequential(*layers, *_mlp(channels * w * h, n_actions, hidden))


@dataclasses.dataclass(frozen=True)
class NetworkSpec:
    """What every network is built from: one observation's shape, the actions, the head's hidden
    layers, where the targets lie in a vector observation (the set networks) and the offset table width."""

    obs_shape: tuple[int, ...]
    n_actions: int
    hidden: tuple[int, ...]
    targets: TargetFeatures | None = None
    embedding: int = 0

    def need_targets(self, name: str) -> TargetFeatures:
        if self.targets is None or len(self.obs_shape) != 1:
            raise ValueError(f"network {name!r} reads the vector observation's targets; none were given")
        return self.targets


def _auto(spec: NetworkSpec) -> nn.Module:
    if len(spec.obs_shape) == 3:
        return _cnn(spec.obs_shape, spec.n_actions, spec.hidden)
    return _mlp(spec.obs_shape[0], spec.n_actions, spec.hidden)


NETWORKS: dict[NetworkName, Callable[[NetworkSpec], nn.Module]] = {
    "auto": _auto,
    "set": lambda s: TargetSetQNetwork(s.obs_shape[0], s.need_targets("set"), s.n_actions, s.hidden, s.embedding),
    "relational": lambda s: RelationalQNetwork(
        s.obs_shape[0], s.need_targets("relational"), s.n_actions, s.hidden, s.embedding
    ),
    "team": lambda s: TeamQNetwork(s.need_targets("team"), s.n_actions, s.hidden, s.embedding or 16),
}
"""Every ``agent.network`` by name: "auto" is an MLP on the vector observation and a CNN on the grid."""
assert set(NETWORKS) == set(get_args(NetworkName)), "a network named in the config has no builder"


def q_network(
    obs_shape: int | tuple[int, ...],
    n_actions: int,
    hidden: tuple[int, ...],
    targets: TargetFeatures | None = None,
    relational: bool = False,
    embedding: int = 0,
    team: bool = False,
) -> nn.Module:
    """A Q-network by its traits: the team or relational network when asked, the set network when
    ``targets`` is given for a vector observation, else the MLP or the CNN the shape calls for."""
    shape = (obs_shape,) if isinstance(obs_shape, int) else tuple(obs_shape)
    vector_targets = targets is not None and len(shape) == 1
    name: NetworkName = "auto"
    if vector_targets:
        name = "team" if team else "relational" if relational else "set"
    return NETWORKS[name](NetworkSpec(shape, n_actions, hidden, targets, embedding))


def network_for(
    config: AgentConfig, obs_shape: int | tuple[int, ...], n_actions: int, targets: TargetFeatures | None = None
) -> nn.Module:
    """The Q-network ``config`` asks for (``network``, ``hidden``, ``offset_embedding``)."""
    shape = (obs_shape,) if isinstance(obs_shape, int) else tuple(obs_shape)
    return NETWORKS[config.network](NetworkSpec(shape, n_actions, config.hidden, targets, config.offset_embedding))

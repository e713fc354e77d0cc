"""The grid's rigid symmetries acting on replayed transitions (``agent.augment``) and on greedy play
(``agent.symmetric_play``).

Moves, sensing and reward do not change when the whole world is mirrored or, on a square grid,
transposed: a transition seen once is as good as its 8 images (4 on a rectangle), with the moves
renamed to match. Augmenting each replayed transition with a random image teaches a policy that is
symmetric by construction and multiplies the layouts it has seen, which is what random-layout training
is short of.

A transform is (swap, flip_x, flip_y): transpose x and y if swap, then mirror x, then mirror y. In the
vector observation, absolute coordinates (the own cell, in [0, 1]) mirror as 1 - v and offsets as -v;
degrees, flags, the battery, time left and any appended index are unchanged. Grid planes transform as
images. The image of a transition belongs to the mirrored world: its targets, and its chargers, whose
nearest one the vector shows as an offset, are mirrored too. No-fly zones are not in the vector, so
augmenting it is refused where there are any.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch
from numpy.typing import NDArray

from dqtcp.learn.replay import NO_ADVICE, Batch
from dqtcp.world import engine
from dqtcp.world.observation import VectorLayout
from dqtcp.world.scenario import Scenario


def _action_maps() -> torch.Tensor:
    """(8, 6) table: the image of each action under transform 4 * swap + 2 * flip_x + flip_y."""
    maps = []
    for swap in (False, True):
        for flip_x in (False, True):
            for flip_y in (False, True):
                image = list(range(engine.N_ACTIONS))
                if swap:
                    image[engine.UP], image[engine.RIGHT] = engine.RIGHT, engine.UP
                    image[engine.DOWN], image[engine.LEFT] = engine.LEFT, engine.DOWN
                mirror_x = {engine.LEFT: engine.RIGHT, engine.RIGHT: engine.LEFT}
                mirror_y = {engine.UP: engine.DOWN, engine.DOWN: engine.UP}
                image = [mirror_x.get(a, a) if flip_x else a for a in image]
                image = [mirror_y.get(a, a) if flip_y else a for a in image]
                maps.append(image)
    return torch.tensor(maps, dtype=torch.int64)


ACTION_MAPS = _action_maps()


@dataclasses.dataclass(frozen=True)
class Symmetries:
    """Random images of replayed batches for one scenario's observation."""

    grid: bool
    """Observations are planes (..., W, H) rather than vectors (..., D)."""
    square: bool
    """W == H, so the transpose is a symmetry too."""
    x_cols: torch.Tensor
    """Vector columns holding an x coordinate; ``y_cols`` holds the matching y."""
    y_cols: torch.Tensor
    absolute: torch.Tensor
    """1 where the pair is an absolute coordinate in [0, 1] (mirrors as 1 - v), 0 for an offset (-v)."""

    @classmethod
    def of(cls, scenario: Scenario) -> Symmetries:
        """The symmetries of ``scenario``'s observation; an error where the world itself is not symmetric."""
        scenario.check_mirrorable()
        pairs = VectorLayout.of(scenario).coordinate_pairs()
        absolute = torch.zeros(len(pairs))
        absolute[0] = 1.0
        cols = torch.tensor(pairs, dtype=torch.int64)
        return cls(scenario.observation == "grid", scenario.width == scenario.height, cols, cols + 1, absolute)

    @property
    def count(self) -> int:
        """How many transforms the world has: the first ``count`` rows of :data:`ACTION_MAPS`."""
        return 8 if self.square else 4

    def draw(self, size: int, rng: np.random.Generator) -> torch.Tensor:
        """``size`` random transforms, as indices into :data:`ACTION_MAPS`."""
        return torch.as_tensor(rng.integers(0, self.count, size=size), dtype=torch.int64)

    def mean_q(self, q: Callable[[torch.Tensor], torch.Tensor], obs: torch.Tensor) -> torch.Tensor:
        """Q-values (batch, actions) of ``obs`` as the mean over every transform g of q(g obs) at g's
        image of each action: the same Q-function in every mirror image, by construction."""
        b = obs.shape[0]
        transforms = torch.arange(self.count).repeat_interleave(b)
        images = self.observations(obs.repeat(self.count, *(1,) * (obs.dim() - 1)), transforms)
        values = q(images).view(self.count, b, -1)
        return values.gather(-1, ACTION_MAPS[: self.count, None, :].expand_as(values)).mean(0)

    def observations(self, obs: torch.Tensor, transforms: torch.Tensor) -> torch.Tensor:
        """Images of ``obs`` (batch, ...) under one transform per row."""
        if self.grid:
            return self._planes(obs, transforms)
        swap, flip_x, flip_y = (transforms // 4).bool(), (transforms // 2 % 2).bool(), (transforms % 2).bool()
        view = (-1,) + (1,) * (obs.dim() - 2) + (1,)
        x, y = obs[..., self.x_cols], obs[..., self.y_cols]
        x, y = torch.where(swap.view(view), y, x), torch.where(swap.view(view), x, y)
        x = torch.where(flip_x.view(view), self.absolute - x, x)
        y = torch.where(flip_y.view(view), self.absolute - y, y)
        out = obs.clone()
        out[..., self.x_cols], out[..., self.y_cols] = x, y
        return out

    @staticmethod
    def _planes(obs: torch.Tensor, transforms: torch.Tensor) -> torch.Tensor:
        out = obs.clone()
        for t in transforms.unique().tolist():
            rows = transforms == t
            image = obs[rows].transpose(-2, -1) if t // 4 else obs[rows]
            dims = [d for d, flipped in ((-2, t // 2 % 2), (-1, t % 2)) if flipped]
            out[rows] = image.flip(dims) if dims else image
        return out

    def augment(self, batch: Batch, rng: np.random.Generator) -> Batch:
        """``batch`` with each transition replaced by a random image of itself (the same for all UAVs
        of a joint transition)."""
        transforms = self.draw(batch.obs.shape[0], rng)
        maps = ACTION_MAPS[transforms]
        actions = _mapped(maps, batch.actions)
        advice = None
        if batch.advice is not None:
            advice = torch.where(batch.advice == NO_ADVICE, NO_ADVICE, _mapped(maps, batch.advice.clamp(min=0)))
        return dataclasses.replace(
            batch,
            obs=self.observations(batch.obs, transforms),
            actions=actions,
            advice=advice,
            next_obs=self.observations(batch.next_obs, transforms),
        )


def _mapped(maps: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """The images of ``actions`` (S,) or (S, n) under each row's action map (S, 6)."""
    return maps.gather(-1, actions.view(actions.shape[0], -1)).view_as(actions)


class MirroredQ:
    """A Q-network seen as a QFunction that plays symmetrically (``agent.symmetric_play``)."""

    def __init__(self, net: Callable[[torch.Tensor], torch.Tensor], symmetries: Symmetries) -> None:
        self.net = net
        self.symmetries = symmetries

    @torch.no_grad()
    def q_values(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        return self.symmetries.mean_q(self.net, torch.as_tensor(obs)).numpy()

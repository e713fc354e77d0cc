"""Target layouts: the scenario's own, random ones, and the held-out share that training never meets.

The held-out layouts are a fixed share of all layouts, chosen by a hash of the layout's cells, so the
training and held-out sets are disjoint for every run, seed and machine (docs/semantics.md, Oracles).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import DqtcpError
from dqtcp.world.scenario import Scenario

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

Pool = Literal["train", "heldout", "any"]
"""Which layouts a draw may give: those training meets, the held-out ones, or all."""
_HOLDOUT_SALT = np.uint64(0x9E3779B97F4A7C15)
_HOLDOUT_BITS = 20
_MAX_REDRAWS = 2000


def _mix(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """SplitMix64's finaliser: a fixed, well-spread hash of each 64-bit value."""
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def is_heldout(layouts: IntArray, scenario: Scenario) -> BoolArray:
    """Whether each layout (..., m, 2) is one of the reserved held-out layouts.

    A layout's hash is the XOR of its cells' hashes, so it does not depend on the targets' order; the
    share ``scenario.holdout`` of all hash values is reserved. The reservation is a fixed function of
    the cells, the same for every run, seed and machine: training and held-out sets cannot meet.
    """
    with np.errstate(over="ignore"):
        ids = (layouts[..., 0] + scenario.width * layouts[..., 1]).astype(np.uint64) + _HOLDOUT_SALT
    digest = np.bitwise_xor.reduce(_mix(ids), axis=-1)
    cut = np.uint64(round(scenario.holdout * (1 << _HOLDOUT_BITS)))
    return (digest & np.uint64((1 << _HOLDOUT_BITS) - 1)) < cut


def draw_targets(
    scenario: Scenario, rng: np.random.Generator, batch: int, pool: Pool = "any", at_once: bool = False
) -> IntArray:
    """Target cells for ``batch`` layouts: distinct cells, none on a UAV start cell, from ``pool``.

    ``at_once`` draws the whole batch in a few array calls (the engine's resets) instead of one layout
    at a time. Both give every ordered choice of distinct cells the same chance, but not the same
    layouts for a seed, so seeded fixed layouts and held-out sets keep the layout-at-a-time draw.
    """
    draw = _draw_at_once if at_once else _draw
    out = draw(scenario, rng, batch)
    if pool == "any" or (pool == "train" and scenario.holdout == 0):
        return out
    if pool == "heldout" and scenario.holdout == 0:
        raise DqtcpError("this scenario reserves no held-out layouts (holdout = 0)")
    for _ in range(_MAX_REDRAWS):
        wrong = is_heldout(out, scenario) != (pool == "heldout")
        if not wrong.any():
            return out
        out[wrong] = draw(scenario, rng, int(wrong.sum()))
    which = "held-out" if pool == "heldout" else "training"
    raise DqtcpError(
        f"no {which} layout found in {_MAX_REDRAWS} draws: this grid has too few distinct target layouts to "
        f"hold a share of {scenario.holdout} out; set holdout = 0"
    )


def _free_cells(scenario: Scenario) -> IntArray:
    """Ids (x + width * y) of the cells a target may take: all but the UAVs' start cells."""
    w = scenario.width
    blocked = np.zeros(w * scenario.height, dtype=bool)
    for x, y in scenario.start_cells:
        blocked[x + w * y] = True
    return np.flatnonzero(~blocked)


def _cells(ids: IntArray, width: int) -> IntArray:
    return np.stack([ids % width, ids // width], axis=-1)


def _draw(scenario: Scenario, rng: np.random.Generator, batch: int) -> IntArray:
    free = _free_cells(scenario)
    ids = np.empty((batch, scenario.n_targets), dtype=np.int64)
    for b in range(batch):
        ids[b] = free[rng.choice(free.size, size=scenario.n_targets, replace=False)]
    return _cells(ids, scenario.width)


def _draw_at_once(scenario: Scenario, rng: np.random.Generator, batch: int) -> IntArray:
    """Sparse layouts (m² <= free cells, so most draws have no repeat): m cells with replacement per
    layout, drawn again for the layouts that repeat one; that leaves every ordered choice of distinct
    cells equally likely. Dense ones: the first m of a random order of the free cells."""
    free, m = _free_cells(scenario), scenario.n_targets
    if m * m > free.size:
        picks = rng.random((batch, free.size)).argsort(axis=1)[:, :m]
    else:
        picks = rng.integers(0, free.size, size=(batch, m))
        redraw = np.arange(batch)
        while redraw.size:
            ordered = np.sort(picks[redraw], axis=1)
            redraw = redraw[(ordered[:, 1:] == ordered[:, :-1]).any(axis=1)]
            picks[redraw] = rng.integers(0, free.size, size=(redraw.size, m))
    return _cells(free[picks], scenario.width)


def fixed_layout(scenario: Scenario) -> IntArray:
    """The scenario's own layout, shape (m, 2): the explicit list, or the one drawn from its seed."""
    if scenario.layout == "explicit":
        return np.array(scenario.targets, dtype=np.int64).reshape(-1, 2)
    return draw_targets(scenario, np.random.default_rng(scenario.seed), 1)[0]

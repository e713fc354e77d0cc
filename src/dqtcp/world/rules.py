"""The rules of the world, written plainly: moves with blocking, sensing, coverage degree, rewards, energy.

Each function is the formula docs/semantics.md states, over arrays whose last axes are the UAVs (n, 2) or
targets (m, 2) and whose leading axes are any batch. :mod:`dqtcp.world.kernels` computes the same numbers
faster for large batches (each kernel is checked against these, bit for bit), and
:class:`dqtcp.world.engine.World` steps a batch of environments with them.
"""

from __future__ import annotations

import fractions
import math

import numpy as np
from numpy.typing import NDArray

from dqtcp.world.scenario import Scenario

ACTIONS = ("up", "down", "left", "right", "scan", "stay")
"""Action names, in the paper's order; an action is its index here."""
UP, DOWN, LEFT, RIGHT, SCAN, STAY = range(6)
N_ACTIONS = len(ACTIONS)
MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [0, 0], [0, 0]], dtype=np.int64)
"""Cell offset (dx, dy) of each action; up is y + 1."""

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def radius_sq_cells(radius: float) -> int:
    """The largest squared integer distance d2 with d2 <= radius ** 2 in exact arithmetic, so coverage is
    an integer compare that no rounding can tip: with R = math.sqrt(13), a float a little below the true
    root, a target at squared distance 13 is out of range. Capped at 2 ** 62, beyond any grid's reach."""
    return min(math.floor(fractions.Fraction(radius) ** 2), 2**62)


def move(
    pos: IntArray, actions: IntArray, width: int, height: int, no_fly: BoolArray | None = None
) -> tuple[IntArray, BoolArray]:
    """Apply simultaneous moves with blocking; return the new cells and which moves were blocked.

    A move is blocked when its destination lies outside the grid or in a no-fly cell (``no_fly``, a
    (W, H) mask), is a cell another UAV holds now, or is the destination of another UAV's move this
    step. So no two UAVs share a cell and none swap.
    """
    moving, ok, x, y = open_moves(pos, actions, width, height, no_fly)
    n = pos.shape[-2]
    if n > 1:
        here = pos[..., 0] + width * pos[..., 1]
        there = np.where(ok, x + width * y, -1)
        onto_held = (there[..., :, None] == here[..., None, :]).any(-1)
        shared = (there[..., :, None] == there[..., None, :]) & ~np.eye(n, dtype=bool)
        ok &= ~(onto_held | shared.any(-1))
    new_pos = pos + MOVES[np.where(ok, actions, SCAN)]  # a blocked or still UAV keeps its cell
    return new_pos, moving & ~ok


def open_moves(
    pos: IntArray, actions: IntArray, width: int, height: int, no_fly: BoolArray | None = None
) -> tuple[BoolArray, BoolArray, IntArray, IntArray]:
    """Which UAVs move, which of those moves stay in the grid and out of no-fly cells (before any conflict
    with another UAV), and the destination's x and y."""
    dest = pos + MOVES[actions]
    moving = actions < SCAN
    x, y = dest[..., 0], dest[..., 1]
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    if no_fly is not None:
        inside &= ~no_fly[np.clip(x, 0, width - 1), np.clip(y, 0, height - 1)]
    return moving, moving & inside, x, y


def sensed(pos: IntArray, sensing: BoolArray, targets: IntArray, radius_sq: int) -> tuple[BoolArray, IntArray]:
    """Which UAV covers which target, (..., n, m): it senses and the target lies within its radius (an
    exact integer compare of squared distances); and each target's coverage degree, (..., m)."""
    diff = pos[..., :, None, :] - targets[..., None, :, :]
    covers = ((diff * diff).sum(-1) <= radius_sq) & sensing[..., :, None]
    return covers, covers.sum(-2)


def target_rewards(degree: IntArray, scenario: Scenario) -> FloatArray:
    """Reward of each target given its coverage degree: k-covered, partly covered, or uncovered."""
    return np.where(
        degree >= scenario.k,
        scenario.reward_k,
        np.where(degree >= 1, scenario.reward_partial, scenario.penalty_uncovered),
    )


def sensing_mask(actions: IntArray, scenario: Scenario) -> BoolArray:
    """Which UAVs sense this step: those that scan, or all of them with ``sensing = 'always'``."""
    if scenario.sensing == "always":
        return np.ones(actions.shape, dtype=bool)
    return actions == SCAN


def charger_mask(scenario: Scenario) -> BoolArray:
    """(W, H) mask of the charging cells."""
    mask = np.zeros((scenario.width, scenario.height), dtype=bool)
    for x, y in scenario.charger_cells:
        mask[x, y] = True
    return mask


def action_energy(actions: IntArray, on_charger: BoolArray, scenario: Scenario) -> FloatArray:
    """Energy each action costs: a move, hovering, or a scan; staying on a charging cell is landing,
    which costs nothing. (Counted with or without batteries, so any policy's energy can be compared.)"""
    costs = np.array([scenario.cost_move] * 4 + [scenario.cost_scan, scenario.cost_stay])
    return np.where(on_charger & (actions == STAY), 0.0, costs[actions])

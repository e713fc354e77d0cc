"""Fast paths of the rules in :mod:`dqtcp.world.rules`: the same numbers, computed faster for large batches.

numpy's loops over a short axis (a UAV's two coordinates, the n UAVs, the m targets) cost several times
more per element than whole slices, so large batches are worked UAV-first, as planes that run along the
batch; and many UAVs find conflicts by sorting instead of comparing every pair. Small inputs go to the
plain rules. tests/test_engine.py checks every path against the rules, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.world import rules
from dqtcp.world.rules import MOVES, SCAN, BoolArray, IntArray

PAIRWISE_UP_TO = 16
"""Up to this many UAVs, conflicts are found by comparing every pair (fastest for small n)."""

SLICES_FROM = 4096
"""From this many entries on, the step works in slices along short axes (a UAV's two coordinates, the
n UAVs, the m targets) instead of reducing over them: numpy's loops over a short axis cost several
times more per element than whole slices, while below this the fewer calls of one reduction are
cheaper. Both ways give the same numbers (tests/test_engine.py checks them against the plain formulas)."""

SHORT_AXIS = 16
"""The longest axis :func:`count` sums slice by slice."""


def move(
    pos: IntArray, actions: IntArray, width: int, height: int, no_fly: BoolArray | None = None
) -> tuple[IntArray, BoolArray]:
    """:func:`dqtcp.world.rules.move`, the same numbers."""
    n = pos.shape[-2]
    if n == 1 or (n <= PAIRWISE_UP_TO and actions.size * n < SLICES_FROM):
        return rules.move(pos, actions, width, height, no_fly)
    moving, ok, x, y = rules.open_moves(pos, actions, width, height, no_fly)
    here = pos[..., 0] + width * pos[..., 1]
    there = np.where(ok, x + width * y, -1)
    if n <= PAIRWISE_UP_TO:
        # Many environments: UAV-first (n, ...) planes, so each of the n compares runs along the batch.
        here_first, there_first = _first(here).copy(), _first(there).copy()
        clash_first = np.zeros(there_first.shape, dtype=bool)
        for o in range(n):
            clash_first |= there_first == here_first[o]
            same = there_first == there_first[o]
            same[o] = False
            clash_first |= same
        clash = _last(clash_first)
    else:
        # Many UAVs: sort-based membership, O(n log n) per environment instead of n^2 pairs.
        offset = (np.arange(here.shape[0]) * (width * height))[:, None]
        moving_to = np.where(ok, there + offset, -1)
        targets, counts = np.unique(moving_to[ok], return_counts=True)
        clash = np.isin(moving_to, here + offset) | np.isin(moving_to, targets[counts > 1])
    ok &= ~clash  # onto a cell held now, or onto another move's destination
    new_pos = pos + MOVES[np.where(ok, actions, SCAN)]  # a blocked or still UAV keeps its cell
    return new_pos, moving & ~ok


def _first(a: NDArray[Any]) -> NDArray[Any]:
    """A view of ``a`` with its last axis first."""
    return a.transpose(a.ndim - 1, *range(a.ndim - 1))


def _last(a: NDArray[Any]) -> NDArray[Any]:
    """A view of ``a`` with its first axis last (undoes :func:`_first`)."""
    return a.transpose(*range(1, a.ndim), 0)


def coverage(pos: IntArray, sensing: BoolArray, targets: IntArray, radius_sq: int) -> BoolArray:
    """covers[..., i, j]: UAV i senses and target j lies within its radius (shape (..., n, m))."""
    return sensed(pos, sensing, targets, radius_sq)[0]


def sensed(pos: IntArray, sensing: BoolArray, targets: IntArray, radius_sq: int) -> tuple[BoolArray, IntArray]:
    """:func:`dqtcp.world.rules.sensed`, the same numbers. Large batches are worked UAV-first, as (n, m, ...)
    planes whose every operation runs along the batch; their covers come back as a transposed view."""
    n, m = pos.shape[-2], targets.shape[-2]
    if pos.size * m < SLICES_FROM:
        return rules.sensed(pos, sensing, targets, radius_sq)
    # Cells in [0, 2 ** 15) keep every squared distance within int32: half the memory to stream through.
    small = min(int(pos.min()), int(targets.min())) >= 0 and max(int(pos.max()), int(targets.max())) < 2**15
    exact = np.int32 if small else np.int64
    squared: NDArray[Any] = np.zeros((n, m, *np.broadcast_shapes(pos.shape[:-2], targets.shape[:-2])), dtype=exact)
    for axis in (0, 1):
        uavs: NDArray[Any] = _first(pos[..., axis]).astype(exact, order="C")  # (n, ...), contiguous along the batch
        cells: NDArray[Any] = _first(targets[..., axis]).astype(exact, order="C")  # (m, ...)
        offset: NDArray[Any] = uavs[:, None] - cells[None]
        squared += np.multiply(offset, offset, out=offset)
    planes = (squared <= radius_sq) & _first(sensing).copy()[:, None]
    return _last(_last(planes)), np.ascontiguousarray(_last(count(planes, 0)))


def count(mask: BoolArray, axis: int) -> IntArray:
    """How many entries of ``mask`` are true along ``axis``, as int64."""
    length = mask.shape[axis]
    if mask.size < SLICES_FROM or not 2 <= length <= SHORT_AXIS:
        return mask.sum(axis)
    lead: tuple[Any, ...] = (slice(None),) * (axis % mask.ndim)
    total = mask[(*lead, 0)].astype(np.int64)
    for i in range(1, length):
        total += mask[(*lead, i)]
    return total

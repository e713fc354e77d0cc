"""The agents' observation: one float32 vector per UAV, shared by every environment and the trainer.

Layout of the vector of UAV i (version 1; any change bumps the environments' version):

=========================  =====  =====================================================
part                       size   value
=========================  =====  =====================================================
own cell                   2      x / (W - 1), y / (H - 1), in [0, 1]
other UAVs (index order)   2(n-1) (x_o - x_i) / (W - 1), (y_o - y_i) / (H - 1), in [-1, 1]
each target j              4m     (x_j - x_i) / (W - 1), (y_j - y_i) / (H - 1), in [-1, 1];
                                  1 if target j lies within R of UAV i, else 0;
                                  c_j / n, its coverage degree at the last step, in [0, 1]
energy (with a battery)    3      own battery / capacity, in [0, 1]; offset to the nearest
                                  charging cell, (dx / (W - 1), dy / (H - 1)), in [-1, 1]
time left                  1      (max_steps - t) / max_steps, in [0, 1]
=========================  =====  =====================================================

With ``scenario.observe_nearest = K > 0`` the other UAVs and the targets are only the K nearest of each
(fewer where there are fewer), nearest first by squared distance, ties by index: the parts keep their
features, so a set network reads them alike, and the vector has 2 + 2 min(K, n - 1) + 4 min(K, m) (+ 3)
+ 1 entries. For teams of hundreds this keeps the observation at n K per environment instead of n²,
and finding them takes time in about n K too: large sets are searched ring by ring around each UAV.

With ``scenario.observation = "grid"`` each UAV sees instead GRID_CHANNELS planes of W x H cells, all
in [0, 1]: its own cell, the other UAVs, the targets, each target's coverage degree / n, the cells its
sensor reaches, and the time left (a constant plane); with a battery also the charging cells and its
own battery level (a plane), and the no-fly cells where there are any. A convolutional Q-network reads them.

Offsets rather than absolute target cells make the code of "where to go" the same wherever the layout
lies, and the in-range flag gives the agent its sensor's footprint, so what a scan would earn is a
simple function of the input. Everything is a function of the cells, the degrees and the time, so the
problem stays Markov. Time left is part of the state, so the time limit is part of the MDP and the last
step needs no bootstrap.
"""

from __future__ import annotations

import dataclasses
import functools
import weakref
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dqtcp.world.engine import World, WorldView
from dqtcp.world.scenario import Scenario
from dqtcp.world.table import Transitions

TARGET_FEATURES = 4
"""Features per target: its offset (x, y), the in-range flag and the coverage degree / n."""


@dataclasses.dataclass(frozen=True)
class VectorLayout:
    """Where each part of the vector observation lies (the table above): the one place that knows, so
    the environments, policies, symmetries and networks read parts by name, not by index arithmetic."""

    own: slice
    """The UAV's cell (x, y) in [0, 1]."""
    others: slice
    """The other UAVs' offsets, (x, y) pairs in index order."""
    targets: slice
    """TARGET_FEATURES per target, in the scenario's order."""
    battery: int | None
    """The battery level's column (None without a battery); the charger offset's pair follows it."""
    time: int
    """The time-left column (the last)."""
    size: int
    n_targets: int

    @classmethod
    def of(cls, scenario: Scenario) -> VectorLayout:
        shown_uavs, shown_targets = shown(scenario)
        others = 2 * shown_uavs
        targets = slice(2 + others, 2 + others + TARGET_FEATURES * shown_targets)
        battery = targets.stop if scenario.energy else None
        time = targets.stop + 3 * scenario.energy
        return cls(slice(0, 2), slice(2, 2 + others), targets, battery, time, time + 1, shown_targets)

    @property
    def charger(self) -> slice | None:
        """The offset (x, y) to the nearest charging cell (None without a battery)."""
        return None if self.battery is None else slice(self.battery + 1, self.battery + 3)

    def per_target(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The targets' features of observations (..., D) as (..., m, TARGET_FEATURES)."""
        return obs[..., self.targets].reshape(*obs.shape[:-1], self.n_targets, TARGET_FEATURES)

    def coordinate_pairs(self) -> list[int]:
        """The first column of every (x, y) pair: own cell, other UAVs, targets and charger offsets."""
        pairs = [self.own.start, *range(self.others.start, self.others.stop, 2)]
        pairs += list(range(self.targets.start, self.targets.stop, TARGET_FEATURES))
        return pairs if self.charger is None else [*pairs, self.charger.start]


def shown(scenario: Scenario) -> tuple[int, int]:
    """How many other UAVs and targets one UAV's vector observation holds."""
    others, targets = scenario.n_uavs - 1, scenario.n_targets
    if scenario.observe_nearest:
        return min(scenario.observe_nearest, others), min(scenario.observe_nearest, targets)
    return others, targets


def obs_size(scenario: Scenario) -> int:
    """Length of one UAV's observation vector."""
    return VectorLayout.of(scenario).size


GRID_CHANNELS = 6
"""Planes every grid observation has; energy and no-fly planes come after them."""


def grid_channels(scenario: Scenario) -> int:
    """Planes of the grid observation: the six, plus chargers and battery, plus no-fly cells."""
    return GRID_CHANNELS + 2 * scenario.energy + (scenario.no_fly_mask is not None)


def target_slice(scenario: Scenario) -> tuple[int, int]:
    """Where the targets' features start in the vector, and how many targets (4 features each)."""
    return VectorLayout.of(scenario).targets.start, scenario.n_targets


def obs_shape(scenario: Scenario) -> tuple[int, ...]:
    """Shape of one UAV's observation: (D,) for the vector, (channels, W, H) for the grid."""
    if scenario.observation == "grid":
        return (grid_channels(scenario), scenario.width, scenario.height)
    return (obs_size(scenario),)


def obs_bounds(scenario: Scenario) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Lower and upper bounds of the observation, for a Gymnasium Box."""
    if scenario.observation == "grid":
        shape = obs_shape(scenario)
        return np.zeros(shape, dtype=np.float32), np.ones(shape, dtype=np.float32)
    layout = VectorLayout.of(scenario)
    low = np.zeros(layout.size, dtype=np.float32)
    low[layout.others] = -1.0
    low[layout.targets] = np.tile(np.array([-1.0, -1.0, 0.0, 0.0], dtype=np.float32), layout.n_targets)
    if layout.charger is not None:
        low[layout.charger] = -1.0
    return low, np.ones(layout.size, dtype=np.float32)


class State(Protocol):
    """What a vector observation is made of: a :class:`World`, or a table of steps read like one."""

    @property
    def scenario(self) -> Scenario: ...
    @property
    def batch(self) -> int: ...
    @property
    def uav_pos(self) -> NDArray[np.int64]: ...
    @property
    def target_pos(self) -> NDArray[np.int64]: ...
    @property
    def degree(self) -> NDArray[np.int64]: ...
    @property
    def t(self) -> NDArray[np.int64]: ...
    @property
    def battery(self) -> NDArray[np.float64]: ...
    @property
    def radius_sq(self) -> int: ...


def observe(world: World) -> NDArray[np.float32]:
    """Observations of every UAV in every environment, shape (B, n, *obs_shape).

    Built in float32 from int32 cell offsets: every quotient is of small integers, and float32 division
    of those rounds exactly as float64 division followed by rounding to float32 does (53 >= 2 * 24 + 2
    bits), so this is bit for bit what the plain float64 formulas give (1.6x to 1.9x faster at B = 16384).
    A world of one that read its last step from a table (:meth:`World.transitions`) is observed from a
    table of the observations after each of those steps, built once per table by this same function.
    """
    if world.scenario.observation == "grid":
        return observe_grid(world)
    last = world.last_transition
    if last is not None:
        table, key = last
        if (
            world.uav_pos.tobytes() == table.uav_pos[key].tobytes()
            and world.degree.tobytes() == table.degree[key].tobytes()
            and world.target_pos.tobytes() == table.layout
        ):
            after = _TABLES.get(table)
            if after is None:
                after = _TABLES[table] = _After.of(table)
            return after.at(key, int(world.t[0]))
    return vector_observation(world)


@dataclasses.dataclass(frozen=True)
class _After:
    """The observations after every step of a table of steps, and the time left at each step.

    An entry's observation is a function of the UAV's cell after it and the degrees it leaves. Entries
    that sense nothing leave every degree at 0, so those ending in the same cell share one row: the
    table observes one entry per such cell and every entry that senses, not every entry (with random
    layouts, where each layout needs its own, a third of the work when the UAV scans)."""

    scenario: Scenario
    obs: NDArray[np.float32]
    """(rows, 1, D) the distinct observations, each at the table's step (the time is set by :meth:`at`)."""
    row: NDArray[np.intp]
    """(entries,) each entry's row of ``obs``."""
    time: int
    left: NDArray[np.float32]

    @classmethod
    def of(cls, table: Transitions) -> _After:
        sc = table.scenario
        sensing = table.flags[:, 0]
        quiet, loud = np.flatnonzero(~sensing), np.flatnonzero(sensing)
        cell = table.uav_pos[quiet, 0, 0] + sc.width * table.uav_pos[quiet, 0, 1]
        _, first, same = np.unique(cell, return_index=True, return_inverse=True)
        row = np.empty(table.batch, dtype=np.intp)
        row[quiet], row[loud] = same, len(first) + np.arange(len(loud))
        pick = np.concatenate([quiet[first], loud])
        rows = _Rows(
            sc,
            table.uav_pos[pick],
            table.target_pos[pick],
            table.degree[pick],
            table.t[pick],
            table.battery[pick],
            table.radius_sq,
        )
        time = VectorLayout.of(sc).time
        return cls(sc, vector_observation(rows), row, time, time_left(sc, np.arange(sc.max_steps + 1)))

    def at(self, key: int, t: int) -> NDArray[np.float32]:
        """The observation after entry ``key`` at step ``t``."""
        row = int(self.row[key])
        out = self.obs[row : row + 1].copy()
        out[0, 0, self.time] = self.left[t] if t < len(self.left) else time_left(self.scenario, np.array([t]))[0]
        return out


@dataclasses.dataclass(frozen=True)
class _Rows:
    """States to observe, read like a World (:class:`State`): the entries of a table of steps that
    stand for all the others."""

    scenario: Scenario
    uav_pos: NDArray[np.int64]
    target_pos: NDArray[np.int64]
    degree: NDArray[np.int64]
    t: NDArray[np.int64]
    battery: NDArray[np.float64]
    radius_sq: int

    @property
    def batch(self) -> int:
        return len(self.uav_pos)


_TABLES: weakref.WeakKeyDictionary[Transitions, _After] = weakref.WeakKeyDictionary()
"""What a world of one observes after each step of its table of steps, built once per table."""


def vector_observation(world: State) -> NDArray[np.float32]:
    """The vector observations (B, n, D) of every UAV of ``world``, computed (the table above)."""
    sc = world.scenario
    b, n = world.batch, sc.n_uavs
    layout = VectorLayout.of(sc)
    scale = np.array([sc.width - 1, sc.height - 1], dtype=np.float32)
    out = np.empty((b, n, layout.size), dtype=np.float32)
    if sc.observe_nearest:
        np.divide(world.uav_pos.astype(np.int32), scale, out=out[..., layout.own], dtype=np.float32)
        _nearest_parts(world, layout, scale, out)
    else:
        _full_parts(world, layout, scale, out)
    if layout.battery is not None and layout.charger is not None:
        out[..., layout.battery] = world.battery / sc.battery
        out[..., layout.charger] = nearest_charger(world) / scale.astype(np.float64)
    out[..., layout.time] = time_left(sc, world.t)[:, None]
    return out


def time_left(scenario: Scenario, t: NDArray[np.int64]) -> NDArray[np.float32]:
    """(max_steps - t) / max_steps, the last feature, in float32."""
    return (scenario.max_steps - t).astype(np.float32) / np.float32(scenario.max_steps)


@functools.cache
def _others(n: int) -> NDArray[np.intp]:
    """(n, n - 1): row i lists the other UAVs in index order, the order of the ``others`` part."""
    return np.array([[o for o in range(n) if o != i] for i in range(n)], dtype=np.intp).reshape(n, n - 1)


def _full_parts(world: State, layout: VectorLayout, scale: NDArray[np.float32], out: NDArray[np.float32]) -> None:
    """Write the own cell, every other UAV and every target of every UAV into ``out`` (B, n, D).

    One axis at a time: x and y as (B, n) and (B, n, m) planes, since numpy's loops over a trailing axis
    of two cost several times more per element than whole planes (the observation 2.5x to 2.9x faster
    than with (B, n, m, 2) offsets at B = 16384, for n = 1 and n = 4)."""
    sc = world.scenario
    b, n = world.batch, sc.n_uavs
    others = _others(n)
    shown_others = out[..., layout.others].reshape(b, n, n - 1, 2)
    per_target = layout.per_target(out)  # a view into out
    squared = np.zeros(per_target.shape[:-1], dtype=np.int32)
    for axis in (0, 1):
        here = world.uav_pos[..., axis].astype(np.int32)
        np.divide(here, scale[axis], out=out[..., layout.own.start + axis], dtype=np.float32)
        if n > 1:
            np.divide(here[:, others] - here[:, :, None], scale[axis], out=shown_others[..., axis], dtype=np.float32)
        offset = world.target_pos[:, None, :, axis].astype(np.int32) - here[:, :, None]  # (B, n, m)
        np.divide(offset, scale[axis], out=per_target[..., axis], dtype=np.float32)
        squared += offset * offset
    per_target[..., 2] = squared <= world.radius_sq
    per_target[..., 3] = (world.degree.astype(np.float32) / np.float32(n))[:, None, :]


NEAREST_BLOCK = 1 << 22
"""Pairs (UAV, other UAV or target) the nearest observation ranks at once: it works through the batch in
blocks of environments, so its scratch arrays stay at about 100 MB however large the team."""


RINGS_BELOW = 2.0
"""The nearest are searched ring by ring (:func:`_nearest_in_rings`) where the first rings to look in
hold fewer cells than this many times the set's size; elsewhere ranking the whole set is as cheap
(measured at n = 64 to 1024 on grids of about 4n cells)."""


@functools.lru_cache(maxsize=16)
def _rings(width: int, height: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Every cell offset on a width x height grid nearest first: the offsets (P, 2), the rank of each
    one's squared length among the distinct lengths (P,), and where each ring of equal length ends."""
    dx, dy = np.meshgrid(np.arange(1 - width, width), np.arange(1 - height, height), indexing="ij")
    offsets = np.stack([dx.ravel(), dy.ravel()], axis=-1)
    squared = (offsets * offsets).sum(-1)
    order = np.argsort(squared, kind="stable")
    lengths, rank = np.unique(squared[order], return_inverse=True)
    ends = np.r_[np.flatnonzero(np.diff(lengths[rank])) + 1, len(order)]
    return offsets[order], rank.astype(np.int64), ends


def _whole_rings(ends: NDArray[np.int64], offsets: int) -> int:
    """The fewest offsets, in whole rings, that hold at least ``offsets`` (all of them if none do)."""
    return int(ends[min(int(np.searchsorted(ends, offsets)), len(ends) - 1)])


def _first_rings(k: int, items: int, grid: tuple[int, int], skip_own_cell: bool) -> int:
    """How many offsets the ring search looks in first: whole rings holding about 2k items on average."""
    _, _, ends = _rings(*grid)
    return _whole_rings(ends, int(skip_own_cell) + int(np.ceil(2 * k * grid[0] * grid[1] / max(items, 1))))


def _nearest_in_rings(
    seekers: NDArray[np.int32], items: NDArray[np.int32], k: int, grid: tuple[int, int], skip_own_cell: bool
) -> NDArray[np.int64] | None:
    """Indices (c, n, k) of the ``k`` items (c, M, 2) nearest each seeker (c, n, 2), nearest first,
    ties by index, as :func:`_nearest` ranks them; None where two items share a cell.

    Each item is written into a grid of who holds each cell (padded, so no look leaves it), and each
    seeker looks in the cells around it ring by ring, whole rings of equal squared distance: about
    2k / density cells at first, twice as many for the seekers that found fewer than k. The work is
    about n k per environment at a given density, not n M. ``skip_own_cell``: the seeker is one of the
    items (a UAV among the UAVs) and is never its own nearest.
    """
    c, n, m = seekers.shape[0], seekers.shape[1], items.shape[1]
    width, height = grid
    tall, area = 3 * height - 2, (3 * width - 2) * (3 * height - 2)  # W - 1 cells of padding on each side
    offsets, rank, ends = _rings(width, height)
    # A key is ring * m + item, so sorting keys sorts by (distance, index) and key % m is the item.
    # Empty cells hold `empty`, above every key; the keys fit 32 bits but on huge grids.
    empty = (int(rank[-1]) + 1) * m
    dtype = np.int32 if 2 * empty < NARROW_KEYS_BELOW else np.int64

    def padded(cells: NDArray[np.int32]) -> NDArray[np.int64]:
        """Where each (c, ..., 2) cell lies in the padded grids, one after another."""
        return np.arange(c)[:, None] * area + (cells[..., 0] + width - 1) * tall + (cells[..., 1] + height - 1)

    holder = np.full(c * area, empty, dtype=dtype)
    cells = padded(items)
    holder[cells] = np.arange(m)
    if not (holder[cells] == np.arange(m)).all():
        return None
    flat = offsets[:, 0] * tall + offsets[:, 1]
    ring_keys = (rank * m).astype(dtype)
    first = int(skip_own_cell)  # offset (0, 0) comes first
    looked = _first_rings(k, m, grid, skip_own_cell)
    here = padded(seekers).ravel()
    out = np.empty((c * n, k), dtype=np.int64)
    rows = np.arange(c * n)
    while rows.size:
        held = holder[here[rows, None] + flat[first:looked]]
        done = ((held < m).sum(1) >= k) | (looked == len(offsets))
        out[rows[done]] = _smallest(held[done] + ring_keys[first:looked], k, m)
        rows = rows[~done]
        looked = _whole_rings(ends, 2 * looked)
    return out.reshape(c, n, k)


def _nearest_of(
    seekers: NDArray[np.int32], items: NDArray[np.int32], k: int, grid: tuple[int, int], others: bool
) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
    """The ``k`` nearest items of each seeker and their offsets (c, n, k, 2) from it; ``others``: the
    items are the seekers themselves, each never its own nearest."""
    rings = _first_rings(k, items.shape[1], grid, others) < RINGS_BELOW * items.shape[1]
    near = _nearest_in_rings(seekers, items, k, grid, others) if rings else None
    if near is None:
        diff = items[:, None, :, :] - seekers[:, :, None, :]  # diff[b, i, j] = item j - seeker i
        near = _nearest(diff, k, skip_diagonal=others)
        return near, np.take_along_axis(diff, near[..., None], axis=2)
    chosen = np.take_along_axis(items[:, None, :, :], near[..., None], axis=2)
    return near, chosen - seekers[:, :, None, :]


def _nearest_parts(world: State, layout: VectorLayout, scale: NDArray[np.float32], out: NDArray[np.float32]) -> None:
    """Write the K nearest other UAVs and targets of every UAV into ``out`` (B, n, D)."""
    sc = world.scenario
    b, n, m = world.batch, sc.n_uavs, sc.n_targets
    shown_uavs, shown_targets = shown(sc)
    pos = world.uav_pos.astype(np.int32)
    targets = world.target_pos.astype(np.int32)
    degree = world.degree.astype(np.float32) / np.float32(n)
    grid = (sc.width, sc.height)
    block = max(1, NEAREST_BLOCK // (n * max(n, m)))
    for start in range(0, b, block):
        part = slice(start, min(b, start + block))
        here = pos[part]
        c = len(here)
        if shown_uavs:
            _, rel = _nearest_of(here, here, shown_uavs, grid, others=True)
            np.divide(rel, scale, out=out[part][..., layout.others].reshape(c, n, shown_uavs, 2), dtype=np.float32)
        near, chosen = _nearest_of(here, targets[part], shown_targets, grid, others=False)  # (c, n, K), (c, n, K, 2)
        per_target = layout.per_target(out[part])  # a view into out
        np.divide(chosen, scale, out=per_target[..., 0:2], dtype=np.float32)
        per_target[..., 2] = np.einsum("...i,...i->...", chosen, chosen) <= world.radius_sq
        per_target[..., 3] = np.take_along_axis(np.broadcast_to(degree[part][:, None, :], (c, n, m)), near, axis=2)


NARROW_KEYS_BELOW = int(np.iinfo(np.int32).max)
"""Keys of the nearest search (both ways) below this are 32-bit, faster to partition than 64-bit ones."""


def _nearest(offsets: NDArray[np.int32], k: int, skip_diagonal: bool = False) -> NDArray[np.int64]:
    """Indices of the ``k`` smallest squared offsets (…, j, 2) along j, nearest first, ties by index j
    (``skip_diagonal``: never j = i, the UAV itself, for (c, i, j, 2) offsets).

    A key is squared * count + j: distinct, ordered by (distance, index), and key % count is j, so the
    k smallest keys are a partition and a sort of k away, with no index arrays to carry.
    """
    squared = np.einsum("...i,...i->...", offsets, offsets)
    count = squared.shape[-1]
    top = (int(squared.max()) + 2) * count if squared.size else 0
    dtype = np.int32 if top < NARROW_KEYS_BELOW else np.int64
    keys = squared.astype(dtype) * dtype(count) + np.arange(count, dtype=dtype)
    if skip_diagonal:
        keys[:, np.arange(count), np.arange(count)] = np.iinfo(dtype).max
    return _smallest(keys, k, count)


def _smallest(keys: NDArray[np.integer], k: int, count: int) -> NDArray[np.int64]:
    """The items (key % count) of the ``k`` smallest (distance, index) keys along the last axis, nearest
    first; ``keys`` is scratch."""
    nearest = np.partition(keys, k - 1, axis=-1)[..., :k] if k < keys.shape[-1] else keys
    nearest.sort(axis=-1)
    return (nearest % count).astype(np.int64)


def nearest_charger(world: State) -> NDArray[np.int64]:
    """Offset (B, n, 2) from each UAV to its nearest charging cell (Manhattan distance, first on ties)."""
    chargers = np.array(world.scenario.charger_cells, dtype=np.int64)  # (c, 2)
    diff = chargers[None, None, :, :] - world.uav_pos[:, :, None, :]  # (B, n, c, 2)
    nearest = np.abs(diff).sum(-1).argmin(-1)
    return np.take_along_axis(diff, nearest[..., None, None], axis=2)[:, :, 0]


def observe_grid(world: World) -> NDArray[np.float32]:
    """The grid observation of every UAV, shape (B, n, GRID_CHANNELS, W, H)."""
    sc = world.scenario
    b, n = world.batch, sc.n_uavs
    out = np.zeros((b, n, grid_channels(sc), sc.width, sc.height), dtype=np.float32)
    bi, ui = np.arange(b)[:, None], np.arange(n)[None, :]
    x, y = world.uav_pos[..., 0], world.uav_pos[..., 1]
    out[bi, ui, 0, x, y] = 1.0
    everyone = np.zeros((b, sc.width, sc.height), dtype=np.float32)
    everyone[bi, x, y] = 1.0
    out[:, :, 1] = everyone[:, None] - out[:, :, 0]
    tx, ty = world.target_pos[..., 0], world.target_pos[..., 1]
    targets = np.zeros((b, sc.width, sc.height), dtype=np.float32)
    targets[bi, tx, ty] = 1.0
    degree = np.zeros((b, sc.width, sc.height), dtype=np.float32)
    degree[bi, tx, ty] = world.degree / n
    out[:, :, 2] = targets[:, None]
    out[:, :, 3] = degree[:, None]
    gx = np.arange(sc.width)[None, None, :, None] - x[..., None, None]
    gy = np.arange(sc.height)[None, None, None, :] - y[..., None, None]
    out[:, :, 4] = gx * gx + gy * gy <= world.radius_sq
    out[:, :, 5] = ((sc.max_steps - world.t) / sc.max_steps)[:, None, None, None]
    extra = GRID_CHANNELS
    if sc.energy:
        for x_c, y_c in sc.charger_cells:
            out[:, :, extra, x_c, y_c] = 1.0
        out[:, :, extra + 1] = (world.battery / sc.battery)[..., None, None]
        extra += 2
    if sc.no_fly_mask is not None:
        out[:, :, extra] = sc.no_fly_mask
    return out


def decode(
    obs: NDArray[np.float32], scenario: Scenario
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Recover from observations (B, n, ...) each UAV's cell (B, n, 2), the target cells (B, m, 2) and
    the fraction of the episode left (B,): what a hand-written policy needs, read from the one layout.
    (From the grid, targets come in cell order rather than the scenario's.)"""
    if scenario.observe_nearest:
        raise ValueError(
            "an observation of the nearest UAVs and targets does not hold the whole layout; give a hand-written "
            "policy the world's view beside it: policy.act(obs, world.view())"
        )
    if scenario.observation == "grid":
        b, n = obs.shape[:2]
        flat_own = obs[:, :, 0].reshape(b, n, -1).argmax(-1)
        own = np.stack([flat_own // scenario.height, flat_own % scenario.height], axis=-1).astype(np.int64)
        cells = np.argsort(-obs[:, 0, 2].reshape(b, -1), axis=-1, kind="stable")[:, : scenario.n_targets]
        cells = np.sort(cells, axis=-1)
        targets = np.stack([cells // scenario.height, cells % scenario.height], axis=-1).astype(np.int64)
        return own, targets, obs[:, 0, 5, 0, 0].astype(np.float64)
    layout = VectorLayout.of(scenario)
    scale = np.array([scenario.width - 1, scenario.height - 1], dtype=np.float64)
    own = np.rint(obs[..., layout.own] * scale).astype(np.int64)
    per_target = layout.per_target(obs[:, 0])
    targets = own[:, 0, None, :] + np.rint(per_target[..., 0:2] * scale).astype(np.int64)
    return own, targets, obs[:, 0, layout.time].astype(np.float64)


def decode_battery(obs: NDArray[np.float32], scenario: Scenario) -> NDArray[np.float64]:
    """Each UAV's battery as a share of its capacity (B, n), read from its observation."""
    if scenario.observation == "grid":
        return obs[:, :, GRID_CHANNELS + 1, 0, 0].astype(np.float64)
    battery = VectorLayout.of(scenario).battery
    if battery is None:
        raise ValueError("the scenario has no battery")
    return obs[:, :, battery].astype(np.float64)


def view_of(obs: NDArray[np.float32], scenario: Scenario) -> WorldView:
    """The view of the world a batch of observations holds, for callers that have the observations alone
    (``policy.act(obs)``): the cells, the step from the time left, the batteries from their shares. The
    engine's own :meth:`~dqtcp.world.engine.World.view` is exact and also reads observations of the
    nearest UAVs and targets, which do not hold the whole layout."""
    own, targets, left = decode(obs, scenario)
    t = np.clip(np.rint((1.0 - left) * scenario.max_steps), 0, scenario.max_steps).astype(np.int64)
    battery = decode_battery(obs, scenario) * scenario.battery if scenario.energy else np.zeros(own.shape[:2])
    return WorldView(scenario, own, targets, t, battery)

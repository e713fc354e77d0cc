"""The table of every step one UAV can take on one layout, which a world of one environment reads its steps from.

One environment at a time, the engine's step makes some ninety numpy calls on arrays of one, each a few
microseconds; read from a table built by the engine's own step over every (cell, action), a step makes a
dozen, with the same numbers bit for bit (tests/test_engine.py checks it). The observation reads the
same table. A new layout steps again only the entries that sense: the others end alike on any layout.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dqtcp.world.rules import N_ACTIONS, BoolArray, FloatArray, IntArray, sensing_mask
from dqtcp.world.scenario import Scenario

TABLE_ENTRIES = 1 << 18
"""The most (cell, action, target) entries a table of steps holds: 12,000 for 20 x 20 cells and 5
targets; at the cap (90 x 90 with 5 targets) building the tables peaks at about 35 MB in 0.1 s."""

TABLE_PAYS_BELOW = 150
"""With random layouts every episode's layout re-steps the entries that sense (:func:`resteps`: W H when a UAV
senses by scanning, all W H 6 when it always senses). One environment at a time, with 30 steps, tables
were 1.1x faster at 137 such entries per step (64 x 64, scanning), 0.9x at 193 (76 x 76), and 1.5x at
157 (28 x 28, always sensing: a sensing entry costs less than the cells its layout observes again);
benchmarks/results/table_crossover.md. Tables are built up to this many."""


def resteps(scenario: Scenario) -> int:
    """The entries a new layout's table steps again: every (cell, action) whose action senses."""
    return scenario.width * scenario.height * int(sensing_mask(np.arange(N_ACTIONS), scenario).sum())


def tabulates(scenario: Scenario) -> bool:
    """Whether a batch of one reads its steps from a table of the engine's own step (:class:`Transitions`).

    One UAV without a battery: a step is then a function of the cell and the action on a given layout,
    so a table over every (cell, action) holds every step the UAV can take. With random layouts only
    while a new layout's entries to step again are few beside the steps of an episode that read them."""
    cells = scenario.width * scenario.height
    if scenario.n_uavs != 1 or scenario.energy or cells * N_ACTIONS * max(scenario.n_targets, 1) > TABLE_ENTRIES:
        return False
    return scenario.layout != "random" or resteps(scenario) <= TABLE_PAYS_BELOW * scenario.max_steps


@dataclasses.dataclass(frozen=True, eq=False)
class Transitions:
    """Every step one UAV can take on one layout, from the engine's step run once over every (cell,
    action) pair (``World.transitions`` builds it): entry (x + W y) * N_ACTIONS + action holds the state after that step and its result.
    It reads like a World after the step (``uav_pos``, ``target_pos``, ``degree``), so the
    observation can tabulate from it too."""

    scenario: Scenario
    layout: bytes
    """The target cells (1, m, 2) it was built for, as bytes."""
    uav_pos: IntArray
    target_pos: IntArray
    degree: IntArray
    t: IntArray
    battery: FloatArray
    radius_sq: int
    floats: FloatArray
    """(E, 3) the step's team reward, the UAV's own reward and its energy."""
    flags: BoolArray
    """(E, 4) whether it sensed, was blocked, ended the episode by full coverage, and was lost."""
    shares: FloatArray
    """(E, 2) the k-coverage and 1-coverage after the step, as shares of the targets. A step reads its entry
    as Python numbers from these arrays; listing every entry as numbers when the table is built cost a third
    of the build, and a random layout's table is read only some 30 times of its W H N_ACTIONS entries."""

    @property
    def batch(self) -> int:
        return len(self.uav_pos)

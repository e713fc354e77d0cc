"""Baseline policies: the floors (random, scan in place) and the greedy placement heuristic.

They answer the same protocol as learned policies (:mod:`dqtcp.policies.protocol`), so evaluation
scores them the same way.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from dqtcp.policies.pilot import CACHED_LAYOUTS, Pilot, PlannedPilot, StepPilot
from dqtcp.policies.placement import best_placement, cover_matrix
from dqtcp.world import engine
from dqtcp.world.engine import WorldView
from dqtcp.world.observation import view_of
from dqtcp.world.scenario import Scenario


class RandomPolicy:
    """Uniformly random actions: the floor every learned policy must clear."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        return self.rng.integers(0, engine.N_ACTIONS, size=obs.shape[:2]).astype(np.int64)


class ScanInPlacePolicy:
    """Every UAV scans where it starts: the best policy that never moves, often a trap for learners."""

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        return np.full(obs.shape[:2], engine.SCAN, dtype=np.int64)


class PlacementPolicy:
    """The greedy heuristic: fly each UAV to a cell of the placement program's best static placement, then scan.

    UAVs are matched to placement cells by the shortest total Manhattan distance from their start
    cells. Each placement cell is then pulled to the cell nearest its UAV's start that still covers at
    least the same targets (no target loses coverage, and the trip is shorter). A pilot flies them
    there (:mod:`dqtcp.policies.pilot`): ``"step"``, the step-by-step pilot this baseline has always
    flown with, or ``"planned"``, which plans every UAV's way at once so that none is ever blocked. The
    placement is solved once per layout and kept.

    With ``rematch`` the matching and the pull are redone at every step from where the UAVs are, so
    the action is a function of the observation alone, whatever the UAVs did before: a teacher that
    can label any state a learner reaches (DAgger), not only the states of its own episodes.
    """

    def __init__(
        self,
        scenario: Scenario,
        objective: str = "reward",
        rematch: bool = False,
        pilot: str = "step",
        placements: dict[bytes, NDArray[np.int64]] | None = None,
    ) -> None:
        self.scenario = scenario
        self.objective = objective
        self.rematch = rematch
        self.pilot: Pilot = make_pilot(scenario, pilot)
        self._goals: dict[bytes, NDArray[np.int64]] = {}
        # Each layout's placement; ``placements`` shares them with another policy of the same scenario and
        # objective (one that flies them with another pilot, say), so the program is solved once for both.
        self.placements: dict[bytes, NDArray[np.int64]] = {} if placements is None else placements
        self.program_seconds = 0.0  # CPU-seconds in the placement program, for decision-time tables
        self._options: dict[tuple[bytes, int], NDArray[np.int64]] = {}

    def goals(self, targets: NDArray[np.int64], uavs: NDArray[np.int64] | None = None) -> NDArray[np.int64]:
        """Each UAV's goal cell (n, 2) for one layout: matched from the start cells (kept per layout),
        or from the cells ``uavs`` (n, 2) where the UAVs are now."""
        key = targets.tobytes()
        if uavs is None and key in self._goals:
            return self._goals[key]
        from scipy.optimize import linear_sum_assignment

        cells = self._placement(targets)
        starts = np.array(self.scenario.start_cells, dtype=np.int64) if uavs is None else uavs
        cost = np.abs(starts[:, None, :] - cells[None, :, :]).sum(-1)
        rows, cols = linear_sum_assignment(cost)
        goals = self._pulled(cells[cols[np.argsort(rows)]], starts, targets)
        if uavs is None:
            self._goals[key] = goals
        return goals

    def _placement(self, targets: NDArray[np.int64]) -> NDArray[np.int64]:
        """The oracle's placement cells (n, 2) for one layout, solved once and kept."""
        key = targets.tobytes()
        if key not in self.placements:
            if len(self.placements) >= CACHED_LAYOUTS:
                self.placements.clear()
                self._goals.clear()
            started = time.process_time()
            self.placements[key] = np.array(
                best_placement(self.scenario, targets, self.objective).cells, dtype=np.int64
            )
            self.program_seconds += time.process_time() - started
        return self.placements[key]

    def _covering(self, targets: NDArray[np.int64], goal: NDArray[np.int64]) -> NDArray[np.int64]:
        """The cells (c, 2) that cover every target ``goal`` covers, in the cover matrix's order."""
        sc = self.scenario
        key = (targets.tobytes(), int(goal[1]) * sc.width + int(goal[0]))
        if key not in self._options:
            if len(self._options) >= CACHED_LAYOUTS * sc.n_uavs:  # training meets a new layout every episode
                self._options.clear()
            cells, covers = cover_matrix(sc, targets)
            need = covers[np.flatnonzero((cells == goal).all(1))[0]]
            self._options[key] = cells[(covers | ~need).all(1)]
        return self._options[key]

    def _pulled(
        self, goals: NDArray[np.int64], starts: NDArray[np.int64], targets: NDArray[np.int64]
    ) -> NDArray[np.int64]:
        """Each goal moved to the free cell nearest its UAV's start that covers all the goal covers
        (the first such cell in the cover matrix's order on ties; the goal itself where none is nearer)."""
        out = goals.copy()
        for i, goal in enumerate(goals):
            options = self._covering(targets, goal)
            free = ~(options[:, None, :] == np.delete(out, i, axis=0)[None]).all(-1).any(-1)
            options = options[free]
            if self.scenario.no_fly_mask is None:  # the way around nothing is the Manhattan distance
                distance = np.abs(options - starts[i]).sum(-1)
                here = int(np.abs(goal - starts[i]).sum())
            else:
                field = self.pilot.distance(starts[i])
                distance, here = field[options[:, 0], options[:, 1]], int(field[goal[0], goal[1]])
            if len(options) and distance.min() < here:
                out[i] = options[int(np.argmin(distance))]
        return out

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        world = world if world is not None else view_of(obs, self.scenario)
        own = world.uav_pos
        goals = np.stack([self.goals(t, own[b] if self.rematch else None) for b, t in enumerate(world.target_pos)])
        return self.pilot.fly(world, goals)


PILOTS = ("step", "planned")


def make_pilot(scenario: Scenario, name: str) -> Pilot:
    """The pilot called ``name`` (one of :data:`PILOTS`) for ``scenario``."""
    if name == "step":
        return StepPilot(scenario)
    if name == "planned":
        return PlannedPilot(scenario)
    raise ValueError(f"pilot must be one of {PILOTS}, got {name!r}")

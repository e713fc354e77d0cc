"""The world engine: moves, sensing, coverage degree, rewards, episode ends and metrics (docs/semantics.md).

This module is the only place where the rules of the world are written. It is plain numpy, vectorised
over a batch of B environments: UAV cells are an int array of shape (B, n, 2), target cells (B, m, 2).
The Gymnasium and PettingZoo environments, the trainer and the oracles are thin layers over it.
"""

from __future__ import annotations

import dataclasses
import fractions
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import DqtcpError
from dqtcp.world import metrics as vocabulary
from dqtcp.world.layouts import Pool, draw_targets, fixed_layout
from dqtcp.world.scenario import Scenario

ACTIONS = ("up", "down", "left", "right", "scan", "stay")
"""Action names, in the paper's order; an action is its index here."""
UP, DOWN, LEFT, RIGHT, SCAN, STAY = range(6)
N_ACTIONS = len(ACTIONS)
MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [0, 0], [0, 0]], dtype=np.int64)
"""Cell offset (dx, dy) of each action; up is y + 1."""

PAIRWISE_UP_TO = 16
"""Up to this many UAVs, conflicts are found by comparing every pair (fastest for small n)."""

SLICES_FROM = 4096
"""From this many entries on, the step works in slices along short axes (a UAV's two coordinates, the
n UAVs, the m targets) instead of reducing over them: numpy's loops over a short axis cost several
times more per element than whole slices, while below this the fewer calls of one reduction are
cheaper. Both ways give the same numbers (tests/test_engine.py checks them against the plain formulas)."""

SHORT_AXIS = 16
"""The longest axis :func:`count` sums slice by slice."""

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
    dest = pos + MOVES[actions]
    moving = actions < SCAN
    x, y = dest[..., 0], dest[..., 1]
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    if no_fly is not None:
        inside &= ~no_fly[np.clip(x, 0, width - 1), np.clip(y, 0, height - 1)]
    ok = moving & inside
    n = pos.shape[-2]
    if n > 1:
        here = pos[..., 0] + width * pos[..., 1]
        there = np.where(ok, x + width * y, -1)
        if n <= PAIRWISE_UP_TO and ok.size * n < SLICES_FROM:
            same = there[..., :, None] == there[..., None, :]
            same &= ~np.eye(n, dtype=bool)
            clash = (there[..., :, None] == here[..., None, :]).any(-1) | same.any(-1)
        elif n <= PAIRWISE_UP_TO:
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
    """Which UAV covers which target, (..., n, m), and each target's coverage degree, (..., m).

    Large batches are worked UAV-first, as (n, m, ...) planes whose every operation runs along the
    batch; their covers come back as a transposed view of those planes."""
    n, m = pos.shape[-2], targets.shape[-2]
    if pos.size * m < SLICES_FROM:
        diff = pos[..., :, None, :] - targets[..., None, :, :]
        covers = ((diff * diff).sum(-1) <= radius_sq) & sensing[..., :, None]
        return covers, covers.sum(-2)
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


@dataclasses.dataclass(frozen=True)
class StepResult:
    """What one step of the batch produced; arrays are indexed by environment first."""

    reward: FloatArray
    """(B,) team reward of the step."""
    agent_rewards: FloatArray
    """(B, n) each UAV's reward under the scenario's credit scheme."""
    degree: IntArray
    """(B, m) coverage degree c_j of each target this step."""
    sensing: BoolArray
    """(B, n) which UAVs sensed."""
    blocked: BoolArray
    """(B, n) which moves were blocked."""
    terminated: BoolArray
    """(B,) episode ended because every target is k-covered (only with terminate_on_full_coverage)."""
    truncated: BoolArray
    """(B,) episode ended at max_steps."""
    energy: FloatArray | None = None
    """(B, n) energy each UAV spent this step."""
    lost: BoolArray | None = None
    """(B, n) UAVs lost this step (battery empty off a charging cell)."""

    @property
    def done(self) -> BoolArray:
        """(B,) episode over, for either reason."""
        return self.terminated | self.truncated

    def ended(self, index: int = 0) -> bool:
        """Whether environment ``index``'s episode is over: :attr:`done` for one environment, without
        building the whole (B,) array (a step read from a table costs a few of those)."""
        return bool(self.terminated[index] or self.truncated[index])


METRICS = vocabulary.EPISODE
"""Per-episode metrics, in :mod:`dqtcp.world.metrics`'s words and docs/semantics.md's formulas."""


class World:
    """B copies of one scenario, stepped together.

    Args:
        scenario: the world's settings.
        batch: number of environments B.
        rng: generator for random layouts (layout 'random'); one is made from ``seed`` if not given.
        seed: seed for that generator.
        pool: the layouts 'random' draws from: 'train' (all but the held-out ones) or 'heldout'.
    """

    def __init__(
        self,
        scenario: Scenario,
        batch: int = 1,
        rng: np.random.Generator | None = None,
        seed: int | None = None,
        pool: Pool = "train",
    ) -> None:
        if batch < 1:
            raise DqtcpError(f"batch must be >= 1, got {batch}")
        self.scenario = scenario
        self.batch = batch
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.pool = pool
        self.radius_sq = radius_sq_cells(scenario.radius)
        n, m = scenario.n_uavs, scenario.n_targets
        self._start = np.array(scenario.start_cells, dtype=np.int64)
        self._layout = None if scenario.layout == "random" else fixed_layout(scenario)
        self.uav_pos = np.empty((batch, n, 2), dtype=np.int64)
        self.target_pos = np.empty((batch, m, 2), dtype=np.int64)
        self.t = np.zeros(batch, dtype=np.int64)
        self.degree = np.zeros((batch, m), dtype=np.int64)
        self.ep_return = np.zeros(batch)
        self.ep_kcov_sum = np.zeros(batch)
        self.ep_blocked = np.zeros(batch, dtype=np.int64)
        self.ep_agent_return = np.zeros((batch, n))
        self.ep_agent_blocked = np.zeros((batch, n), dtype=np.int64)
        self.last_kcov = np.zeros(batch)
        self.last_cov1 = np.zeros(batch)
        self.battery = np.zeros((batch, n))
        self.lost = np.zeros((batch, n), dtype=bool)
        self.ep_energy = np.zeros(batch)
        self._chargers = charger_mask(scenario)
        self._tabulates = batch == 1 and tabulates(scenario)
        self._table: Transitions | None = None
        self._scratch: World | None = None
        self._last_key: int | None = None
        self.reset()

    STATE = (
        "uav_pos",
        "target_pos",
        "t",
        "degree",
        "ep_return",
        "ep_kcov_sum",
        "ep_blocked",
        "ep_agent_return",
        "ep_agent_blocked",
        "last_kcov",
        "last_cov1",
        "battery",
        "lost",
        "ep_energy",
    )
    """The arrays that, with the generator, are the whole state of the batch."""

    def state_dict(self) -> dict[str, Any]:
        """Copies of every array and the generator's state, so a run can go on exactly from here."""
        return {
            "arrays": {name: getattr(self, name).copy() for name in self.STATE},
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved (the scenario and batch must be the same)."""
        for name in self.STATE:
            value = np.asarray(state["arrays"][name])
            current = getattr(self, name)
            if value.shape != current.shape:
                raise ValueError(f"world state {name!r} has shape {value.shape}, this world {current.shape}")
            setattr(self, name, value.astype(current.dtype, copy=True))
        self.rng.bit_generator.state = state["rng"]
        self._last_key = None

    def reset(self, mask: BoolArray | None = None) -> None:
        """Start new episodes in the environments where ``mask`` is true (all when None)."""
        idx = np.arange(self.batch) if mask is None else np.flatnonzero(mask)
        if idx.size == 0:
            return
        self._last_key = None
        self.uav_pos[idx] = self._start
        if self._layout is None:
            self.target_pos[idx] = draw_targets(self.scenario, self.rng, idx.size, self.pool, at_once=True)
        else:
            self.target_pos[idx] = self._layout
        self.t[idx] = 0
        self.degree[idx] = 0
        self.ep_return[idx] = 0.0
        self.ep_kcov_sum[idx] = 0.0
        self.ep_blocked[idx] = 0
        self.ep_agent_return[idx] = 0.0
        self.ep_agent_blocked[idx] = 0
        self.last_kcov[idx] = 0.0
        self.last_cov1[idx] = 0.0
        self.battery[idx] = self.scenario.battery
        self.lost[idx] = False
        self.ep_energy[idx] = 0.0

    def step(self, actions: NDArray[np.integer]) -> StepResult:
        """Advance every environment by one step; ``actions`` has shape (B, n) (or (B,) when n = 1)."""
        sc = self.scenario
        checked = self.check_actions(actions)
        self._last_key = None
        if self._tabulates:
            return self._step_from(self._current_table(), int(checked[0, 0]))
        # Without a battery every UAV is active; the masks it would need are skipped, not applied as no-ops.
        active = ~self.lost & (self.battery > 0) if sc.energy else None
        acts: IntArray = checked
        if active is not None:
            acts = np.where(active, checked, STAY)  # an empty battery holds its UAV where it is
        self.uav_pos, blocked = move(self.uav_pos, acts, sc.width, sc.height, sc.no_fly_mask)
        sensing = sensing_mask(acts, sc)
        on_charger = self._chargers[self.uav_pos[..., 0], self.uav_pos[..., 1]]
        energy = action_energy(acts, on_charger, sc)
        lost = np.zeros(acts.shape, dtype=bool)
        if active is not None:
            sensing &= active
            energy = np.minimum(energy * active, self.battery)
            gain = np.where(on_charger & ~self.lost, sc.recharge, 0.0)
            self.battery = np.minimum(self.battery - energy + gain, sc.battery)
            lost = (self.battery <= 0) & ~on_charger & ~self.lost
            self.lost |= lost
        covers, degree = sensed(self.uav_pos, sensing, self.target_pos, self.radius_sq)
        k_covered = degree >= sc.k
        reward = target_rewards(degree, sc).sum(-1)
        paid = reward + sc.k_bonus * count(k_covered, -1)  # what a UAV's own reward pays for
        # Energy costs and losses enter the rewards only where the scenario prices them (x - 0.0 is x).
        own_cost = sc.energy_cost * energy - sc.penalty_lost * lost if sc.energy_cost or sc.penalty_lost else None
        if sc.credit == "difference":
            without = degree[:, None, :] - covers
            paid_without = target_rewards(without, sc).sum(-1) + sc.k_bonus * count(without >= sc.k, -1)
            agent_rewards = paid[:, None] - paid_without
            if own_cost is not None:
                agent_rewards -= own_cost
        else:
            team = paid if own_cost is None else paid - own_cost.sum(-1)
            agent_rewards = np.repeat(team[:, None], sc.n_uavs, axis=1)
        if own_cost is not None:
            reward = reward - own_cost.sum(-1)
        self.ep_energy += energy.sum(-1)
        self.t += 1
        self.degree = degree
        self.last_kcov = count(k_covered, -1) / sc.n_targets
        self.last_cov1 = count(degree >= 1, -1) / sc.n_targets
        self.ep_return += reward
        self.ep_kcov_sum += self.last_kcov
        self.ep_blocked += count(blocked, -1)
        self.ep_agent_return += agent_rewards
        self.ep_agent_blocked += blocked
        terminated = (
            np.logical_and.reduce(k_covered, axis=-1)
            if sc.terminate_on_full_coverage
            else np.zeros(self.batch, dtype=bool)
        )
        truncated = (self.t >= sc.max_steps) & ~terminated
        return StepResult(reward, agent_rewards, degree, sensing, blocked, terminated, truncated, energy, lost)

    def transitions(self) -> Transitions | None:
        """The table of every step from this layout (a batch of one UAV without a battery), built on
        first use and again when the layout changes; None where the world does not tabulate."""
        return self._current_table() if self._tabulates else None

    def _current_table(self) -> Transitions:
        layout = self.target_pos.tobytes()
        if self._table is None or self._table.layout != layout:
            if self._scratch is None:
                entries = self.scenario.width * self.scenario.height * N_ACTIONS
                self._scratch = World(self.scenario, batch=entries, seed=0)
            self._table = Transitions.of(self._scratch, self.target_pos[0])
        return self._table

    @property
    def last_transition(self) -> tuple[Transitions, int] | None:
        """The table and entry the last step was read from, if it was (until the next reset or step)."""
        if self._last_key is None or self._table is None:
            return None
        return self._table, self._last_key

    def _step_from(self, table: Transitions, action: int) -> StepResult:
        """One step of a batch of one, read from the table of the engine's own step: the same numbers,
        bit for bit, as :meth:`step` computes (tests/test_engine.py checks it), in a dozen numpy calls
        instead of some ninety, the running sums updated element by element."""
        key = (int(self.uav_pos[0, 0, 0]) + self.scenario.width * int(self.uav_pos[0, 0, 1])) * N_ACTIONS + action
        at = slice(key, key + 1)
        reward, agent_reward, energy, kcov, cov1, blocked, terminated = table.rows[key]
        floats, flags = table.floats[at].copy(), table.flags[at].copy()
        self.uav_pos = table.uav_pos[at].copy()
        self.degree = table.degree[at].copy()
        self.t[0] += 1
        self.last_kcov[0], self.last_cov1[0] = kcov, cov1
        self.ep_return[0] += reward
        self.ep_kcov_sum[0] += kcov
        self.ep_blocked[0] += blocked
        self.ep_agent_return[0, 0] += agent_reward
        self.ep_agent_blocked[0, 0] += blocked
        self.ep_energy[0] += energy
        self._last_key = key
        return StepResult(
            reward=floats[:, 0],
            agent_rewards=floats[:, 1:2],
            degree=self.degree,
            sensing=flags[:, 0:1],
            blocked=flags[:, 1:2],
            terminated=flags[:, 2],
            truncated=np.array([not terminated and int(self.t[0]) >= self.scenario.max_steps]),
            energy=floats[:, 2:3],
            lost=flags[:, 3:4],
        )

    def check_actions(self, actions: NDArray[np.integer]) -> IntArray:
        """Actions as an int array of shape (B, n), or a DqtcpError naming what is wrong."""
        try:
            arr = np.asarray(actions)
        except (TypeError, ValueError):
            raise DqtcpError(
                f"actions must be an integer array of shape ({self.batch}, {self.scenario.n_uavs})"
            ) from None
        n = self.scenario.n_uavs
        if arr.shape == (self.batch,) and n == 1:
            arr = arr[:, None]
        if arr.shape != (self.batch, n):
            raise DqtcpError(f"actions must have shape ({self.batch}, {n}), got {arr.shape}")
        if arr.dtype.kind not in "iu":
            raise DqtcpError(f"actions must be integers in [0, {N_ACTIONS - 1}], got dtype {arr.dtype}")
        arr = arr.astype(np.int64)
        if arr.size == 1 and 0 <= int(arr[0, 0]) < N_ACTIONS:
            return arr
        if arr.size and (arr.min() < 0 or arr.max() >= N_ACTIONS):
            bad = arr[(arr < 0) | (arr >= N_ACTIONS)].ravel()[0]
            raise DqtcpError(f"action {bad} is outside the action space [0, {N_ACTIONS - 1}] ({', '.join(ACTIONS)})")
        return arr

    def episode_metrics(self) -> dict[str, NDArray[np.float64]]:
        """The running episode's metrics for every environment (read them before a reset)."""
        steps = np.maximum(self.t, 1)
        return {
            "return": self.ep_return.copy(),
            "k_coverage": self.last_kcov.copy(),
            "mean_k_coverage": self.ep_kcov_sum / steps,
            "coverage_1": self.last_cov1.copy(),
            "blocked_moves": self.ep_blocked.astype(np.float64),
            "steps": self.t.astype(np.float64),
            "energy": self.ep_energy.copy(),
            "uavs_lost": self.lost.sum(-1).astype(np.float64),
            "coverage_per_energy": np.where(
                self.ep_energy > 0, self.ep_kcov_sum / np.maximum(self.ep_energy, 1e-12), 0.0
            ),
        }

    def agent_metrics(self) -> dict[str, NDArray[np.float64]]:
        """Each UAV's share of the running episode, shape (B, n): its return under the credit scheme
        (the team return with team credit) and its blocked moves."""
        return {"return": self.ep_agent_return.copy(), "blocked_moves": self.ep_agent_blocked.astype(np.float64)}


TABLE_ENTRIES = 1 << 18
"""The most (cell, action, target) entries a table of steps holds: 12,000 for 20 x 20 cells and 5
targets; at the cap (90 x 90 with 5 targets) building the tables peaks at about 35 MB in 0.1 s."""

TABLE_PAYS_BELOW = 100
"""With random layouts a table is built anew for every episode. One environment at a time it paid while
(cells x actions) / steps per episode stayed below about 180 here: 1.5x to 2x faster at 80 (20 x 20,
30 steps), even at 180, 1.4x slower at 320. Tables are built up to this ratio."""


def tabulates(scenario: Scenario) -> bool:
    """Whether a batch of one reads its steps from a table of the engine's own step (:class:`Transitions`).

    One UAV without a battery: a step is then a function of the cell and the action on a given layout,
    so a table over every (cell, action) holds every step the UAV can take. One environment at a time
    makes some 90 numpy calls a step, each a few microseconds on arrays of one; a table read makes a dozen."""
    cells = scenario.width * scenario.height
    if scenario.n_uavs != 1 or scenario.energy or cells * N_ACTIONS * max(scenario.n_targets, 1) > TABLE_ENTRIES:
        return False
    return scenario.layout != "random" or cells * N_ACTIONS <= TABLE_PAYS_BELOW * scenario.max_steps


@dataclasses.dataclass(frozen=True, eq=False)
class Transitions:
    """Every step one UAV can take on one layout, from :meth:`World.step` run once over every (cell,
    action) pair: entry (x + W y) * N_ACTIONS + action holds the state after that step and its result.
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
    rows: list[tuple[float, float, float, float, float, bool, bool]]
    """Per entry as Python numbers: team reward, own reward, energy, k-coverage, 1-coverage, blocked, terminated."""

    @property
    def batch(self) -> int:
        return len(self.uav_pos)

    @classmethod
    def of(cls, scratch: World, targets: IntArray) -> Transitions:
        """Step ``scratch`` (a world of W H N_ACTIONS environments of the same scenario) from every cell
        with every action on ``targets`` (m, 2)."""
        sc = scratch.scenario
        cells = np.arange(sc.width * sc.height)
        scratch.uav_pos[:, 0, 0] = np.repeat(cells % sc.width, N_ACTIONS)
        scratch.uav_pos[:, 0, 1] = np.repeat(cells // sc.width, N_ACTIONS)
        scratch.target_pos[:] = targets
        scratch.t[:] = 0
        done = scratch.step(np.tile(np.arange(N_ACTIONS), len(cells))[:, None])
        assert done.energy is not None and done.lost is not None
        floats = np.stack([done.reward, done.agent_rewards[:, 0], done.energy[:, 0]], axis=-1)
        flags = np.stack([done.sensing[:, 0], done.blocked[:, 0], done.terminated, done.lost[:, 0]], axis=-1)
        columns = (*floats.T, scratch.last_kcov, scratch.last_cov1, flags[:, 1], flags[:, 2])
        return cls(
            sc,
            targets[None].astype(np.int64).tobytes(),
            scratch.uav_pos.copy(),
            np.broadcast_to(targets, scratch.target_pos.shape),
            done.degree,
            scratch.t.copy(),
            np.zeros_like(scratch.battery),
            scratch.radius_sq,
            floats,
            flags,
            list(zip(*(column.tolist() for column in columns), strict=True)),
        )


def optimality_score(
    episode_return: float | NDArray[np.float64], optimum: float | NDArray[np.float64], scenario: Scenario
) -> NDArray[np.float64]:
    """(return - R0) / (R* - R0) of docs/semantics.md: 1 is optimal, 0 is never sensing anything."""
    r0 = scenario.no_coverage_return
    span = np.asarray(optimum, dtype=np.float64) - r0
    return np.where(span > 0, (np.asarray(episode_return, dtype=np.float64) - r0) / np.where(span > 0, span, 1.0), 1.0)

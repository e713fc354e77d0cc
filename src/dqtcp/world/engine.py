"""The world engine: a batch of environments stepped together, with episode ends and metrics.

The rules it applies (moves with blocking, sensing, coverage degree, rewards, energy) are written plainly
in :mod:`dqtcp.world.rules`, as docs/semantics.md states them; this module steps B environments with
them through their fast paths (:mod:`dqtcp.world.kernels`), and a batch of one through the table of its
steps (:mod:`dqtcp.world.table`). UAV cells are an int array of shape (B, n, 2), target cells (B, m, 2).
The Gymnasium and PettingZoo environments, the trainer and the oracles are thin layers over it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.errors import DqtcpError
from dqtcp.world import metrics as vocabulary
from dqtcp.world.kernels import count, coverage, move, sensed
from dqtcp.world.layouts import Pool, draw_targets, fixed_layout
from dqtcp.world.rules import (
    ACTIONS,
    DOWN,
    LEFT,
    MOVES,
    N_ACTIONS,
    RIGHT,
    SCAN,
    STAY,
    UP,
    BoolArray,
    FloatArray,
    IntArray,
    action_energy,
    charger_mask,
    radius_sq_cells,
    sensing_mask,
    target_rewards,
)
from dqtcp.world.scenario import Scenario
from dqtcp.world.table import Transitions, tabulates

__all__ = [  # the rules and kernels callers reach through the engine, beside its own names
    "ACTIONS",
    "DOWN",
    "LEFT",
    "METRICS",
    "MOVES",
    "N_ACTIONS",
    "RIGHT",
    "SCAN",
    "STAY",
    "UP",
    "StepResult",
    "Transitions",
    "World",
    "WorldView",
    "action_energy",
    "charger_mask",
    "count",
    "coverage",
    "move",
    "optimality_score",
    "radius_sq_cells",
    "sensed",
    "sensing_mask",
    "tabulates",
    "target_rewards",
]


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


@dataclasses.dataclass(frozen=True)
class WorldView:
    """What a hand-written policy or a pilot reads of a batch of worlds, read-only, beside the observations:
    every UAV's cell (B, n, 2), the target cells (B, m, 2), the step (B,) and the batteries (B, n; zeros
    without them). Learned policies see the observations alone. A view is valid until the next step."""

    scenario: Scenario
    uav_pos: IntArray
    target_pos: IntArray
    t: IntArray
    battery: FloatArray

    def rows(self, mask: BoolArray) -> WorldView:
        """The view of the environments where ``mask`` is true."""
        return WorldView(self.scenario, self.uav_pos[mask], self.target_pos[mask], self.t[mask], self.battery[mask])


def _read_only(array: NDArray[Any]) -> NDArray[Any]:
    out = array.view()
    out.flags.writeable = False
    return out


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
        self._tabulator: _Tabulator | None = None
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

    def view(self) -> WorldView:
        """The batch's state as hand-written policies and pilots read it (read-only, until the next step)."""
        return WorldView(
            self.scenario,
            _read_only(self.uav_pos),
            _read_only(self.target_pos),
            _read_only(self.t),
            _read_only(self.battery),
        )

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
            if self._tabulator is None:
                self._tabulator = _Tabulator(self.scenario)
            self._table = self._tabulator.table(self.target_pos[0])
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
        floats, flags = table.floats[at].copy(), table.flags[at].copy()
        reward, agent_reward, energy = floats[0].tolist()
        _, blocked, terminated, _ = flags[0].tolist()
        kcov, cov1 = table.shares[key].tolist()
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


class _Tabulator:
    """Builds the tables of steps of a world of one, one per layout. The first steps every (cell, action)
    entry with the engine's own step; each later layout steps again only the entries that sense, since
    an entry that senses nothing has the same result on any layout (no target is covered, so the degrees,
    rewards and shares are those of an empty sky) and the moves do not depend on the targets. With
    random layouts that is a sixth of the entries for paper-single (tests/test_engine.py checks every
    table against a whole build)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.first: Transitions | None = None
        self.sensing = np.empty(0, dtype=np.int64)
        self.sensing_world: World | None = None
        """A world of as many environments as entries that sense, which steps them again."""

    def table(self, targets: IntArray) -> Transitions:
        """The table of every step on ``targets`` (m, 2)."""
        sc = self.scenario
        if self.first is None:
            entries = np.arange(sc.width * sc.height * N_ACTIONS)
            self.first = _stepped(World(sc, batch=len(entries), seed=0), entries, targets)
            self.sensing = np.flatnonzero(self.first.flags[:, 0])
            return self.first
        first, at = self.first, self.sensing
        changed: dict[str, Any] = {}
        if len(at):
            if self.sensing_world is None:
                self.sensing_world = World(sc, batch=len(at), seed=0)
            again = _stepped(self.sensing_world, at, targets)
            for name in _LAYOUT_FIELDS:
                changed[name] = getattr(first, name).copy()
                changed[name][at] = getattr(again, name)
        return dataclasses.replace(
            first, layout=_layout_key(targets), target_pos=_broadcast(targets, first.batch), **changed
        )


_LAYOUT_FIELDS = ("degree", "floats", "flags", "shares")
"""The fields of a table of steps that an entry which senses changes with the layout."""


def _layout_key(targets: IntArray) -> bytes:
    return targets[None].astype(np.int64).tobytes()


def _broadcast(targets: IntArray, batch: int) -> IntArray:
    return np.broadcast_to(targets, (batch, *targets.shape))


def _stepped(world: World, entries: IntArray, targets: IntArray) -> Transitions:
    """Step ``world`` (of len(entries) environments) from each (cell, action) entry (cell x + W y, entry
    cell * N_ACTIONS + action) on ``targets`` (m, 2): those entries of the table of steps."""
    sc = world.scenario
    cells, actions = np.divmod(entries, N_ACTIONS)
    world.uav_pos[:, 0, 0] = cells % sc.width
    world.uav_pos[:, 0, 1] = cells // sc.width
    world.target_pos[:] = targets
    world.t[:] = 0
    done = world.step(actions[:, None])
    assert done.energy is not None and done.lost is not None
    floats = np.stack([done.reward, done.agent_rewards[:, 0], done.energy[:, 0]], axis=-1)
    flags = np.stack([done.sensing[:, 0], done.blocked[:, 0], done.terminated, done.lost[:, 0]], axis=-1)
    return Transitions(
        sc,
        _layout_key(targets),
        world.uav_pos.copy(),
        _broadcast(targets, world.batch),
        done.degree,
        world.t.copy(),
        np.zeros_like(world.battery),
        world.radius_sq,
        floats,
        flags,
        np.stack([world.last_kcov, world.last_cov1], axis=-1),
    )


def optimality_score(
    episode_return: float | NDArray[np.float64], optimum: float | NDArray[np.float64], scenario: Scenario
) -> NDArray[np.float64]:
    """(return - R0) / (R* - R0) of docs/semantics.md: 1 is optimal, 0 is never sensing anything."""
    r0 = scenario.no_coverage_return
    span = np.asarray(optimum, dtype=np.float64) - r0
    return np.where(span > 0, (np.asarray(episode_return, dtype=np.float64) - r0) / np.where(span > 0, span, 1.0), 1.0)

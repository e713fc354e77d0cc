"""The Gymnasium environment of one UAV, a thin layer over the engine."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from dqtcp.envs.render import RENDER_FPS, RENDER_MODES, RenderSlot
from dqtcp.errors import ConfigError, DqtcpError, UnknownSettingError
from dqtcp.world import engine, observation
from dqtcp.world.scenario import Scenario, preset


def resolve_scenario(scenario: Scenario | str | None, **overrides: Any) -> Scenario:
    """A scenario from a Scenario, a preset name or None (``paper-single``), with overrides applied."""
    if scenario is None:
        scenario = "paper-single"
    if isinstance(scenario, str):
        scenario = preset(scenario)
    if not isinstance(scenario, Scenario):
        raise ConfigError("scenario", f"expected a Scenario or a preset name, got {type(scenario).__name__}")
    try:
        return scenario.replace(**overrides) if overrides else scenario
    except UnknownSettingError as exc:  # in the words Python uses, which wrappers such as TorchRL's match
        raise UnknownSettingError(exc.key, f"unexpected keyword argument {exc.key!r}: {exc.problem}") from None


def episode_end(result: engine.StepResult) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``terminated`` and ``truncated`` as the envs report them. The step limit is a termination: time left
    is in the observation, so the state at the limit is terminal (Gymnasium's convention for time-aware
    observations), and an outside learner must not bootstrap there, as dqtcp's own does not."""
    return result.terminated | result.truncated, np.zeros_like(result.truncated)


def episode_end_of(result: engine.StepResult, index: int = 0) -> tuple[bool, bool]:
    """:func:`episode_end` for environment ``index`` alone, without building its two (B,) arrays."""
    return result.ended(index), False


def step_info(world: engine.World, result: engine.StepResult | None, index: int = 0) -> dict[str, Any]:
    """What every step reports about environment ``index`` of ``world``, so users can see the world."""
    degree = world.degree[index].copy()
    info: dict[str, Any] = {
        "uav_positions": world.uav_pos[index].copy(),
        "target_positions": world.target_pos[index].copy(),
        "coverage_degree": degree,
        "k_covered": degree >= world.scenario.k,
        "blocked_moves": np.zeros(world.scenario.n_uavs, dtype=bool)
        if result is None
        else result.blocked[index].copy(),
        "step": int(world.t[index]),
    }
    if world.scenario.energy:
        info["battery"] = world.battery[index].copy()
        info["lost"] = world.lost[index].copy()
    if result is not None and result.ended(index):
        info["metrics"] = {k: float(v[index]) for k, v in world.episode_metrics().items()}
    return info


_PLAIN_INTS = (int, np.int64, np.int32)


def is_action(space: spaces.Space[Any], action: Any) -> bool:
    """Whether ``action`` lies in ``space``: for a plain integer and a ``Discrete`` space a compare, else
    Gymnasium's ``contains`` (a few microseconds, a good share of a step from tables)."""
    if type(action) in _PLAIN_INTS and isinstance(space, spaces.Discrete):
        return bool(space.start <= action < space.start + space.n)
    return space.contains(action)


def check_seed(seed: Any) -> None:
    """A DqtcpError naming ``seed`` unless it is None or a whole number >= 0 (what numpy's generators take)."""
    if seed is None:
        return
    if not isinstance(seed, int | np.integer):
        raise DqtcpError(f"seed must be a whole number >= 0 or None, got {seed!r} ({type(seed).__name__})")
    if seed < 0:
        raise DqtcpError(f"seed must be a whole number >= 0 or None, got {seed}")


class TargetCoverageEnv(gym.Env[NDArray[np.float32], np.int64]):
    """One UAV over a grid of static targets, rewarded for covering them (DQTCP, docs/semantics.md).

    ## Description
    A UAV starts at the base cell of a W x H grid holding m static targets. When it scans, it covers
    every target within Euclidean distance R of its cell. Each step, every target adds a reward:
    ``reward_k`` when covered by at least k sensing UAVs, ``reward_partial`` when covered by fewer, and
    ``penalty_uncovered`` when not covered. With one UAV, k is 1. The paper's scenario is the preset
    ``paper-single``: 20 x 20 cells, 5 targets, R = 4, 30 steps, +20 / -10.

    ## Action space
    ``Discrete(6)``: 0 up (y + 1), 1 down (y - 1), 2 left (x - 1), 3 right (x + 1), 4 scan, 5 stay. A
    move off the grid is blocked: the UAV keeps its cell and the move is counted in ``blocked_moves``.

    ## Observation space
    A float32 ``Box`` of size 2 + 4m + 1, documented in :mod:`dqtcp.world.observation`: the UAV's cell, each
    target's offset, in-range flag and last coverage degree, and the fraction of the episode left (with
    a battery, three more: the battery level and the offset to the nearest charging cell). With
    ``observation="grid"``, a ``Box`` of planes (channels, W, H) instead, all in [0, 1].

    ## Rewards
    The team reward of docs/semantics.md, in the scenario's units (between m * penalty and m * reward_k a step).

    ## Episode end
    Terminated after ``max_steps`` steps, or earlier with ``terminate_on_full_coverage``; never truncated.
    The time left is part of the observation, so the state at the limit is terminal (Gymnasium's
    convention for time-aware observations): learners must not bootstrap there, and dqtcp's own does not.

    ## Info
    Every step: ``uav_positions`` (n, 2), ``target_positions`` (m, 2), ``coverage_degree`` (m,),
    ``k_covered`` (m,), ``blocked_moves`` (n,) and ``step`` (with a battery also ``battery`` and
    ``lost``, (n,)); at an episode's end also ``metrics``
    (return, k_coverage, mean_k_coverage, coverage_1, blocked_moves, steps, energy, uavs_lost,
    coverage_per_energy).

    ## Energy and no-fly zones
    With ``battery > 0`` each action costs energy, a UAV on a charging cell recharges, and a UAV whose
    battery runs out elsewhere is lost; cells in ``no_fly`` / ``no_fly_rects`` block moves like walls.

    ## Arguments
    ``gymnasium.make("dqtcp/TargetCoverage-v1", scenario="paper-single", render_mode=None, **overrides)``:
    ``scenario`` is a :class:`~dqtcp.world.scenario.Scenario` or a preset name; overrides are scenario fields.
    With layout ``random`` the targets are drawn anew at every reset from the seeded generator.

    ## Version history
    - v1: the step limit is reported as ``terminated``, not ``truncated``; the PettingZoo env of n UAVs has its
      own id, ``dqtcp/TeamCoverage-v1``.
    - v0: first version (observation layout 1).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS}

    def __init__(
        self, scenario: Scenario | str | None = None, render_mode: str | None = None, **overrides: Any
    ) -> None:
        self.scenario = resolve_scenario(scenario, **overrides)
        if self.scenario.n_uavs != 1:
            raise ConfigError(
                "n_uavs",
                f"the Gymnasium environment has one UAV, got {self.scenario.n_uavs}; use dqtcp.parallel_env (PettingZoo id dqtcp/TeamCoverage-v1) for several",
            )
        self._render = RenderSlot(render_mode, RENDER_FPS)
        self.render_mode = render_mode
        low, high = observation.obs_bounds(self.scenario)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(engine.N_ACTIONS)
        self._world = engine.World(self.scenario, batch=1, rng=self.np_random)
        self._last: engine.StepResult | None = None

    @property
    def world(self) -> engine.World:
        """The engine batch (of one) behind this environment."""
        return self._world

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        check_seed(seed)
        super().reset(seed=seed)
        self._world.rng = self.np_random
        self._world.reset()
        self._last = None
        if self.render_mode == "human":
            self.render()
        return observation.observe(self._world)[0, 0], step_info(self._world, None)

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        if not is_action(self.action_space, action):
            raise DqtcpError(f"action {action!r} is outside the action space Discrete(6) ({', '.join(engine.ACTIONS)})")
        if self._last is not None and self._last.ended():
            raise DqtcpError("step() called on a finished episode; call reset() first")
        result = self._world.step(np.array([[int(action)]]))
        self._last = result
        obs = observation.observe(self._world)[0, 0]
        info = step_info(self._world, result)
        if self.render_mode == "human":
            self.render()
        terminated, truncated = episode_end_of(result)
        return obs, float(result.reward[0]), terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        return self._render(self._world, self._last)

    def close(self) -> None:
        self._render.close()

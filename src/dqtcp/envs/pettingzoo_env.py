"""The PettingZoo environment of n UAVs, a thin layer over the engine."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from dqtcp.envs.gym_env import check_seed, episode_end, is_action, resolve_scenario, step_info
from dqtcp.envs.render import RENDER_FPS, RENDER_MODES, RenderSlot
from dqtcp.errors import DqtcpError
from dqtcp.world import engine, metrics, observation
from dqtcp.world.scenario import Scenario


def episode_info(finished: dict[str, float] | None) -> dict[str, float]:
    """The episode's metrics as flat info keys, NaN while it goes on (``finished`` is None)."""
    return {f"episode_{name}": math.nan if finished is None else finished[name] for name in metrics.EPISODE}


class TargetCoverageParallelEnv(ParallelEnv[str, NDArray[np.float32], int]):
    """n UAVs k-covering static targets, all acting at once (DQTCP's multi-UAV setting, docs/semantics.md).

    Agents are ``uav_0`` ... ``uav_{n-1}``; each has ``Discrete(6)`` actions (0 up, 1 down, 2 left,
    3 right, 4 scan, 5 stay) and the float32 observation of :mod:`dqtcp.world.observation` (its own cell,
    the others' offsets, each target's offset, in-range flag and last coverage degree, time left).
    Moves into the grid's edge, a cell another UAV holds, or a cell another UAV moves into are blocked.
    Each agent's reward is the team reward, or its difference reward with ``credit = "difference"``.
    ``state()`` is the global view: every UAV's cell and every target's cell and degree, scaled, and the
    time left. Every agent's ``info`` carries the world as in the Gymnasium environment
    (``uav_positions``, ``target_positions``, ``coverage_degree``, ``k_covered``, ``blocked_moves``).
    All agents finish together, terminated at ``max_steps`` (time left is observed, so the limit is
    terminal) or earlier by full coverage; never truncated.

    ``dqtcp.parallel_env(scenario="paper-kcov", **overrides)`` builds one; ``scenario`` is a Scenario
    or a preset name. Every step's ``info`` also holds the episode's metrics as flat numbers,
    ``episode_return``, ``episode_k_coverage``, ... (one per name of :data:`dqtcp.world.metrics.EPISODE`),
    NaN until the episode's last step: every step has the same keys and shapes, which is what TorchRL's
    ``PettingZooWrapper`` and BenchMARL need. ``metrics_info=False`` leaves them out.

    Version history: v1 (``dqtcp/TeamCoverage-v1``) reports the step limit as ``terminated`` and the
    metrics as flat keys at every step; v0 shared the Gymnasium env's id, reported the limit as
    ``truncated`` and held the metrics in a dict at the episode's end only.
    """

    metadata = {
        "name": "dqtcp_team_coverage_v1",
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | str | None = "paper-kcov",
        render_mode: str | None = None,
        metrics_info: bool = True,
        **overrides: Any,
    ) -> None:
        self.scenario = resolve_scenario(scenario, **overrides)
        self.metrics_info = metrics_info
        self._render = RenderSlot(render_mode, RENDER_FPS)
        self.render_mode = render_mode
        self.possible_agents = [f"uav_{i}" for i in range(self.scenario.n_uavs)]
        self._known = frozenset(self.possible_agents)
        self.agents: list[str] = []
        low, high = observation.obs_bounds(self.scenario)
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._act_space = spaces.Discrete(engine.N_ACTIONS)
        n, m = self.scenario.n_uavs, self.scenario.n_targets
        self.state_space = spaces.Box(0.0, 1.0, shape=(2 * n + 3 * m + 1,), dtype=np.float32)
        self._rng = np.random.default_rng()
        self._world = engine.World(self.scenario, batch=1, rng=self._rng)
        self._last: engine.StepResult | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._obs_space  # the same object on every call, as PettingZoo asks

    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self._known:
            raise DqtcpError(f"unknown agent {agent!r}; agents are {', '.join(self.possible_agents)}")

    @property
    def world(self) -> engine.World:
        """The engine batch (of one) behind this environment."""
        return self._world

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        check_seed(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._world.rng = self._rng
        self._world.reset()
        self._last = None
        self.agents = list(self.possible_agents)
        obs = observation.observe(self._world)[0]
        info = step_info(self._world, None)
        if self.metrics_info:
            info.update(episode_info(None))
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: info for a in self.agents}

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, NDArray[np.float32]], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        if not self.agents:
            raise DqtcpError("step() called on a finished episode; call reset() first")
        if not isinstance(actions, Mapping):
            raise DqtcpError(
                f"actions must be a dict from agent to action, as {{'uav_0': 4, ...}}; got {type(actions).__name__}"
            )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise DqtcpError(f"no action for {', '.join(missing)}; every live UAV acts each step")
        unknown = [a for a in actions if a not in self.agents]
        if unknown:
            raise DqtcpError(f"unknown agent {unknown[0]!r}; agents are {', '.join(self.agents)}")
        for agent in self.agents:
            if not is_action(self._act_space, actions[agent]):
                raise DqtcpError(
                    f"action {actions[agent]!r} of {agent} is outside the action space Discrete(6) ({', '.join(engine.ACTIONS)})"
                )
        joint = np.array([[int(actions[a]) for a in self.possible_agents]])
        result = self._world.step(joint)
        self._last = result
        obs = observation.observe(self._world)[0]
        info = step_info(self._world, result)
        agents = self.agents
        rewards = {a: float(result.agent_rewards[0, i]) for i, a in enumerate(agents)}
        ended, cut = episode_end(result)
        terminated = dict.fromkeys(agents, bool(ended[0]))
        truncated = dict.fromkeys(agents, bool(cut[0]))
        observations = {a: obs[i] for i, a in enumerate(agents)}
        ended = info.pop("metrics", None)
        if self.metrics_info:
            info.update(episode_info(ended))
        infos = {a: info for a in agents}
        if result.ended():
            self.agents = []
        return observations, rewards, terminated, truncated, infos

    def state(self) -> NDArray[np.float32]:
        sc, w = self.scenario, self._world
        scale = np.array([sc.width - 1, sc.height - 1], dtype=np.float64)
        parts = [
            (w.uav_pos[0] / scale).ravel(),
            (w.target_pos[0] / scale).ravel(),
            w.degree[0] / sc.n_uavs,
            [(sc.max_steps - w.t[0]) / sc.max_steps],
        ]
        return np.concatenate(parts).astype(np.float32)

    def render(self) -> NDArray[np.uint8] | None:
        return self._render(self._world, self._last)

    def close(self) -> None:
        self._render.close()


def parallel_env(
    scenario: Scenario | str | None = "paper-kcov",
    render_mode: str | None = None,
    metrics_info: bool = True,
    **overrides: Any,
) -> TargetCoverageParallelEnv:
    """The PettingZoo ParallelEnv of a scenario (a Scenario or a preset name, with overrides)."""
    return TargetCoverageParallelEnv(scenario, render_mode=render_mode, metrics_info=metrics_info, **overrides)

"""A straightforward pure-Python implementation of the world's rules, one environment at a time.

It is what one would write without the vectorised engine: lists, loops and ifs. The throughput
benchmark measures it as a reference point (the world, and :class:`ReferenceEnv`, a Gymnasium env on
it), and tests/test_reference.py checks that it agrees with the engine step by step, so the two readings of docs/semantics.md keep each other honest. It lives with the
benchmarks so that imports run one way only: tests import benchmarks, never the other way.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from dqtcp.world.scenario import Scenario

MOVES = ((0, 1), (0, -1), (-1, 0), (1, 0), (0, 0), (0, 0))
SCAN = 4


class ReferenceWorld:
    """One environment: UAV cells, target cells, and the step of docs/semantics.md."""

    def __init__(self, scenario: Scenario, targets: list[tuple[int, int]]) -> None:
        self.sc = scenario
        self.targets = list(targets)
        self.reset()

    def reset(self) -> None:
        self.uavs = [tuple(c) for c in self.sc.start_cells]
        self.t = 0

    def step(self, actions: list[int]) -> tuple[float, list[int], list[bool], bool]:
        """Apply one joint action; return the team reward, coverage degrees, blocked flags and the end."""
        sc = self.sc
        wanted = []
        for (x, y), a in zip(self.uavs, actions):
            dx, dy = MOVES[a]
            nx, ny = x + dx, y + dy
            moving = a < SCAN
            inside = 0 <= nx < sc.width and 0 <= ny < sc.height
            wanted.append((nx, ny) if moving and inside else None)
        new, blocked = [], []
        for i, (cell, a) in enumerate(zip(self.uavs, actions)):
            dest = wanted[i]
            ok = dest is not None
            if ok:
                for j, other in enumerate(self.uavs):
                    if j != i and (other == dest or wanted[j] == dest):
                        ok = False
                        break
            new.append(dest if ok else cell)
            blocked.append(a < SCAN and not ok)
        self.uavs = new
        degree = []
        for tx, ty in self.targets:
            c = 0
            for (x, y), a in zip(self.uavs, actions):
                senses = sc.sensing == "always" or a == SCAN
                if senses and math.sqrt((x - tx) ** 2 + (y - ty) ** 2) <= sc.radius:
                    c += 1
            degree.append(c)
        reward = 0.0
        for c in degree:
            reward += sc.reward_k if c >= sc.k else sc.reward_partial if c >= 1 else sc.penalty_uncovered
        self.t += 1
        return reward, degree, blocked, self.t >= sc.max_steps


class ReferenceEnv(gym.Env[NDArray[np.float32], np.int64]):
    """A Gymnasium env of one UAV written plainly over :class:`ReferenceWorld`: the bar the engine's env
    is measured against on one environment at a time (``benchmarks.engine_throughput``).

    It gives the observation of :mod:`dqtcp.world.observation` (own cell, each target's offset, in-range
    flag and degree / n, time left) and the info keys of dqtcp's env, with a random layout of distinct
    free cells at every reset when the scenario asks for one (tests/test_reference.py checks the
    observations against the engine's)."""

    def __init__(self, scenario: Scenario, targets: list[tuple[int, int]] | None = None) -> None:
        """``targets``: the layout when the scenario's is not random (``dqtcp.world.layouts.fixed_layout``)."""
        self.sc = scenario
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2 + 4 * scenario.n_targets + 1,), dtype=np.float32)
        self.action_space = spaces.Discrete(6)
        start = set(scenario.start_cells)
        self.free = [(x, y) for y in range(scenario.height) for x in range(scenario.width) if (x, y) not in start]
        self.world = ReferenceWorld(scenario, targets or self.free[: scenario.n_targets])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if self.sc.layout == "random":
            picks = self.np_random.choice(len(self.free), size=self.sc.n_targets, replace=False)
            self.world.targets = [self.free[i] for i in picks]
        self.world.reset()
        self.degree = [0] * self.sc.n_targets
        self.blocked = [False]
        self.ep_return, self.kcov_sum, self.ep_blocked = 0.0, 0.0, 0
        return self._obs(), self._info(None)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is outside Discrete(6)")
        reward, self.degree, self.blocked, done = self.world.step([int(action)])
        kcov = sum(c >= self.sc.k for c in self.degree) / self.sc.n_targets
        self.ep_return += reward
        self.kcov_sum += kcov
        self.ep_blocked += sum(self.blocked)
        metrics = None
        if done:
            metrics = {
                "return": self.ep_return,
                "k_coverage": kcov,
                "mean_k_coverage": self.kcov_sum / self.world.t,
                "coverage_1": sum(c >= 1 for c in self.degree) / self.sc.n_targets,
                "blocked_moves": float(self.ep_blocked),
                "steps": float(self.world.t),
            }
        return self._obs(), reward, done, False, self._info(metrics)

    def _obs(self) -> NDArray[np.float32]:
        sc, (x, y) = self.sc, self.world.uavs[0]
        w, h = sc.width - 1, sc.height - 1
        values = [x / w, y / h]
        for (tx, ty), c in zip(self.world.targets, self.degree):
            near = math.sqrt((tx - x) ** 2 + (ty - y) ** 2) <= sc.radius
            values += [(tx - x) / w, (ty - y) / h, float(near), c / sc.n_uavs]
        values.append((sc.max_steps - self.world.t) / sc.max_steps)
        return np.array(values, dtype=np.float32)

    def _info(self, metrics: dict[str, float] | None) -> dict[str, Any]:
        info: dict[str, Any] = {
            "uav_positions": np.array(self.world.uavs),
            "target_positions": np.array(self.world.targets),
            "coverage_degree": np.array(self.degree),
            "k_covered": np.array([c >= self.sc.k for c in self.degree]),
            "blocked_moves": np.array(self.blocked),
            "step": self.world.t,
        }
        if metrics is not None:
            info["metrics"] = metrics
        return info

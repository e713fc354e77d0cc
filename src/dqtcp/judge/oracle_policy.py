"""The oracle as a policy: each layout's optimal plan, played step by step (for renders and checks)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dqtcp.judge.oracle import solve_single
from dqtcp.judge.team_oracle import episode_optimum
from dqtcp.world import engine
from dqtcp.world.engine import WorldView
from dqtcp.world.observation import view_of
from dqtcp.world.scenario import Scenario


class OraclePolicy:
    """The oracle's optimal plan of each layout, step by step: the dynamic program's with one UAV, the
    team episode program's with several (the best plan found within ``time_limit`` seconds)."""

    def __init__(self, scenario: Scenario, time_limit: float = 60.0) -> None:
        self.scenario = scenario
        self.time_limit = time_limit
        self._plans: dict[bytes, NDArray[np.int64]] = {}

    def plan(self, targets: NDArray[np.int64]) -> NDArray[np.int64]:
        """The joint plan (T, n) for one layout, solved once and kept."""
        key = targets.tobytes()
        if key not in self._plans:
            if self.scenario.n_uavs == 1:
                actions = np.array(solve_single(self.scenario, targets).actions, dtype=np.int64)[:, None]
            else:
                actions = episode_optimum(self.scenario, targets, time_limit=self.time_limit).actions
            self._plans[key] = actions.reshape(-1, self.scenario.n_uavs)
        return self._plans[key]

    def act(self, obs: NDArray[np.float32], world: WorldView | None = None) -> NDArray[np.int64]:
        world = world if world is not None else view_of(obs, self.scenario)
        out = np.full((len(obs), self.scenario.n_uavs), engine.SCAN, dtype=np.int64)
        for b, layout in enumerate(world.target_pos):
            t = int(world.t[b])
            plan = self.plan(layout)
            if t < len(plan):
                out[b] = plan[t]
        return out

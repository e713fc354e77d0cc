"""A straightforward pure-Python implementation of the world's rules, one environment at a time.

It is what one would write without the vectorised engine: lists, loops and ifs. The throughput
benchmark measures it as a reference point, and tests/test_reference.py checks that it agrees with the
engine step by step, so the two readings of docs/semantics.md keep each other honest. It lives with the
benchmarks so that imports run one way only: tests import benchmarks, never the other way.
"""

from __future__ import annotations

import math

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

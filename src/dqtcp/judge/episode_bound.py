"""A bound on a team's episode return at any team size: each step's best placement on the cells the team can reach by then.

The team episode program (:mod:`dqtcp.judge.team_oracle`) is exact, but past a few UAVs it proves
nothing in a minute, and the static placement bound (the best placement at every step) ignores the
way out, which at 64 UAVs on a 64 x 64 grid is a third of the episode. This bound keeps the way out.

Why it holds: to sense at step t (counted from 0) a UAV scans from a cell at most t moves from its
start, around no-fly cells (a scan is not a move; with ``sensing = 'always'`` the move and the sensing
share a step, so t + 1). So the step earns at most the best placement of the n UAVs, one per cell, on
the cells some UAV can reach by then: a placement program over those cells alone. Sets of reachable
cells only grow, so one program per distinct set answers every step. Energy costs, batteries and lost
UAVs only take away, so the bound holds with them too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from dqtcp.judge.degree_reward import need_growing_rewards
from dqtcp.judge.team_oracle import NODE_LIMIT
from dqtcp.policies.pilot import grid_distances
from dqtcp.policies.placement import best_placement, cover_matrix
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class EpisodeBound:
    """An upper bound on the team's episode return on one layout, step by step."""

    value: float
    """The bound on the episode return."""
    per_step: NDArray[np.float64]
    """(T,) the bound on each step's team reward."""
    proven: bool
    """Every placement program was solved to optimality; where the work limit stopped one, its proven
    bound stands in (the bound still holds, a little looser)."""


def episode_bound(
    scenario: Scenario, targets: NDArray[np.integer] | None = None, node_limit: int = NODE_LIMIT
) -> EpisodeBound:
    """The reach bound on the team's episode return on ``targets`` (the scenario's own layout by default)."""
    need_growing_rewards(scenario, "the episode bound")
    sc = scenario
    layout = np.asarray(fixed_layout(sc) if targets is None else targets, dtype=np.int64).reshape(-1, 2)
    cells, covers = cover_matrix(sc, layout)
    reach = np.min([grid_distances(sc, start) for start in set(sc.start_cells)], axis=0)[cells[:, 0], cells[:, 1]]
    useful = covers.any(1)
    shared = 0 if sc.sensing == "scan" else 1
    nothing = float(len(layout) * sc.penalty_uncovered)
    per_step = np.empty(sc.max_steps)
    solved: dict[int, tuple[float, bool]] = {}  # reachable useful cells -> (the step bound, proven)
    for t in range(sc.max_steps):
        allowed = reach <= t + shared
        count = int((allowed & useful).sum())
        if count not in solved:
            if count == 0:
                solved[count] = (nothing, True)
            else:
                best = best_placement(sc, layout, "reward", useful_only=True, allowed=allowed, node_limit=node_limit)
                solved[count] = (best.step_reward if best.bound is None else best.bound, best.bound is None)
        per_step[t] = solved[count][0]
    value = float(per_step.sum())
    if sc.terminate_on_full_coverage:  # an episode that ends early earns one of the sums up to its end
        value = float(np.cumsum(per_step).max())
    return EpisodeBound(value, per_step, all(proven for _, proven in solved.values()))

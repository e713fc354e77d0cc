"""The oracle's values that ``dqtcp plot`` draws as lines where the runs did not record them.

A finished run records its optimum and its largest k-coverage in ``summary.json``, and its figures draw
those (:mod:`dqtcp.rundir.plots`). A run still training, or killed, has no summary yet; and two lines
need a program of their own: a team's bound (the best placement every step) and the k-coverage a team
can reach at the last step, travel included. This module solves for them, on request only.
"""

from __future__ import annotations

from collections.abc import Collection

from dqtcp.judge import oracle
from dqtcp.judge.team_oracle import reachable_k_covered
from dqtcp.world.scenario import Scenario

REACH_SECONDS = 10.0
"""The time the k-coverage program gets (the shortcut of :func:`reachable_k_covered` answers most
layouts at once)."""


def solved_values(scenario: Scenario, recorded: Collection[str] = ()) -> dict[str, float | bool]:
    """The oracle's values for runs of ``scenario``, where a fixed layout makes each one number and the
    runs did not record it (``recorded`` names what they did: ``optimum``, ``k_coverage_max``):
    ``optimum`` (one UAV), ``bound`` (a team's best placement every step), ``k_max`` (the largest
    fraction of targets k-covered at once), and ``reachable`` with ``reachable_proven`` (the fraction any
    team k-covers at the last step, or the solver's bound where it is not proven)."""
    sc = scenario
    out: dict[str, float | bool] = {}
    if sc.layout == "random":
        return out
    if sc.n_uavs == 1:
        if "optimum" not in recorded:
            out["optimum"] = oracle.optimal_return(sc)
    else:
        out["bound"] = oracle.best_placement(sc).step_reward * sc.max_steps
    if "k_coverage_max" not in recorded:
        out["k_max"] = oracle.best_placement(sc, objective="k_coverage").k_fraction
    if sc.battery > 0 or sc.energy_cost != 0 or sc.terminate_on_full_coverage:
        return out
    if oracle.rewards_grow_with_coverage(sc):
        plan = reachable_k_covered(sc, time_limit=REACH_SECONDS)
        out["reachable"] = (plan.value if plan.optimal else plan.bound) / max(1, sc.n_targets)
        out["reachable_proven"] = bool(plan.optimal)
    return out

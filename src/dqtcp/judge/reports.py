"""What ``dqtcp evaluate`` and ``dqtcp oracle`` report, as plain data: the command only parses and prints.

Each function here solves, plays and writes what its report names (the per-layout CSV and histogram of
an evaluation on layouts), and hands back a dict that JSON takes as it is.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.files import atomic_write
from dqtcp.judge import heldout, optima_cache, oracle, team_oracle
from dqtcp.judge.episode_bound import episode_bound
from dqtcp.judge.evaluate import Episodes, run_episodes
from dqtcp.judge.path_bound import path_bound
from dqtcp.policies.placement import rewards_grow_with_coverage
from dqtcp.policies.protocol import Policy
from dqtcp.world import metrics
from dqtcp.world.layouts import fixed_layout
from dqtcp.world.scenario import Scenario

TEAM_COLUMNS = ("episode_optimum", "episode_bound", "k_coverage_reachable", "episode_proven")
"""The per-layout columns a team's episode optima add to ``heldout.csv``."""


def shape(scenario: Scenario) -> dict[str, int]:
    """The settings that say which task was played."""
    return {key: getattr(scenario, key) for key in ("n_uavs", "k", "n_targets", "width", "height", "max_steps")}


def episodes_report(
    scenario: Scenario, policy: Policy, episodes: int, seed: int, team_limit: float | None = None
) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """Means over ``episodes`` episodes of ``policy`` with their judge's scores, and each one's spread
    (``team_limit``: seconds per team episode program, when the team's optima are asked for)."""
    played = run_episodes(scenario, policy, episodes, seed=seed, team_oracle=team_limit, progress=True)
    return played.summary(), played.spread()


def layouts_report(
    scenario: Scenario,
    policy: Policy,
    layouts: NDArray[np.int64],
    seed: int,
    out: Path,
    title: str,
    team_limit: float | None = None,
) -> dict[str, Any]:
    """``policy`` on each of ``layouts``, scored against its oracle: the summary of the per-layout
    scores, the team's means, ``k_coverage_ratio`` and ``return`` with their intervals. Writes
    ``heldout.png`` (the scores' histogram) and ``heldout.csv`` (one row per layout) to ``out``."""
    played = heldout.run(scenario, policy, layouts, seed=seed, team_oracle=team_limit, progress=True)
    name, values = heldout.scores(played)
    means, spread = played.summary(), played.spread()["ci95"]
    report: dict[str, Any] = {"score": name, **heldout.summarize(values)}
    report.update({k: v for k, v in means.items() if k in metrics.TEAM or k.startswith("episodes_")})
    if played.team is not None:
        report["proven"] = played.team.proven.tolist()  # per layout, in the order of heldout.csv
    report.update({k: {"mean": means[k], "ci95": spread[k]} for k in ("k_coverage_ratio", "return") if k in means})
    report["histogram"] = str(heldout.histogram(values, name, out / "heldout.png", title))
    report["per_layout"] = str(write_layout_scores(out / "heldout.csv", name, values, played))
    return report


def write_layout_scores(path: Path, name: str, values: NDArray[np.float64], played: Episodes) -> Path:
    """One CSV row per layout: its score, return, k-coverage, the team's optima where solved, and its targets."""
    team = played.team
    extra = [] if team is None else [team.optimum, team.bound, team.k_max, team.proven.astype(float)]
    rows = [
        ",".join(["layout", name, "return", "k_coverage", *TEAM_COLUMNS[: len(extra)], "targets"]),
        *(
            ",".join([str(i), *(f"{float(v):.6g}" for v in row[:-1]), " ".join(f"{x}:{y}" for x, y in row[-1])])
            for i, row in enumerate(
                zip(values, played.metrics["return"], played.metrics["k_coverage"], *extra, played.layouts)
            )
        ),
    ]
    atomic_write(path, ("\n".join(rows) + "\n").encode())
    return path


def oracle_report(scenario: Scenario, time_limit: float, episode: bool = False) -> dict[str, Any]:
    """What the oracles say of one scenario: the best static placements (by reward, by k-coverage), the
    return bound they give, the single UAV's exact plan, or for a team the reach and path bounds (travel
    included, :mod:`dqtcp.judge.episode_bound`, :mod:`dqtcp.judge.path_bound`) and with ``episode`` its
    episode optima (with batteries, the path bound with the charge counted instead). ``time_limit`` caps
    each program, in seconds."""
    placement = oracle.best_placement(scenario, time_limit=time_limit)
    most = oracle.best_placement(scenario, objective="k_coverage", time_limit=time_limit)
    step = placement.step_reward if placement.bound is None else placement.bound
    report: dict[str, Any] = {
        "placement": placement.to_dict(),
        "k_coverage_max": most.k_fraction,
        "k_coverage_placement": most.to_dict(),
        "return_bound": step * scenario.max_steps,
        "bounds_only": scenario.energy and not (scenario.n_uavs == 1 and oracle.tracks_battery(scenario)),
    }
    if scenario.n_uavs == 1:
        report["single"] = oracle.solve_single(scenario).to_dict()
    elif rewards_grow_with_coverage(scenario):
        reach = episode_bound(scenario)
        report["return_bound_reach"] = reach.value
        report["return_bound_reach_proven"] = reach.proven
        if not scenario.terminate_on_full_coverage:
            # Counting the charge takes minutes where it is fine-grained (energy-kcov: 801 levels a cell),
            # so batteries are counted on request (episode); without them the bound holds too, only looser.
            counted = scenario.energy and episode
            paths = path_bound(scenario if counted else scenario.replace(battery=0.0), progress=True)
            report["return_bound_paths"] = paths.value
            report["return_bound_paths_converged"] = paths.converged
            report["return_bound_paths_batteries"] = counted
    if scenario.n_uavs > 1 and episode and not scenario.energy:
        layout = fixed_layout(scenario)
        for name, objective in (("episode", "reward"), ("episode_k_coverage", "k_coverage")):
            report[name] = _episode_plan(scenario, layout, objective, time_limit).to_dict()
    return report


def _episode_plan(
    scenario: Scenario, layout: NDArray[np.int64], objective: str, time_limit: float
) -> team_oracle.TeamPlan:
    """The team's episode plan of one layout, kept on disk where any machine would give it again."""
    return optima_cache.kept(
        scenario,
        layout,
        f"episode:{objective}",
        team_oracle.NODE_LIMIT,
        lambda: team_oracle.episode_optimum(scenario, layout, objective=objective, time_limit=time_limit),
    )

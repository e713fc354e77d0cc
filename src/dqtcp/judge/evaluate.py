"""Running a policy for whole episodes and judging it against the oracle."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from numpy.typing import NDArray

from dqtcp.judge import optima_cache, oracle
from dqtcp.judge.team_oracle import NODE_LIMIT, TeamPlan, episode_optimum, reachable_k_covered
from dqtcp.policies.protocol import Policy
from dqtcp.policies.rollout import Played, play
from dqtcp.world import engine
from dqtcp.world.layouts import Pool
from dqtcp.world.metrics import TEAM, mean_interval
from dqtcp.world.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class TeamOptima:
    """The team's episode optima of a batch of layouts, travel and blocking included (the integer
    program of :mod:`dqtcp.judge.team_oracle`): what any team could have earned in those episodes."""

    optimum: NDArray[np.float64]
    """(E,) the best episode return found for each layout."""
    bound: NDArray[np.float64]
    """(E,) the solver's bound on it (equal where proven)."""
    k_max: NDArray[np.float64]
    """(E,) the largest fraction of targets any team can k-cover at the last step (proven where
    ``k_proven``)."""
    proven: NDArray[np.bool_]
    """(E,) both answers proven within the limits (the end k-coverage by the program, or at once
    where the greedy episode reaches the static maximum)."""
    timed_out: NDArray[np.bool_] | None = None
    """(E,) where the wall-clock cap, not the node limit, stopped a program: the one answer a loaded
    machine may give otherwise."""

    @classmethod
    def of(
        cls, scenario: Scenario, layouts: NDArray[np.int64], time_limit: float, progress: bool = False
    ) -> TeamOptima:
        """Solve both programs for each layout (at most ``time_limit`` seconds each)."""
        from tqdm import tqdm

        rows = []
        for layout in tqdm(layouts, desc="episode optima", unit="layout", disable=not progress, leave=False):
            best = _team_plan(scenario, layout.tobytes(), "reward", time_limit)
            most = _most_k_covered(scenario, layout.tobytes(), time_limit)
            rows.append(
                (
                    best.value,
                    best.bound,
                    most.k_covered_end / max(1, scenario.n_targets),
                    best.optimal and most.optimal,
                    "time" in (best.stopped_by, most.stopped_by),
                )
            )
        optimum, bound, k_max, proven, timed_out = (np.array(col) for col in zip(*rows))
        return cls(
            optimum.astype(np.float64),
            bound.astype(np.float64),
            k_max.astype(np.float64),
            proven.astype(bool),
            timed_out.astype(bool),
        )


@dataclasses.dataclass(frozen=True)
class Episodes:
    """Per-episode results of a batch of episodes."""

    scenario: Scenario
    metrics: dict[str, NDArray[np.float64]]
    """Each metric of :data:`dqtcp.world.engine.METRICS`, one value per episode."""
    layouts: NDArray[np.int64]
    """(E, m, 2) the target cells of each episode."""
    optimum: NDArray[np.float64] | None
    """(E,) the oracle's optimal return of each layout, where an oracle applies (one UAV)."""
    k_max: NDArray[np.float64] | None = None
    """(E,) the largest fraction of targets the n UAVs can k-cover at once on each layout."""
    team: TeamOptima | None = None
    """Each layout's team episode optimum (several UAVs), where it was asked for."""

    @property
    def optimality(self) -> NDArray[np.float64] | None:
        """(E,) optimality score of each episode, where an oracle applies."""
        if self.optimum is None:
            return None
        return engine.optimality_score(self.metrics["return"], self.optimum, self.scenario)

    @property
    def k_coverage_ratio(self) -> NDArray[np.float64] | None:
        """(E,) k-coverage achievement over the oracle's maximum of each layout (1 where even the
        oracle k-covers nothing), where the maximum was computed."""
        if self.k_max is None:
            return None
        reachable = self.k_max > 0
        return np.where(reachable, self.metrics["k_coverage"] / np.where(reachable, self.k_max, 1.0), 1.0)

    def _team_scores(self) -> dict[str, NDArray[np.float64]]:
        """Against the team's episode optima: the optimum, the return's optimality score over it, the
        reachable end k-coverage and the achievement over it, the share of layouts proven, the score over
        the proven layouts alone (NaN on the others) and the score against the bound on all of them."""
        team = self.team
        if team is None:
            return {}
        reachable = team.k_max > 0
        end = self.metrics["k_coverage"] / np.where(reachable, team.k_max, 1.0)
        score = engine.optimality_score(self.metrics["return"], team.optimum, self.scenario)
        scores = {
            "episode_optimum": team.optimum,
            "episode_bound": team.bound,
            "episode_optimality": score,
            "k_coverage_reachable": team.k_max,
            "k_coverage_over_reachable": np.where(reachable, end, 1.0),
            "episode_proven": team.proven.astype(np.float64),
            "episode_optimality_proven": np.where(team.proven, score, np.nan),
            "episode_optimality_bound": engine.optimality_score(self.metrics["return"], team.bound, self.scenario),
        }
        assert tuple(scores) == TEAM
        return scores

    def spread(self) -> dict[str, dict[str, float]]:
        """Each per-episode metric's (and score's) standard deviation and the half-width of the 95%
        interval of its mean, over the episodes: what the mean of :meth:`summary` is worth."""
        values = dict(self.metrics)
        if self.optimality is not None:
            values["optimality"] = self.optimality
        if self.k_coverage_ratio is not None:
            values["k_coverage_ratio"] = self.k_coverage_ratio
        values.update({k: v[~np.isnan(v)] for k, v in self._team_scores().items()})  # the proven ones, where marked
        return {
            "std": {k: float(np.std(v, ddof=1)) if len(v) > 1 else math.nan for k, v in values.items()},
            "ci95": {k: mean_interval(v)[1] for k, v in values.items()},
        }

    def summary(self) -> dict[str, float]:
        """Means over the episodes (and the oracle's mean optimum and the mean optimality score)."""
        out = Played(self.metrics, self.layouts).summary()
        score = self.optimality
        if self.optimum is not None and score is not None:
            out["optimum"] = float(self.optimum.mean())
            out["optimality"] = float(score.mean())
            if self.scenario.energy and not oracle.tracks_battery(self.scenario):
                out["optimum_is_bound"] = 1.0  # the battery is not tracked: an upper bound
        ratio = self.k_coverage_ratio
        if self.k_max is not None and ratio is not None:
            out["k_coverage_max"] = float(self.k_max.mean())
            out["k_coverage_ratio"] = float(ratio.mean())
        for name, values in self._team_scores().items():
            known = values[~np.isnan(values)]
            out[name] = float(known.mean()) if len(known) else math.nan
        if self.team is not None:
            out["episodes_proven"] = float(self.team.proven.sum())
            if self.team.timed_out is not None:
                out["episodes_timed_out"] = float(self.team.timed_out.sum())
        return out


def run_episodes(
    scenario: Scenario,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    with_oracle: bool = True,
    pool: Pool = "train",
    layouts: NDArray[np.int64] | None = None,
    team_oracle: float | None = None,
    progress: bool = False,
) -> Episodes:
    """Run ``episodes`` episodes of ``policy`` side by side (:func:`dqtcp.policies.rollout.play`), and
    judge them: each layout's optimum, where an oracle applies, beside what was played.

    With a random layout, each episode's targets come from ``seed`` and ``pool`` ('heldout': only
    layouts training never meets); ``layouts`` (E, m, 2) gives each episode's targets instead.
    ``team_oracle`` (several UAVs): also solve each layout's team episode optima, at most that many
    seconds per program (minutes per layout at the paper's size; kept per layout).
    """
    played = play(scenario, policy, episodes, seed=seed, pool=pool, layouts=layouts)
    layouts, metrics = played.layouts, played.metrics
    optimum = k_max = None
    if with_oracle:
        if scenario.n_uavs == 1:
            optimum = np.array([_optimal_return(scenario, layout.tobytes()) for layout in layouts])
        k_max = np.array([_k_max(scenario, layout.tobytes()) for layout in layouts])
    team = None
    if team_oracle is not None and scenario.n_uavs > 1:
        team = TeamOptima.of(scenario, layouts, team_oracle, progress)
    return Episodes(scenario=scenario, metrics=metrics, layouts=layouts, optimum=optimum, k_max=k_max, team=team)


def _layout(scenario: Scenario, key: bytes) -> NDArray[np.int64]:
    return np.frombuffer(key, dtype=np.int64).reshape(scenario.n_targets, 2)


@functools.lru_cache(maxsize=4096)
def _optimal_return(scenario: Scenario, layout: bytes) -> float:
    """The single-UAV optimum of a layout, kept: evaluations during training meet the same layouts."""
    return oracle.optimal_return(scenario, _layout(scenario, layout))


@functools.lru_cache(maxsize=4096)
def _k_max(scenario: Scenario, layout: bytes) -> float:
    """The largest k-coverable fraction of a layout, kept (in memory and on disk) like the optimum."""
    targets = _layout(scenario, layout)
    count = optima_cache.kept_count(scenario, targets, "max_k_covered", lambda: oracle.max_k_covered(scenario, targets))
    return count / max(1, scenario.n_targets)


@functools.lru_cache(maxsize=1024)
def _team_plan(scenario: Scenario, layout: bytes, objective: str, time_limit: float) -> TeamPlan:
    """A layout's team episode plan, kept (in memory and on disk): a policy and its baselines are judged
    on the same layouts."""
    targets = _layout(scenario, layout)
    return optima_cache.kept(
        scenario,
        targets,
        f"episode:{objective}",
        NODE_LIMIT,
        lambda: episode_optimum(scenario, targets, objective=objective, time_limit=time_limit),
    )


@functools.lru_cache(maxsize=1024)
def _most_k_covered(scenario: Scenario, layout: bytes, time_limit: float) -> TeamPlan:
    """A layout's reachable end k-coverage and a plan reaching it, kept like the episode optimum."""
    targets = _layout(scenario, layout)
    return optima_cache.kept(
        scenario,
        targets,
        "reachable",
        NODE_LIMIT,
        lambda: reachable_k_covered(scenario, targets, time_limit=time_limit),
    )


def judged_summary(scenario: Scenario, policy: Policy, episodes: int, seed: int, pool: Pool) -> dict[str, float]:
    """The judge's :class:`~dqtcp.policies.rollout.Evaluator`: the means of :func:`run_episodes`, with
    the oracle's optimum and the scores against it."""
    return run_episodes(scenario, policy, episodes, seed=seed, pool=pool).summary()

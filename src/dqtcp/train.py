"""Training DQN UAVs over the vectorised engine: the whole loop, top to bottom.

B environments are stepped together; the learner (:mod:`dqtcp.learners`: independent DQNs, one shared
DQN, or VDN) picks every UAV's action, stores the step and takes its gradient steps. Episodes are
counted over the batch, so the count grows by up to B per step.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dqtcp import engine
from dqtcp.config import RunConfig
from dqtcp.evaluate import run_episodes
from dqtcp.learners import Learner, make_learner
from dqtcp.observation import observe
from dqtcp.runs import RunWriter


@dataclasses.dataclass
class TrainResult:
    """What a finished training run hands back (the run folder holds the same, as files)."""

    learner: Learner
    episodes: int
    wall_time: float
    evaluations: list[dict[str, float]]
    """Greedy evaluations during training, each with its ``episode`` and ``wall_time``."""

    @property
    def final(self) -> dict[str, float]:
        """The last greedy evaluation."""
        return self.evaluations[-1]

    def first_reaching(self, key: str, threshold: float) -> dict[str, float] | None:
        """The first evaluation whose ``key`` reached ``threshold``, if any."""
        return next((e for e in self.evaluations if e.get(key, -math.inf) >= threshold), None)


def seeds(seed: int) -> dict[str, int]:
    """Independent seeds for each random stream of a run, all derived from one."""
    names = ("world", "act", "replay", "eval", "agents")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {name: int(child.generate_state(1)[0]) for name, child in zip(names, children)}


def new_learner(config: RunConfig) -> Learner:
    """The run's learner with its initial weights (the same for the same seed)."""
    return make_learner(config, seeds(config.train.seed)["agents"])


def train(
    config: RunConfig,
    out: Path | None = None,
    progress: bool = True,
    stop: Callable[[TrainResult], bool] | None = None,
) -> TrainResult:
    """Train the configured learner on ``config``; write a run folder to ``out`` when given.

    ``stop`` is asked after every greedy evaluation and ends training early when it returns true
    (benchmarks use it to time how long a run takes to reach a quality).
    """
    sc, tc = config.scenario, config.train
    torch.set_num_threads(tc.threads)
    seed = seeds(tc.seed)
    act_rng = np.random.default_rng(seed["act"])
    replay_rng = np.random.default_rng(seed["replay"])
    world = engine.World(sc, batch=tc.num_envs, seed=seed["world"])
    learner = new_learner(config)
    writer = RunWriter(out, config) if out is not None else None
    result = TrainResult(learner=learner, episodes=0, wall_time=0.0, evaluations=[])
    bar = _progress(tc.episodes, progress)
    start = time.perf_counter()
    next_eval = tc.eval_every or tc.episodes
    recent: list[float] = []
    losses = [math.nan] * sc.n_uavs
    best: tuple[float, dict[str, Any]] | None = None
    visits = np.zeros((sc.width, sc.height), dtype=np.int64)

    obs = observe(world)
    while result.episodes < tc.episodes:
        actions, epsilons = learner.act(obs, result.episodes, act_rng)
        step = world.step(actions)
        np.add.at(visits, (world.uav_pos[..., 0].ravel(), world.uav_pos[..., 1].ravel()), 1)
        next_obs = observe(world)
        learner.store(obs, actions, step, next_obs)

        if step.done.any():
            finished, per_uav = world.episode_metrics(), world.agent_metrics()
            for env in np.flatnonzero(step.done):
                result.episodes += 1
                row = {name: float(values[env]) for name, values in finished.items()}
                recent = [*recent, row["return"]][-100:]
                if writer is not None:
                    uavs = {name: values[env].tolist() for name, values in per_uav.items()}
                    writer.episode(result.episodes, row, uavs, epsilons, losses)
            world.reset(step.done)
            next_obs = observe(world)
            bar.update(int(step.done.sum()))
            bar.set_postfix(ret=f"{np.mean(recent):.0f}", eps=f"{epsilons[0]:.2f}", refresh=False)
        obs = next_obs

        losses = learner.update(replay_rng) or losses

        if result.episodes >= next_eval or result.episodes >= tc.episodes:
            next_eval = (result.episodes // tc.eval_every + 1) * tc.eval_every if tc.eval_every else tc.episodes
            report = evaluate_greedy(config, learner, seed["eval"])
            report.update(episode=float(result.episodes), wall_time=time.perf_counter() - start)
            result.evaluations.append(report)
            if writer is not None:
                writer.evaluation(report)
            if tc.keep_best and (best is None or report["return"] >= best[0]):
                best = (report["return"], copy.deepcopy(learner.state_dict()))
            if stop is not None and stop(result):
                break

    bar.close()
    if best is not None:
        learner.load_state_dict(best[1])
        report = evaluate_greedy(config, learner, seed["eval"])
        kept = next(e["episode"] for e in reversed(result.evaluations) if e["return"] == best[0])
        report.update(episode=float(result.episodes), wall_time=time.perf_counter() - start, kept_from=kept)
        result.evaluations.append(report)
        if writer is not None:
            writer.evaluation(report)
    result.wall_time = time.perf_counter() - start
    if writer is not None:
        writer.finish(learner, result.evaluations, result.wall_time, visits)
    return result


def evaluate_greedy(config: RunConfig, learner: Learner, seed: int) -> dict[str, float]:
    """Mean metrics of the learner's greedy policy over ``train.eval_episodes`` episodes."""
    episodes = run_episodes(config.scenario, learner.policy(), config.train.eval_episodes, seed=seed)
    return episodes.summary()


class _Quiet:
    def update(self, n: int = 1) -> None: ...
    def set_postfix(self, *args: object, **kwargs: object) -> None: ...
    def close(self) -> None: ...


def _progress(total: int, show: bool) -> Any:
    if not show:
        return _Quiet()
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="ep", desc="train", dynamic_ncols=True, mininterval=0.5)

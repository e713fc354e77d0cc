"""Training DQN agents over the vectorised engine: the whole loop, top to bottom.

Each UAV is its own DQN learner (the paper's independent DQTCP agents) with its own network, target
network and replay; B environments are stepped together, and every environment ends its episodes at
the same rate, so the episode count grows by up to B per step of the batch.
"""

from __future__ import annotations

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
from dqtcp.dqn import DQNAgent, epsilon_ladder, linear_epsilon
from dqtcp.evaluate import run_episodes
from dqtcp.observation import obs_size, observe
from dqtcp.policies import GreedyPolicy
from dqtcp.replay import ReplayBuffer
from dqtcp.runs import RunWriter


@dataclasses.dataclass
class TrainResult:
    """What a finished training run hands back (the run folder holds the same, as files)."""

    agents: list[DQNAgent]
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


def make_agents(config: RunConfig) -> list[DQNAgent]:
    """One fresh DQN agent per UAV, each with its own initial weights."""
    sc = config.scenario
    scale = config.agent.reward_scale or 1.0 / sc.max_abs_step_reward
    base = seeds(config.train.seed)["agents"]
    return [
        DQNAgent(obs_size(sc), engine.N_ACTIONS, config.agent, seed=base + i, reward_scale=scale)
        for i in range(sc.n_uavs)
    ]


def train(
    config: RunConfig,
    out: Path | None = None,
    progress: bool = True,
    stop: Callable[[TrainResult], bool] | None = None,
) -> TrainResult:
    """Train one DQN agent per UAV on ``config``; write a run folder to ``out`` when given.

    ``stop`` is asked after every greedy evaluation and ends training early when it returns true
    (benchmarks use it to time how long a run takes to reach a quality).
    """
    sc, ac, tc = config.scenario, config.agent, config.train
    torch.set_num_threads(tc.threads)
    seed = seeds(tc.seed)
    act_rng = np.random.default_rng(seed["act"])
    replay_rng = np.random.default_rng(seed["replay"])
    world = engine.World(sc, batch=tc.num_envs, seed=seed["world"])
    agents = make_agents(config)
    buffers = [ReplayBuffer(tc.buffer_size, tc.num_envs, obs_size(sc)) for _ in agents]
    writer = RunWriter(out, config) if out is not None else None
    result = TrainResult(agents=agents, episodes=0, wall_time=0.0, evaluations=[])
    bar = _progress(tc.episodes, progress)
    start = time.perf_counter()
    next_eval = tc.eval_every or tc.episodes
    recent: list[float] = []
    loss = math.nan

    obs = observe(world)
    while result.episodes < tc.episodes:
        epsilon = linear_epsilon(ac, result.episodes)
        rates = epsilon_ladder(epsilon, tc.num_envs, ac.epsilon_spread)
        actions = np.stack([agent.act(obs[:, i], rates, act_rng) for i, agent in enumerate(agents)], axis=1)
        step = world.step(actions)
        next_obs = observe(world)
        # Time left is in the observation, so the time limit is part of the MDP: no bootstrap past it.
        ended = step.done
        for i, buffer in enumerate(buffers):
            buffer.add(obs[:, i], actions[:, i], step.agent_rewards[:, i], next_obs[:, i], ended, ended)

        if ended.any():
            finished = world.episode_metrics()
            for env in np.flatnonzero(ended):
                result.episodes += 1
                row = {name: float(values[env]) for name, values in finished.items()}
                recent = ([*recent, row["return"]])[-100:]
                if writer is not None:
                    writer.episode(result.episodes, row, epsilon, loss)
            world.reset(ended)
            next_obs = observe(world)
            bar.update(int(ended.sum()))
            bar.set_postfix(ret=f"{np.mean(recent):.0f}", eps=f"{epsilon:.2f}", refresh=False)
        obs = next_obs

        if len(buffers[0]) >= max(tc.learning_starts, ac.batch_size) and buffers[0].filled >= ac.n_step:
            losses = [
                agent.update(buffer.sample(ac.batch_size, replay_rng, ac.n_step, ac.gamma))
                for _ in range(tc.updates_per_step)
                for agent, buffer in zip(agents, buffers)
            ]
            if losses:
                loss = float(np.mean(losses))

        if result.episodes >= next_eval or result.episodes >= tc.episodes:
            next_eval = (result.episodes // tc.eval_every + 1) * tc.eval_every if tc.eval_every else tc.episodes
            report = evaluate_greedy(config, agents, seed["eval"])
            report.update(episode=float(result.episodes), wall_time=time.perf_counter() - start)
            result.evaluations.append(report)
            if writer is not None:
                writer.evaluation(report)
            if stop is not None and stop(result):
                break

    bar.close()
    result.wall_time = time.perf_counter() - start
    if writer is not None:
        writer.finish(result.agents, result.evaluations, result.wall_time)
    return result


def evaluate_greedy(config: RunConfig, agents: list[DQNAgent], seed: int) -> dict[str, float]:
    """Mean metrics of the agents' greedy policy over ``train.eval_episodes`` episodes."""
    episodes = run_episodes(config.scenario, GreedyPolicy(agents), config.train.eval_episodes, seed=seed)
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

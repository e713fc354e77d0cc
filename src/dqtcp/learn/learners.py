"""The multi-UAV learners: how n UAVs' DQNs act, store experience and learn (``train.learner``).

- ``independent``: one DQN per UAV with its own parameters and replay, each learning from its own
  reward (the paper's DQTCP);
- ``shared``: one DQN for all UAVs, the UAV's index appended to its observation (parameter sharing);
- ``vdn``: one Q-network per UAV, trained together so that the sum of the chosen actions' values fits
  the team return (value decomposition, Sunehag et al. 2018);
- ``assign``: one network that plans who watches which targets (:mod:`dqtcp.learn.assignment`).

Each answers the same small protocol, so the training loop never asks which one it runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from dqtcp.config import SET_NETWORKS, AgentConfig, RunConfig
from dqtcp.learn.assignment import AssignmentLearner
from dqtcp.learn.dqn import DQNAgent, epsilon_greedy, epsilon_ladder, learning_rate, linear_epsilon
from dqtcp.learn.memory import replay_layout
from dqtcp.learn.networks import TargetFeatures, network_for
from dqtcp.learn.qlearning import QLearning, TDBatch
from dqtcp.learn.replay import Batch, ReplayBuffer
from dqtcp.learn.symmetry import MirroredQ, Symmetries
from dqtcp.policies.protocol import GreedyPolicy, Policy, QFunction, index_shape, with_index
from dqtcp.rundir.replay_files import Ring
from dqtcp.world import engine
from dqtcp.world.engine import WorldView
from dqtcp.world.observation import VectorLayout, obs_shape
from dqtcp.world.scenario import Scenario


class Saved(Ring, Protocol):
    """A replay as checkpoints see it: rows to save in chunks, or whole."""

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class Learner(Protocol):
    """What the training loop needs of a learner."""

    def act(
        self, obs: NDArray[np.float32], episode: int, rng: np.random.Generator, world: WorldView | None = None
    ) -> tuple[NDArray[np.int64], list[float]]:
        """Exploring actions (B, n) and each UAV's exploration rate after ``episode`` episodes (``world``,
        the worlds' view, is read by learners that plan from the layout; the others ignore it)."""
        ...

    def store(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        step: engine.StepResult,
        next_obs: NDArray[np.float32],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        """Keep one step of the batch; ``advice`` (B, n) holds a teacher's actions (NO_ADVICE where it
        gave none)."""
        ...

    def update(self, rng: np.random.Generator, episode: int) -> list[float] | None:
        """Gradient steps at the learning rate of ``episode`` episodes; each UAV's loss, or None before
        learning starts."""
        ...

    def task(self, scenario: Scenario) -> None:
        """Act and learn on ``scenario`` from now on: a task of the run's distribution (``[tasks]``)."""
        ...

    def policy(self) -> Policy:
        """The greedy policy of what has been learned."""
        ...

    def replays(self) -> Sequence[Saved]:
        """The replay buffers, in a fixed order (checkpoints save and restore them)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Networks, target networks, optimiser states and update counters."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def load_weights(self, state: dict[str, Any]) -> None:
        """Only what the greedy policy plays with (the online networks) from a :meth:`state_dict`: how a
        run's weights play another scenario than the one they were trained on."""
        ...


def _rates(config: AgentConfig, episode: int, batch: int) -> tuple[NDArray[np.float64], float]:
    epsilon = linear_epsilon(config, episode)
    return epsilon_ladder(epsilon, batch, config.epsilon_spread), epsilon


def _reward_scale(config: RunConfig) -> float:
    return config.agent.reward_scale or 1.0 / config.scenario.max_abs_step_reward


def _targets(agent: AgentConfig, scenario: Scenario) -> TargetFeatures | None:
    """Where the targets lie in the vector observation, for the set networks (None: another network)."""
    if agent.network not in SET_NETWORKS:
        return None
    layout = VectorLayout.of(scenario)
    return TargetFeatures(
        layout.targets.start, layout.n_targets, (scenario.width - 1, scenario.height - 1), layout.size
    )


def _sample(buffer: ReplayBuffer, agent: AgentConfig, symmetries: Symmetries | None, rng: np.random.Generator) -> Batch:
    batch = buffer.sample(agent.batch_size, rng, agent.n_step, agent.gamma)
    return symmetries.augment(batch, rng) if symmetries is not None else batch


def _symmetries(agent: AgentConfig, scenario: Scenario) -> Symmetries | None:
    return Symmetries.of(scenario) if agent.augment else None


def _greedy(net: nn.Module, agent: AgentConfig, scenario: Scenario) -> QFunction:
    """How greedy play rates a network's actions: as they are, or by their mean over the world's mirror
    images (``agent.symmetric_play``)."""
    return MirroredQ(net, Symmetries.of(scenario)) if agent.symmetric_play else _Net(net)


class _OneScenario:
    """The task of a learner whose networks are shaped by its scenario: that scenario alone (the config
    refuses ``[tasks]`` for these learners)."""

    config: RunConfig

    def task(self, scenario: Scenario) -> None:
        if scenario != self.config.scenario:
            raise ValueError(
                f"the {self.config.train.learner} learner plays its own scenario only; tasks need 'assign'"
            )


def _ready(buffer: ReplayBuffer, config: RunConfig, agent: AgentConfig) -> bool:
    return len(buffer) >= max(config.train.learning_starts, agent.batch_size) and buffer.filled >= agent.n_step


class IndependentLearner(_OneScenario):
    """One DQN per UAV, each with its own learning parameters, replay and reward."""

    def __init__(self, config: RunConfig, seed: int) -> None:
        sc = config.scenario
        self.config = config
        self.agents = [
            DQNAgent(
                obs_shape(sc),
                engine.N_ACTIONS,
                config.agent_for(i),
                seed=seed + i,
                reward_scale=_reward_scale(config),
                targets=_targets(config.agent_for(i), sc),
            )
            for i in range(sc.n_uavs)
        ]
        self.buffers = [ReplayBuffer(*spec) for spec in replay_layout(config)]
        self.symmetries = [_symmetries(config.agent_for(i), sc) for i in range(sc.n_uavs)]

    def act(
        self, obs: NDArray[np.float32], episode: int, rng: np.random.Generator, world: WorldView | None = None
    ) -> tuple[NDArray[np.int64], list[float]]:
        actions, epsilons = [], []
        for i, agent in enumerate(self.agents):
            rates, epsilon = _rates(agent.config, episode, obs.shape[0])
            actions.append(agent.act(obs[:, i], rates, rng))
            epsilons.append(epsilon)
        return np.stack(actions, axis=1), epsilons

    def store(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        step: engine.StepResult,
        next_obs: NDArray[np.float32],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        # Time left is in the observation, so the time limit is part of the MDP: no bootstrap past it.
        for i, buffer in enumerate(self.buffers):
            buffer.add(
                obs[:, i],
                actions[:, i],
                step.agent_rewards[:, i],
                next_obs[:, i],
                step.done,
                None if advice is None else advice[:, i],
            )

    def update(self, rng: np.random.Generator, episode: int) -> list[float] | None:
        if not _ready(self.buffers[0], self.config, self.agents[0].config):
            return None
        for agent in self.agents:
            agent.optimizer.lr = learning_rate(agent.config, episode)
        losses = np.zeros(len(self.agents))
        for _ in range(self.config.train.updates_per_step):
            for i, (agent, buffer) in enumerate(zip(self.agents, self.buffers)):
                cfg = agent.config
                losses[i] += agent.update(_sample(buffer, cfg, self.symmetries[i], rng))
        return (losses / max(1, self.config.train.updates_per_step)).tolist()

    def policy(self) -> GreedyPolicy:
        return GreedyPolicy([_greedy(a.online, a.config, self.config.scenario) for a in self.agents])

    def replays(self) -> list[ReplayBuffer]:
        return self.buffers

    def state_dict(self) -> dict[str, Any]:
        return {"agents": [a.state_dict() for a in self.agents]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        _load_list(self.agents, state, "agents")

    def load_weights(self, state: dict[str, Any]) -> None:
        _load_online(self.agents, state)


class SharedLearner(_OneScenario):
    """One DQN for every UAV; each UAV's one-hot index is part of its input."""

    def __init__(self, config: RunConfig, seed: int) -> None:
        sc = config.scenario
        self.config = config
        self.n = sc.n_uavs
        self.agent = DQNAgent(
            index_shape(obs_shape(sc), self.n),
            engine.N_ACTIONS,
            config.agent,
            seed=seed,
            reward_scale=_reward_scale(config),
            targets=_targets(config.agent, sc),
        )
        (spec,) = replay_layout(config)
        self.buffer = ReplayBuffer(*spec)
        self.symmetries = _symmetries(config.agent, sc)

    def act(
        self, obs: NDArray[np.float32], episode: int, rng: np.random.Generator, world: WorldView | None = None
    ) -> tuple[NDArray[np.int64], list[float]]:
        b = obs.shape[0]
        rates, epsilon = _rates(self.agent.config, episode, b)
        flat = _per_uav(obs)
        actions = self.agent.act(flat, np.repeat(rates, self.n), rng).reshape(b, self.n)
        return actions, [epsilon] * self.n

    def store(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        step: engine.StepResult,
        next_obs: NDArray[np.float32],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        ends = np.repeat(step.done, self.n)
        self.buffer.add(
            _per_uav(obs),
            actions.ravel(),
            step.agent_rewards.ravel(),
            _per_uav(next_obs),
            ends,
            None if advice is None else advice.ravel(),
        )

    def update(self, rng: np.random.Generator, episode: int) -> list[float] | None:
        cfg = self.agent.config
        if not _ready(self.buffer, self.config, cfg):
            return None
        self.agent.optimizer.lr = learning_rate(cfg, episode)
        steps = self.config.train.updates_per_step
        loss = sum(self.agent.update(_sample(self.buffer, cfg, self.symmetries, rng)) for _ in range(steps))
        return [loss / max(1, steps)] * self.n

    def policy(self) -> GreedyPolicy:
        return GreedyPolicy([_greedy(self.agent.online, self.agent.config, self.config.scenario)] * self.n, True)

    def replays(self) -> list[ReplayBuffer]:
        return [self.buffer]

    def state_dict(self) -> dict[str, Any]:
        return {"agents": [self.agent.state_dict()]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        _load_list([self.agent], state, "agents")

    def load_weights(self, state: dict[str, Any]) -> None:
        _load_online([self.agent], state)


class _Net:
    """A Q-network seen as a QFunction."""

    def __init__(self, net: nn.Module) -> None:
        self.net = net

    @torch.no_grad()
    def q_values(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        return self.net(torch.as_tensor(obs)).numpy()


class VDNLearner(_OneScenario):
    """Per-UAV Q-networks trained jointly: sum_i Q_i(o_i, a_i) fits the team's TD target.

    Each UAV explores with its own epsilon schedule; the joint update (learning rate, discount, batch,
    target network) uses the ``[agent]`` parameters, as there is one loss for the team.
    """

    def __init__(self, config: RunConfig, seed: int) -> None:
        sc, ac = config.scenario, config.agent
        self.config = config
        self.n = sc.n_uavs
        self.scale = _reward_scale(config)
        online: list[nn.Module] = []
        with torch.random.fork_rng(devices=[]):
            for i in range(self.n):
                torch.manual_seed(seed + i)
                online.append(network_for(ac, obs_shape(sc), engine.N_ACTIONS, _targets(ac, sc)))
        self.core = QLearning(online, ac)
        self.online, self.optimizer = self.core.online, self.core.optimizer
        (spec,) = replay_layout(config)
        self.buffer = ReplayBuffer(*spec)
        self.symmetries = _symmetries(ac, sc)

    @property
    def updates(self) -> int:
        return self.core.updates

    def act(
        self, obs: NDArray[np.float32], episode: int, rng: np.random.Generator, world: WorldView | None = None
    ) -> tuple[NDArray[np.int64], list[float]]:
        b = obs.shape[0]
        greedy = GreedyPolicy([_Net(net) for net in self.online]).act(obs)
        actions, epsilons = np.empty_like(greedy), []
        for i in range(self.n):
            rates, epsilon = _rates(self.config.agent_for(i), episode, b)
            actions[:, i] = epsilon_greedy(greedy[:, i], rates, engine.N_ACTIONS, rng)
            epsilons.append(epsilon)
        return actions, epsilons

    def store(
        self,
        obs: NDArray[np.float32],
        actions: NDArray[np.int64],
        step: engine.StepResult,
        next_obs: NDArray[np.float32],
        advice: NDArray[np.int64] | None = None,
    ) -> None:
        self.buffer.add(obs, actions, step.reward, next_obs, step.done, advice)

    def update(self, rng: np.random.Generator, episode: int) -> list[float] | None:
        ac = self.config.agent
        if not _ready(self.buffer, self.config, ac):
            return None
        self.optimizer.lr = learning_rate(ac, episode)
        total = 0.0
        for _ in range(self.config.train.updates_per_step):
            batch = _sample(self.buffer, ac, self.symmetries, rng)
            advice = batch.advice
            total += self.core.td_step(
                TDBatch(
                    obs=[batch.obs[:, i] for i in range(self.n)],
                    actions=[batch.actions[:, i] for i in range(self.n)],
                    next_obs=[batch.next_obs[:, i] for i in range(self.n)],
                    returns=batch.returns * self.scale,
                    discount=batch.discount,
                    advice=None if advice is None else [advice[:, i] for i in range(self.n)],  # each UAV's own
                )
            )
        return [total / max(1, self.config.train.updates_per_step)] * self.n

    def policy(self) -> GreedyPolicy:
        return GreedyPolicy([_greedy(net, self.config.agent, self.config.scenario) for net in self.online])

    def replays(self) -> list[ReplayBuffer]:
        return [self.buffer]

    def state_dict(self) -> dict[str, Any]:
        return self.core.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.core.load_state_dict(state)

    def load_weights(self, state: dict[str, Any]) -> None:
        self.core.load_weights(state)


def _per_uav(obs: NDArray[np.float32]) -> NDArray[np.float32]:
    """(B, n, ...) observations as B * n rows, each with its UAV's index, for the shared network."""
    indexed = with_index(obs)
    return indexed.reshape(obs.shape[0] * obs.shape[1], *indexed.shape[2:])


def _load_list(agents: Sequence[DQNAgent], state: dict[str, Any], key: str) -> None:
    states = state[key]
    if len(states) != len(agents):
        raise ValueError(f"checkpoint holds {len(states)} agents, the config {len(agents)}")
    for agent, s in zip(agents, states):
        agent.load_state_dict(s)


def _load_online(agents: Sequence[DQNAgent], state: dict[str, Any]) -> None:
    states = state["agents"]
    if len(states) != len(agents):
        raise ValueError(f"the run has {len(states)} networks, one for each of its UAVs; this team needs {len(agents)}")
    for agent, s in zip(agents, states):
        agent.core.load_weights(s)


def make_learner(config: RunConfig, seed: int) -> Learner:
    """The learner ``train.learner`` names, freshly initialised from ``seed``."""
    if config.train.learner == "shared":
        return SharedLearner(config, seed)
    if config.train.learner == "vdn":
        return VDNLearner(config, seed)
    if config.train.learner == "assign":
        return AssignmentLearner(config, seed)
    return IndependentLearner(config, seed)

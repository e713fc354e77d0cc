"""The TorchRL environment over the batched engine: ``num_envs`` worlds of n UAVs in one tensordict.

TorchRL's ``PettingZooWrapper`` steps one world at a time, through dicts of agents. This env hands
TorchRL the engine's batch directly, the way VMAS does: batch size ``(num_envs,)``, one agent group
``uav`` of n agents, discrete actions as integers. Keys, for B worlds of n UAVs:

- ``("uav", "observation")``: float32 (B, n, D), the observation of :mod:`dqtcp.world.observation`;
- ``("uav", "action")``: int64 (B, n), in 0..5 (up, down, left, right, scan, stay);
- ``("uav", "reward")``: float32 (B, n, 1), each UAV's reward under the scenario's credit;
- ``done``, ``terminated``, ``truncated``: bool (B, 1), one per world (all UAVs finish together).

Worlds that are done stay done until reset; TorchRL's collectors and ``rollout(...,
break_when_any_done=False)`` reset them through the ``_reset`` mask, the others run on. BenchMARL
uses the batch as its vectorised environment (``dqtcp.experiments.benchmarl_task``). Needs the
``torchrl`` extra (or BenchMARL's TorchRL).

    from dqtcp.envs.torchrl_env import TargetCoverageTorchEnv
    env = TargetCoverageTorchEnv("paper-kcov", num_envs=256, seed=0)
    rollout = env.rollout(60, break_when_any_done=False)  # (256, 60): two episodes each
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from dqtcp.envs.gym_env import episode_end, resolve_scenario
from dqtcp.envs.vector_env import MAX_ENVS
from dqtcp.errors import ConfigError
from dqtcp.world import engine, observation
from dqtcp.world.scenario import Scenario

GROUP = "uav"
"""The one agent group: agents uav_0 ... uav_{n-1}, as TorchRL's PettingZoo wrapper names them."""


class TargetCoverageTorchEnv(EnvBase):
    """``num_envs`` worlds of a scenario as one batched TorchRL environment (see the module's text)."""

    batch_locked = True

    def __init__(
        self,
        scenario: Scenario | str | None = "paper-kcov",
        num_envs: int = 1,
        seed: int | None = None,
        device: Any = "cpu",
        **overrides: Any,
    ) -> None:
        if not isinstance(num_envs, int) or not 1 <= num_envs <= MAX_ENVS:
            raise ConfigError("num_envs", f"must be a whole number in [1, {MAX_ENVS}], got {num_envs!r}")
        self.scenario = resolve_scenario(scenario, **overrides)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        n = self.scenario.n_uavs
        self.group_map = {GROUP: [f"uav_{i}" for i in range(n)]}
        low, high = observation.obs_bounds(self.scenario)
        batch, agents = (num_envs,), (num_envs, n)
        obs = Bounded(
            torch.as_tensor(low).expand(*agents, -1),
            torch.as_tensor(high).expand(*agents, -1),
            shape=(*agents, low.shape[0]),
            dtype=torch.float32,
            device=self.device,
        )
        self.observation_spec = Composite({GROUP: Composite(observation=obs, shape=agents)}, shape=batch)
        action = Categorical(engine.N_ACTIONS, shape=agents, dtype=torch.int64, device=self.device)
        self.action_spec = Composite({GROUP: Composite(action=action, shape=agents)}, shape=batch)
        reward = Unbounded(shape=(*agents, 1), dtype=torch.float32, device=self.device)
        self.reward_spec = Composite({GROUP: Composite(reward=reward, shape=agents)}, shape=batch)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=batch)
        self.world = engine.World(self.scenario, batch=num_envs, seed=seed)
        self._terminated = np.zeros(num_envs, dtype=bool)
        self._truncated = np.zeros(num_envs, dtype=bool)

    def _set_seed(self, seed: int | None) -> None:
        self.world.rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        reset = np.ones(self.batch_size[0], dtype=bool) if mask is None else mask.reshape(-1).cpu().numpy()
        self.world.reset(reset)
        self._terminated[reset] = self._truncated[reset] = False
        return self._out(None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        result = self.world.step(tensordict.get((GROUP, "action")).cpu().numpy())  # checked there, by name
        self._terminated, self._truncated = episode_end(result)
        return self._out(torch.from_numpy(result.agent_rewards.astype(np.float32)).unsqueeze(-1))

    def _out(self, reward: torch.Tensor | None) -> TensorDictBase:
        group: dict[str, torch.Tensor] = {"observation": torch.from_numpy(observation.observe(self.world))}
        if reward is not None:
            group["reward"] = reward
        terminated = torch.from_numpy(self._terminated.copy()).unsqueeze(-1)
        truncated = torch.from_numpy(self._truncated.copy()).unsqueeze(-1)
        return TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(*self.batch_size, self.scenario.n_uavs)),
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

"""dqtcp's scenarios as a BenchMARL task, and BenchMARL's trained policies judged like dqtcp's own.

BenchMARL (MAPPO, IPPO, QMIX, VDN, IQL and the rest) trains on TorchRL environments. This task gives it
:class:`~dqtcp.envs.torchrl_env.TargetCoverageTorchEnv`, the engine's batch as one vectorised TorchRL
env (one group, ``uav``, of n agents; discrete actions), so BenchMARL steps its
``*_n_envs_per_worker`` worlds in one call, as it does VMAS, instead of one PettingZoo env at a time.
It needs the ``benchmarl`` extra, which pins torchrl 0.11, so it lives in an environment of its own
(``make benchmarl``, about 7.5 minutes to build here): the ``torchrl`` extra pins 0.15.

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig
    from dqtcp.experiments.benchmarl_task import DqtcpTask, experiment_config

    task = DqtcpTask.of("paper-kcov", layout="random")
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=experiment_config()).run()

``experiment_config()`` is BenchMARL's default experiment with its CSV logger instead of Weights & Biases
(which BenchMARL does not install) and without VMAS's rendering.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from benchmarl.environments.common import TaskClass
from numpy.typing import NDArray
from torchrl.envs import EnvBase

from dqtcp.envs.gym_env import resolve_scenario
from dqtcp.envs.torchrl_env import GROUP, TargetCoverageTorchEnv
from dqtcp.world.scenario import Scenario


def experiment_config(**changes: Any) -> Any:
    """BenchMARL's default ``ExperimentConfig``, logging to CSV files in its save folder (its default,
    wandb, is not installed with it) and rendering nothing; ``changes`` set any other field."""
    from benchmarl.experiment import ExperimentConfig

    config = ExperimentConfig.get_from_yaml()
    config.loggers, config.render = ["csv"], False
    for key, value in changes.items():
        if not hasattr(config, key):
            raise AttributeError(f"BenchMARL's ExperimentConfig has no field {key!r}")
        setattr(config, key, value)
    return config


class DqtcpTask(TaskClass):
    """A dqtcp scenario (a preset and overrides) as a BenchMARL task with discrete actions."""

    @classmethod
    def of(cls, scenario: str | Scenario = "paper-kcov", **overrides: Any) -> DqtcpTask:
        sc = resolve_scenario(scenario, **overrides)
        return cls(name=f"dqtcp_{sc.n_uavs}uav_k{sc.k}", config={"scenario": sc})

    @property
    def scenario(self) -> Scenario:
        scenario: Scenario = self.config["scenario"]
        return scenario

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        scenario = copy.deepcopy(self.scenario)
        return lambda: TargetCoverageTorchEnv(scenario, num_envs=num_envs, seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self.scenario.max_steps

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        group_map: dict[str, list[str]] = env.group_map
        return group_map

    def observation_spec(self, env: EnvBase) -> Any:
        return env.full_observation_spec_unbatched.clone()

    def info_spec(self, env: EnvBase) -> Any:
        return None

    def state_spec(self, env: EnvBase) -> Any:
        return None

    def action_mask_spec(self, env: EnvBase) -> Any:
        return None

    def action_spec(self, env: EnvBase) -> Any:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "dqtcp"


class BenchmarlPolicy:
    """A trained BenchMARL experiment's policy, acting greedily on dqtcp's batched observations (B, n, D),
    so ``dqtcp.judge`` scores it on the same held-out layouts, against the same oracle, as dqtcp's own."""

    def __init__(self, experiment: Any) -> None:
        self.policy = experiment.policy

    @torch.no_grad()
    def act(self, obs: NDArray[np.float32], world: Any = None) -> NDArray[np.int64]:
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        batch = obs.shape[0]
        td = TensorDict({GROUP: TensorDict({"observation": torch.as_tensor(obs)}, [batch, obs.shape[1]])}, [batch])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.policy(td)
        return out[GROUP, "action"].reshape(batch, obs.shape[1]).numpy().astype(np.int64)

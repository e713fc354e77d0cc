"""The Gymnasium vector environment over the batched engine: N single-UAV worlds stepped in one call.

``gymnasium.make_vec("dqtcp/TargetCoverage-v1", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. Where Gymnasium's SyncVectorEnv steps N copies of the one-world env in a Python loop, this
steps them together in numpy, which is what the engine was written for.

Autoreset is ``SAME_STEP``: an episode that ends in a step is reset in that same step, so the
observation returned for it is the first of its next episode; its last observation is in
``info["final_obs"]`` and its last info (with the episode's ``metrics``) in ``info["final_info"]``, each
with the ``_final_obs`` / ``_final_info`` mask Gymnasium uses. This is what the trainer does inside and
what Stable-Baselines3's VecEnv expects; no step is spent on a reset. Every info key ``key`` has its
``_key`` mask, as Gymnasium's vector envs give them (all true: every world reports every key each step).

Where it differs from ``gymnasium.make_vec(id, vectorization_mode="sync")``, which steps copies of the
single env in a ``SyncVectorEnv``:

- autoreset: ``sync`` resets an ended world on the *next* step (``NEXT_STEP``), this env in the same one;
- seeds: ``reset(seed=s)`` seeds one generator for the whole batch, so world i's layouts are not those of
  a single env seeded ``s + i``; a list of seeds (one per world) is folded into one seed for the batch,
  so the same list gives the same layouts, not each world its own seed's;
- ``render_mode`` is refused (render one ``TargetCoverageEnv``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from dqtcp.envs.gym_env import check_seed, episode_end, resolve_scenario
from dqtcp.errors import ConfigError, DqtcpError
from dqtcp.world import engine, observation
from dqtcp.world.scenario import Scenario

MAX_ENVS = 1 << 20


class TargetCoverageVectorEnv(VectorEnv):
    """``num_envs`` copies of the single-UAV environment (:class:`~dqtcp.envs.gym_env.TargetCoverageEnv`),
    stepped together; the same scenario, observation, reward and info, one row per environment."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Scenario | str | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None:
            raise ConfigError("render_mode", "the batched environment does not render; render one TargetCoverageEnv")
        if not isinstance(num_envs, int) or not 1 <= num_envs <= MAX_ENVS:
            raise ConfigError("num_envs", f"must be a whole number in [1, {MAX_ENVS}], got {num_envs!r}")
        self.scenario = resolve_scenario(scenario, **overrides)
        if self.scenario.n_uavs != 1:
            raise ConfigError(
                "n_uavs",
                f"the Gymnasium environment has one UAV, got {self.scenario.n_uavs}; use dqtcp.parallel_env (PettingZoo id dqtcp/TeamCoverage-v1) for several",
            )
        self.num_envs = num_envs
        low, high = observation.obs_bounds(self.scenario)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Discrete(engine.N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._world: engine.World | None = None

    @property
    def world(self) -> engine.World:
        """The engine batch behind the environments (after the first reset)."""
        if self._world is None:
            raise DqtcpError("call reset() before using the environment")
        return self._world

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if isinstance(seed, list | tuple):
            if len(seed) != self.num_envs:
                raise DqtcpError(f"a list of seeds needs one per environment ({self.num_envs}), got {len(seed)}")
            for one in seed:
                check_seed(one)
            given = [int(one) for one in seed if one is not None]
            seed = int(np.random.SeedSequence(given).generate_state(1)[0]) if given else None
        check_seed(seed)
        super().reset(seed=seed)
        if self._world is None or seed is not None:
            self._world = engine.World(self.scenario, batch=self.num_envs, rng=self.np_random)
        else:
            self._world.reset()
        return self._observe(), self._info(None)

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        world = self.world
        actions = np.asarray(actions)
        whole = np.issubdtype(actions.dtype, np.integer)  # as the single env, which refuses floats
        if actions.shape != (self.num_envs,) or not whole or not self.action_space.contains(actions.astype(np.int64)):
            raise DqtcpError(
                f"actions must be {self.num_envs} integers in [0, 5] ({', '.join(engine.ACTIONS)}), "
                f"got {actions.dtype} of shape {actions.shape}"
            )
        result = world.step(actions.astype(np.int64)[:, None])
        info = self._info(result)
        done = result.done
        if done.any():
            info["final_info"] = {**info, "metrics": self._metrics(world), "_metrics": done.copy()}
            info["final_obs"] = self._observe()
            info["_final_obs"] = done.copy()
            info["_final_info"] = done.copy()
            world.reset(done)
        terminated, truncated = episode_end(result)
        return self._observe(), result.reward.astype(np.float64), terminated, truncated, info

    def _observe(self) -> NDArray[np.float32]:
        return observation.observe(self.world)[:, 0]

    def _info(self, result: engine.StepResult | None) -> dict[str, Any]:
        world = self.world
        info: dict[str, Any] = {
            "uav_positions": world.uav_pos.copy(),
            "target_positions": world.target_pos.copy(),
            "coverage_degree": world.degree.copy(),
            "k_covered": world.degree >= self.scenario.k,
            "blocked_moves": np.zeros((self.num_envs, 1), dtype=bool) if result is None else result.blocked.copy(),
            "step": world.t.copy(),
        }
        if self.scenario.energy:
            info["battery"] = world.battery.copy()
            info["lost"] = world.lost.copy()
        every = np.ones(self.num_envs, dtype=bool)
        return {**info, **{f"_{key}": every for key in info}}  # every world reports every key

    @staticmethod
    def _metrics(world: engine.World) -> dict[str, NDArray[np.float64]]:
        return {k: np.asarray(v, dtype=np.float64).copy() for k, v in world.episode_metrics().items()}

"""What a run needs of the machine's memory, known before anything is allocated.

NumPy maps a large zeroed array lazily, so a replay buffer too large for the machine is created
without complaint and fails hours later, when it fills. The estimate here is checked first.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dqtcp.config import RunConfig
from dqtcp.errors import ConfigError
from dqtcp.learn.decisions import FEATURES, candidate_cap
from dqtcp.policies.protocol import index_shape
from dqtcp.world.observation import obs_shape
from dqtcp.world.scenario import Scenario


def rows_for(capacity: int, width: int) -> int:
    """Rows of ``width`` transitions a replay of ``capacity`` transitions keeps (at least two)."""
    return max(2, -(-capacity // width))


def replay_bytes(capacity: int, width: int, obs: tuple[int, ...], action: tuple[int, ...] = ()) -> int:
    """Bytes of a full replay buffer: two float32 observations, an int64 action and an int64 advice, a
    float32 reward and the episode-end flag per transition."""
    per_transition = 2 * 4 * int(np.prod(obs)) + 2 * 8 * int(np.prod(action)) + 4 + 1
    return rows_for(capacity, width) * width * per_transition


ReplaySpec = tuple[int, int, tuple[int, ...], tuple[int, ...]]
"""A replay buffer's (capacity, width, observation shape, action shape)."""


def replay_layout(config: RunConfig) -> list[ReplaySpec]:
    """The replay buffers ``train.learner`` keeps: one per UAV (independent), one of UAV-steps with
    the UAV's index (shared), or one of team steps (VDN)."""
    sc, tc = config.scenario, config.train
    shape = obs_shape(sc)
    if tc.learner == "shared":
        return [(tc.buffer_size, tc.num_envs * sc.n_uavs, index_shape(shape, sc.n_uavs), ())]
    if tc.learner == "vdn":
        return [(tc.buffer_size, tc.num_envs, (sc.n_uavs, *shape), (sc.n_uavs,))]
    if tc.learner == "assign":  # decisions, each with its candidates' features (counted twice: an upper bound)
        return [(tc.buffer_size, 1, (candidate_cap(sc), FEATURES), ())]
    return [(tc.buffer_size, tc.num_envs, shape, ())] * sc.n_uavs


def memory_needed(config: RunConfig) -> int:
    """Bytes a training run holds at its largest: the full replay, and a few copies of one batch
    step's observations (the engine's, the next step's and the learner's inputs)."""
    replay = sum(replay_bytes(*spec) for spec in replay_layout(config))
    sc = config.scenario
    per_step = config.train.num_envs * sc.n_uavs * int(np.prod(obs_shape(sc))) * 4
    return replay + 4 * per_step


def check_memory(config: RunConfig, available: int | None = None) -> None:
    """A ConfigError, before anything is allocated or written, when the run would need more memory
    than the machine has (the replay's arrays are mapped lazily, so it would fail only when full)."""
    _refuse_beyond(
        memory_needed(config),
        available,
        "train.buffer_size",
        "the run needs about {need} of memory (replay and observations); this machine has {have}: "
        "lower train.buffer_size or train.num_envs",
    )


def play_memory(scenario: Scenario, episodes: int) -> int:
    """Bytes that playing ``episodes`` worlds side by side holds at its largest: a few copies of every
    UAV's observation, and the engine's (world, UAV, target) distance table of a step."""
    observations = episodes * scenario.n_uavs * int(np.prod(obs_shape(scenario))) * 4
    return 4 * observations + 3 * episodes * scenario.n_uavs * scenario.n_targets * 8


def check_play_memory(scenario: Scenario, episodes: int, available: int | None = None) -> None:
    """A ConfigError naming ``--episodes``, before anything is allocated, when that many worlds of
    ``scenario`` would not fit in this machine's memory."""
    _refuse_beyond(
        play_memory(scenario, episodes),
        available,
        "--episodes",
        f"{episodes:,} episodes of {scenario.n_uavs} UAVs and {scenario.n_targets} targets side by side need "
        "about {need} of memory; this machine has {have}: ask for fewer",
    )


def _refuse_beyond(need: int, available: int | None, key: str, message: str) -> None:
    """A ConfigError on ``key`` when ``need`` bytes pass 80% of the machine's memory (``message`` gets
    both sizes in GiB as ``{need}`` and ``{have}``)."""
    have = machine_memory() if available is None else available
    if have > 0 and need > 0.8 * have:
        gib = 2.0**30
        raise ConfigError(key, message.format(need=f"{need / gib:.1f} GiB", have=f"{have / gib:.1f} GiB"))


def machine_memory() -> int:
    """Bytes of memory this process may use: the physical memory, or a smaller cgroup limit (0 where unknown)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 0
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit).read_text(encoding="ascii").strip()
        except OSError:
            continue
        if text.isdigit() and 0 < int(text) < (total or int(text) + 1):
            total = int(text)
    return int(total)

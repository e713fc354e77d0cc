"""A run's whole configuration: the scenario, the agent's learning parameters and the training budget.

A config file is TOML with up to three tables and an optional base preset::

    preset = "paper-single"      # start from a preset (default: paper-single)
    [scenario]                   # any field of dqtcp.world.scenario.Scenario
    radius = 5
    [agent]                      # any field of AgentConfig
    lr = 0.001
    [train]                      # any field of TrainConfig
    episodes = 2000
    learner = "independent"
    [agents.uav_1]               # one UAV's own learning parameters, over [agent]
    epsilon_decay_episodes = 800

``--set key=value`` overrides use the same names (``agents.uav_1.lr=0.01``); a key without a table
(``radius=5``) is a scenario key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

from dqtcp import settings
from dqtcp.errors import ConfigError
from dqtcp.settings import check_choices, require, setting
from dqtcp.world import scenario as scenario_mod
from dqtcp.world.scenario import Scenario

NetworkName = Literal["auto", "set", "relational", "team"]
"""Every Q-network (``agent.network``); :mod:`dqtcp.learn.networks` has one builder per name."""
LearnerName = Literal["independent", "shared", "vdn", "assign"]
PilotName = Literal["step", "planned"]
"""Every multi-UAV learner (``train.learner``)."""
SET_NETWORKS: tuple[NetworkName, ...] = ("set", "relational", "team")
"""The networks that read the vector observation's targets as a set (the grid has its CNN)."""


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """One DQN agent's learning parameters (the paper's individualised parameters and the rest)."""

    lr: float = setting(1e-3, "Adam learning rate")
    lr_end: float = setting(0.0, "learning rate after lr_decay_episodes, falling linearly from lr (0 = lr throughout)")
    lr_decay_episodes: int = setting(10000, "episodes over which the learning rate falls from lr to lr_end")
    gamma: float = setting(0.99, "discount factor")
    epsilon_start: float = setting(1.0, "exploration rate at the first episode")
    epsilon_end: float = setting(0.02, "exploration rate after the decay")
    epsilon_decay_episodes: int = setting(300, "episodes over which epsilon falls linearly from start to end")
    epsilon_spread: float = setting(
        0.0,
        "spread of exploration rates across the batch: environment i of B explores with "
        "epsilon ** (1 + spread * i / (B - 1)), so some keep exploring while others exploit (0 = one rate)",
    )
    hidden: tuple[int, ...] = setting((128, 128), "hidden layer sizes of the Q-network")
    network: NetworkName = setting(
        "auto",
        "'auto': an MLP for the vector observation, a CNN for the grid; 'set': the vector's targets read as a "
        "set (one shared encoder per target, summed), so a policy does not depend on the targets' order; "
        "'relational': the same, with each target also seeing the others' offsets (pooled by sum and max); "
        "'team': targets and other UAVs both as sets, each target also seeing the other UAVs' offsets from it "
        "(who already watches it), with no weight tied to n, m or the grid (offset_embedding 0 means 16)",
    )
    offset_embedding: int = setting(
        0,
        "with the set networks, a learned vector of this width for every exact cell offset (target from UAV, "
        "target from target), beside the offset itself: the sensor's disc is learned cell by cell (0 = none)",
    )
    augment: bool = setting(
        False,
        "replay each transition as a random mirror image (or transpose, on a square grid) of itself, with the "
        "moves renamed: the world is symmetric, so this multiplies the layouts a policy learns from",
    )
    symmetric_play: bool = setting(
        False,
        "greedy play (evaluation, held-out layouts, render, keep_best's checks) rates each action by the mean of "
        "its values in the world's 8 mirror images (4 on a rectangle), the move renamed in each: one policy "
        "for all images, whose errors in any one of them average out; exploring in training uses the plain "
        "network",
    )
    batch_size: int = setting(128, "minibatch size of a gradient step")
    loss: Literal["mse", "huber"] = setting("mse", "TD loss: the paper's squared error, or Huber")
    double: bool = setting(True, "Double DQN targets (the online network picks, the target network rates)")
    n_step: int = setting(1, "steps of reward in a TD target before bootstrapping (1 = the paper's)")
    target_update: int = setting(200, "gradient steps between hard target-network copies (when tau = 1)")
    tau: float = setting(1.0, "Polyak rate of the target network per gradient step (1 = hard copies)")
    grad_clip: float = setting(10.0, "gradient norm clip (0 = none)")
    reward_scale: float = setting(0.0, "factor applied to rewards inside the learner (0 = 1 / largest step reward)")
    plan_credit: float = setting(
        0.0,
        "assign learner: each decision also earns this times the share of the targets its choice newly k-covers in "
        "the plan (the UAVs on their cells at once, travel aside), so the plan's k-coverage is credited to the "
        "choices that make it; 0 = the episode's return alone",
    )
    plan_samples: int = setting(
        1,
        "assign learner's greedy play: plans decoded per layout, the greedy one and the rest by the network's values "
        "with Gumbel noise; the plan that k-covers the most targets with the UAVs on their cells (then the shortest "
        "way there) is flown. 1 = the greedy plan alone",
    )
    plan_temperature: float = setting(0.02, "the noise's temperature in the network's value units (plan_samples > 1)")
    plan_search: bool = setting(
        False,
        "assign learner's greedy play: finish each decoded plan by local search, one UAV at a time moving to the "
        "free cell that k-covers more (then earns more per step, then reaches more of k, then flies less), with the "
        "UAVs on their cells at once, then as many UAVs as a target lacks, then a weighted search that draws UAVs "
        "to the targets the plan keeps missing, then seeded kicks that move three UAVs and search again (work limits, "
        "so the same plan on any machine); training is unchanged",
    )
    demo_margin: float = setting(
        0.1,
        "with a teacher (train.teacher): how much more, in scaled reward units, the teacher's action must be "
        "worth than any other on the steps it chose (DQfD's large margin)",
    )
    demo_weight: float = setting(1.0, "weight of that large-margin loss beside the TD loss (0 = TD learning only)")

    def __post_init__(self) -> None:
        check_choices(self, "agent")
        require(math.isfinite(self.lr) and self.lr > 0, "agent.lr", f"must be > 0, got {self.lr}")
        require(math.isfinite(self.lr_end) and self.lr_end >= 0, "agent.lr_end", f"must be >= 0, got {self.lr_end}")
        require(self.lr_decay_episodes >= 1, "agent.lr_decay_episodes", f"must be >= 1, got {self.lr_decay_episodes}")
        require(0.0 <= self.gamma <= 1.0, "agent.gamma", f"must be in [0, 1], got {self.gamma}")
        for key in ("epsilon_start", "epsilon_end"):
            v = getattr(self, key)
            require(0.0 <= v <= 1.0, f"agent.{key}", f"must be in [0, 1], got {v}")
        require(
            self.epsilon_decay_episodes >= 1,
            "agent.epsilon_decay_episodes",
            f"must be >= 1, got {self.epsilon_decay_episodes}",
        )
        require(
            0.0 <= self.epsilon_spread <= 100.0,
            "agent.epsilon_spread",
            f"must be in [0, 100], got {self.epsilon_spread}",
        )
        require(
            len(self.hidden) >= 1 and all(1 <= h <= 8192 for h in self.hidden),
            "agent.hidden",
            f"must be a non-empty list of sizes in [1, 8192], got {list(self.hidden)}",
        )
        require(
            0 <= self.offset_embedding <= 1024,
            "agent.offset_embedding",
            f"must be in [0, 1024], got {self.offset_embedding}",
        )
        require(
            self.offset_embedding == 0 or self.network in SET_NETWORKS,
            "agent.offset_embedding",
            f"applies to network = {', '.join(map(repr, SET_NETWORKS[:-1]))} or {SET_NETWORKS[-1]!r}, not {self.network!r}",
        )
        require(1 <= self.batch_size <= 65536, "agent.batch_size", f"must be in [1, 65536], got {self.batch_size}")
        require(1 <= self.n_step <= 100, "agent.n_step", f"must be in [1, 100], got {self.n_step}")
        require(self.target_update >= 1, "agent.target_update", f"must be >= 1, got {self.target_update}")
        require(0.0 < self.tau <= 1.0, "agent.tau", f"must be in (0, 1], got {self.tau}")
        require(
            math.isfinite(self.grad_clip) and self.grad_clip >= 0,
            "agent.grad_clip",
            f"must be >= 0, got {self.grad_clip}",
        )
        require(
            math.isfinite(self.reward_scale) and self.reward_scale >= 0,
            "agent.reward_scale",
            f"must be >= 0, got {self.reward_scale}",
        )
        require(1 <= self.plan_samples <= 4096, "agent.plan_samples", f"must be in [1, 4096], got {self.plan_samples}")
        require(
            math.isfinite(self.plan_temperature) and self.plan_temperature > 0,
            "agent.plan_temperature",
            f"must be a finite number > 0, got {self.plan_temperature}",
        )
        require(
            math.isfinite(self.plan_credit) and 0 <= self.plan_credit <= 100,
            "agent.plan_credit",
            f"must be in [0, 100], got {self.plan_credit}",
        )
        for key in ("demo_margin", "demo_weight"):
            value = getattr(self, key)
            require(math.isfinite(value) and 0 <= value <= 1e3, f"agent.{key}", f"must be in [0, 1000], got {value}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The training budget and loop settings."""

    episodes: int = setting(600, "training episodes, counted over all environments of the batch")
    minutes: float = setting(
        0.0,
        "wall-clock budget in minutes, checked every step (0 = none): training ends at it or at `episodes`, "
        "whichever comes first, with a last greedy evaluation; a resumed run counts the time already spent",
    )
    num_envs: int = setting(8, "environments stepped together by the engine")
    updates_per_step: int = setting(4, "gradient steps per step of the batch")
    learning_starts: int = setting(1000, "transitions stored before the first gradient step")
    buffer_size: int = setting(100_000, "replay capacity in transitions")
    eval_every: int = setting(40, "episodes between greedy evaluations (0 = only at the end)")
    eval_episodes: int = setting(1, "episodes per greedy evaluation (more help with random layouts)")
    seed: int = setting(0, "seed of every random generator of the run")
    learner: LearnerName = setting(
        "independent",
        "'independent': one DQN per UAV (the paper's DQTCP); 'shared': one network for all UAVs with the "
        "UAV's index in its input; 'vdn': per-UAV networks trained together on the team reward (sum of Q-values); "
        "'assign': one network that decides, UAV after UAV at the start of an episode, which cover set (a largest set "
        "of targets one cell watches) each UAV goes to watch, learned by TD from the episode's return, with a pilot (train.pilot) flying there",
    )
    teacher: Literal["none", "placement"] = setting(
        "none",
        "'placement': the greedy placement baseline (with the scenario's objective) drives a share of the "
        "training episodes, and the learner keeps its steps as demonstrations (DQfD): learning starts from a "
        "competent team instead of random play, and TD learning takes it further",
    )
    pilot: PilotName = setting(
        "step",
        "what flies the assign learner's plan and the placement teacher's: 'step' decides each step from where "
        "the UAVs are (large teams can block each other for good); 'planned' plans every UAV's way at once "
        "in a table of who holds which cell when, so no move is blocked",
    )
    teacher_share: float = setting(0.25, "share of the episodes the teacher drives at first, in [0, 1]")
    teacher_episodes: int = setting(
        10_000, "episodes over which that share falls linearly to zero (the demonstrations stay in replay)"
    )
    teacher_advice: bool = setting(
        False,
        "with a teacher: it also names its action in every state the learner reaches, and the learner keeps "
        "those as demonstrations too (DAgger), so it learns how to recover from its own mistakes; the teacher "
        "matches UAVs to its placement from where they are at every step",
    )
    threads: int = setting(1, "torch threads (one is fastest for small networks)")
    tensorboard: bool = setting(False, "also log scalars (charts/, losses/, eval/) to TensorBoard under the run's tb/")
    keep_best: bool = setting(
        False,
        "at the end, go back to the weights of the greedy evaluation with the highest return (the objective); "
        "multi-UAV greedy policies can swing between near-equal placements late in training",
    )
    checkpoint_every: int = setting(
        100, "episodes between checkpoints that `dqtcp train --resume` continues from exactly (0 = only at the end)"
    )
    checkpoint_replay: bool = setting(
        True, "keep the replay buffers in checkpoints (without them a resumed run is close, not identical)"
    )

    def __post_init__(self) -> None:
        check_choices(self, "train")
        require(1 <= self.episodes <= 100_000_000, "train.episodes", f"must be in [1, 1e8], got {self.episodes}")
        require(
            math.isfinite(self.minutes) and 0 <= self.minutes <= 1e6,
            "train.minutes",
            f"must be a number of minutes in [0, 1e6], got {self.minutes}",
        )
        require(1 <= self.num_envs <= 65536, "train.num_envs", f"must be in [1, 65536], got {self.num_envs}")
        require(
            0 <= self.updates_per_step <= 1000,
            "train.updates_per_step",
            f"must be in [0, 1000], got {self.updates_per_step}",
        )
        require(self.learning_starts >= 0, "train.learning_starts", f"must be >= 0, got {self.learning_starts}")
        require(self.buffer_size >= 1, "train.buffer_size", f"must be >= 1, got {self.buffer_size}")
        require(self.eval_every >= 0, "train.eval_every", f"must be >= 0, got {self.eval_every}")
        require(
            1 <= self.eval_episodes <= 100_000,
            "train.eval_episodes",
            f"must be in [1, 100000], got {self.eval_episodes}",
        )
        require(self.seed >= 0, "train.seed", f"must be >= 0, got {self.seed}")
        require(0.0 <= self.teacher_share <= 1.0, "train.teacher_share", f"must be in [0, 1], got {self.teacher_share}")
        require(self.teacher_episodes >= 1, "train.teacher_episodes", f"must be >= 1, got {self.teacher_episodes}")
        require(
            not self.teacher_advice or self.teacher != "none",
            "train.teacher_advice",
            "needs a teacher to give the advice: set train.teacher = 'placement'",
        )
        require(self.checkpoint_every >= 0, "train.checkpoint_every", f"must be >= 0, got {self.checkpoint_every}")
        require(1 <= self.threads <= 256, "train.threads", f"must be in [1, 256], got {self.threads}")


TASK_KEYS = ("n_uavs", "k", "n_targets", "size", "max_steps")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """A distribution of tasks to train one policy on: each setting given as [low, high] is drawn
    uniformly (integers, both ends included) for every round of episodes; the others stay the
    scenario's. ``size`` is the grid's width and height, with the base at its centre."""

    n_uavs: tuple[int, ...] = setting((), "[low, high] UAVs per task (empty: the scenario's)")
    k: tuple[int, ...] = setting((), "[low, high] coverage level per task, never above the task's n_uavs")
    n_targets: tuple[int, ...] = setting((), "[low, high] targets per task")
    size: tuple[int, ...] = setting((), "[low, high] grid width = height per task, the base at its centre")
    max_steps: tuple[int, ...] = setting((), "[low, high] steps per episode per task")

    def __post_init__(self) -> None:
        for key in TASK_KEYS:
            span = getattr(self, key)
            require(
                span == () or (len(span) == 2 and 1 <= span[0] <= span[1]),
                f"tasks.{key}",
                f"must be [low, high] with 1 <= low <= high, got {list(span)}",
            )

    @property
    def active(self) -> bool:
        """Whether training draws tasks at all."""
        return any(getattr(self, key) for key in TASK_KEYS)

    def span(self, key: str, scenario: Scenario) -> tuple[int, int]:
        """The [low, high] of ``key``, the scenario's own value where none is given."""
        given = getattr(self, key)
        if given:
            return int(given[0]), int(given[1])
        value = scenario.width if key == "size" else int(getattr(scenario, key))
        return value, value


SECTIONS: dict[str, type] = {"scenario": Scenario, "agent": AgentConfig, "train": TrainConfig, "tasks": TaskConfig}
PER_AGENT = "agents"


EXPLORATION_KEYS = ("epsilon_start", "epsilon_end", "epsilon_decay_episodes", "epsilon_spread")
"""The per-UAV settings the vdn learner honours: it has one joint update, but each UAV explores alone."""


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a run needs; written to and read from ``config.toml`` in the run folder."""

    scenario: Scenario
    agent: AgentConfig
    train: TrainConfig
    preset: str = "paper-single"
    agents: tuple[AgentConfig, ...] = ()
    """Each UAV's own learning parameters (empty: every UAV uses ``agent``)."""
    tasks: TaskConfig = TaskConfig()
    """The distribution of tasks training draws from (inactive: the scenario alone)."""

    def __post_init__(self) -> None:
        """The rules that tie settings of different tables together, checked here so that a config (and
        every trial of a sweep) is refused before training starts, never when a learner is built."""
        sc, learner = self.scenario, self.train.learner
        own_settings = [(f"{PER_AGENT}.uav_{i}.", a) for i, a in enumerate(self.agents) if a != self.agent]
        for where, own in [("agent.", self.agent), *own_settings]:
            require(
                own.network not in SET_NETWORKS or sc.observation == "vector",
                where + "network",
                f"{own.network!r} reads the vector observation; the grid has its CNN",
            )
            if own.augment:
                sc.check_mirrorable(where + "augment")
            if own.symmetric_play:
                sc.check_mirrorable(where + "symmetric_play")
                require(learner != "assign", where + "symmetric_play", "the assign learner plans placements, not moves")
        if learner == "shared" and any(a != self.agent for a in self.agents):
            raise ConfigError(
                PER_AGENT,
                "the shared learner has one network and one set of parameters; per-UAV settings need learner "
                "'independent' (or 'vdn' for exploration)",
            )
        if self.tasks.active:
            _check_tasks(self)
        if learner == "assign":
            require(
                self.train.teacher == "none",
                "train.teacher",
                "the assign learner plans whole placements and has no use for a teacher's moves; set it to 'none'",
            )
            require(
                not self.agents,
                PER_AGENT,
                "the assign learner has one network for the team; per-UAV settings do not apply",
            )
        else:
            for key, unset in (
                ("plan_credit", 0.0),
                ("plan_samples", 1),
                ("plan_temperature", 0.02),
                ("plan_search", False),
            ):
                require(
                    getattr(self.agent, key) == unset,
                    f"agent.{key}",
                    f"is for the assign learner's plans; train.learner is {learner!r}",
                )
            require(
                self.train.pilot == "step" or self.train.teacher != "none",
                "train.pilot",
                f"flies the assign learner's plans and the placement teacher's; train.learner is {learner!r} "
                "with no teacher",
            )
        if learner == "vdn":
            for i, own in enumerate(self.agents):
                changed = [
                    f.name
                    for f in dataclasses.fields(own)
                    if getattr(own, f.name) != getattr(self.agent, f.name) and f.name not in EXPLORATION_KEYS
                ]
                require(
                    not changed,
                    f"{PER_AGENT}.uav_{i}.{changed[0] if changed else ''}",
                    f"the vdn learner has one joint update; per-UAV settings are limited to {', '.join(EXPLORATION_KEYS)}",
                )

    @property
    def max_uavs(self) -> int:
        """The most UAVs a world of this run holds: the scenario's, or the largest task's."""
        return self.tasks.span("n_uavs", self.scenario)[1] if self.tasks.active else self.scenario.n_uavs

    def agent_for(self, index: int) -> AgentConfig:
        """The learning parameters of UAV ``index``."""
        return self.agents[index] if self.agents else self.agent

    def to_toml(self) -> str:
        """The resolved configuration as TOML, every value explicit."""
        lines = [f'preset = "{self.preset}"', ""]
        for name in SECTIONS:
            if name == "tasks" and not self.tasks.active:
                continue
            lines.append(f"[{name}]")
            table = settings.to_mapping(getattr(self, name))
            if name == "scenario":
                # An unset base means the centre; written out, so a preset's own base cannot replace it.
                table["base"] = list(self.scenario.base_cell)
            for key, value in table.items():
                lines.append(f"{key} = {toml_value(value)}")
            lines.append("")
        default = settings.to_mapping(self.agent)
        for i, own in enumerate(self.agents):
            changed = {k: v for k, v in settings.to_mapping(own).items() if default.get(k) != v}
            if changed:
                lines.append(f"[{PER_AGENT}.uav_{i}]")
                lines.extend(f"{key} = {toml_value(value)}" for key, value in changed.items())
                lines.append("")
        return "\n".join(lines)


def _check_tasks(config: RunConfig) -> None:
    """A task distribution must suit its learner and hold at least one valid task: the largest grid
    with the fewest UAVs and targets and the lowest k is the easiest to satisfy, so it is built."""
    sc = config.scenario
    require(
        config.train.learner == "assign",
        "tasks",
        f"only the assign learner has a network that fits every team size; train.learner is {config.train.learner!r}",
    )
    require(sc.layout == "random", "tasks", "tasks draw their layouts at random: set scenario.layout = 'random'")
    require(
        not sc.terminate_on_full_coverage,
        "tasks",
        "a round of episodes ends together, so tasks need scenario.terminate_on_full_coverage = false",
    )
    t = config.tasks
    (n_low, n_high), (k_low, _), (m_low, _), (_, size) = (
        t.span(key, sc) for key in ("n_uavs", "k", "n_targets", "size")
    )
    require(k_low <= n_high, "tasks.k", f"every k from {k_low} needs more UAVs than the most tasks have ({n_high})")
    try:
        task(config, {"n_uavs": n_low, "k": min(k_low, n_low), "n_targets": m_low, "size": size})
    except ConfigError as exc:
        key = {"width": "size", "height": "size", "base": "size", "targets": "n_targets"}.get(exc.key, exc.key)
        where = f"tasks.{key}" if key in TASK_KEYS else f"tasks ({exc.key})"
        raise ConfigError(where, f"no task of the distribution is valid: {exc.problem}") from None


def draw_task(config: RunConfig, rng: Any) -> tuple[dict[str, int], Scenario]:
    """One task of the distribution (its drawn values and its scenario), from a numpy Generator: each
    given setting uniform in its [low, high], k at most the task's n_uavs; a draw that makes no valid
    scenario is drawn again."""
    t, sc = config.tasks, config.scenario
    for _ in range(1000):
        values = {
            key: int(rng.integers(low, high + 1))
            for key in TASK_KEYS
            if key != "k" and getattr(t, key)
            for low, high in [t.span(key, sc)]
        }
        n = values.get("n_uavs", sc.n_uavs)
        if t.k:
            low, high = t.span("k", sc)
            if low > n:
                continue
            values["k"] = int(rng.integers(low, min(high, n) + 1))
        try:
            return values, task(config, values)
        except ConfigError:
            continue
    raise ConfigError("tasks", "1000 draws in a row gave no valid task; narrow the ranges")


def task(config: RunConfig, values: Mapping[str, int]) -> Scenario:
    """The scenario of one task: the config's scenario with the drawn ``values`` put in."""
    changes: dict[str, Any] = {key: int(v) for key, v in values.items() if key != "size"}
    if "size" in values:
        size = int(values["size"])
        changes.update(width=size, height=size, base=(size // 2, size // 2))
    return config.scenario.replace(**changes)


def toml_value(value: Any) -> str:
    """A value as TOML text (the right-hand side of ``key = value`` or of ``--set key=value``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return (
            repr(value)
            if math.isfinite(value)
            else ("inf" if value > 0 else "-inf")
            if not math.isnan(value)
            else "nan"
        )
    return str(value)


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file as data, or a ConfigError saying why it cannot be read."""
    return settings.parse_toml(settings.read_text(Path(path), "config"), f"config file {str(path)!r}")


RECIPES: dict[str, dict[str, dict[str, Any]]] = {
    "paper-single": {
        "agent": {"target_update": 10, "lr": 0.002, "epsilon_decay_episodes": 200},
        "train": {"updates_per_step": 2},
    },
    "paper-kcov": {
        "agent": {"lr": 0.0003, "tau": 0.005, "batch_size": 256, "epsilon_decay_episodes": 150, "demo_margin": 0.3},
        "train": {
            "learner": "shared",
            "episodes": 300,
            "num_envs": 16,
            "updates_per_step": 8,
            "learning_starts": 500,
            "eval_every": 50,
            "teacher": "placement",
            "teacher_share": 0.5,
            "teacher_episodes": 250,
        },
    },
    "energy-single": {
        "agent": {"epsilon_decay_episodes": 1500},
        "train": {"episodes": 3000, "num_envs": 16, "updates_per_step": 4, "eval_every": 100, "keep_best": True},
    },
    "energy-kcov": {
        "agent": {"lr": 0.0003, "tau": 0.005, "batch_size": 256, "gamma": 0.995, "epsilon_decay_episodes": 6000},
        "train": {
            "learner": "shared",
            "episodes": 12000,
            "num_envs": 16,
            "updates_per_step": 4,
            "eval_every": 100,
            "keep_best": True,
        },
    },
}
"""The settings each preset trains with unless a file or ``--set`` says otherwise: the ones its
benchmark validated (``dqtcp presets`` says what each reaches and in how long). The scenario keys here
are learning choices (credit, objective) that change no reported number; environments made from a
preset name (Gymnasium, PettingZoo) keep the preset's plain scenario."""

RECIPE_NOTES: dict[str, str] = {
    "paper-single": "the optimum (660) on 10 of 10 fresh seeds, in about 160 episodes (1.5 s of one core)",
    "paper-kcov": "every target 2-covered at the end with the last weights on 10 of 10 seeds (return 2270, "
    "the greedy teacher's), 300 episodes in about 15 s",
    "energy-single": "0.40 k-coverage at the end, return 422-482, 0.94-0.95 of the exact optimum (813), no UAV lost; "
    "3000 episodes",
    "energy-kcov": "no UAV lost and every target 2-covered at the end (both seeds), 12,000 episodes in 15-18 min",
}


def build(
    data: Mapping[str, Any] | None = None,
    preset: str | None = None,
    overrides: Iterable[str] = (),
) -> RunConfig:
    """Resolve a configuration: the preset and its recipe, then the file's tables, then ``key=value``
    overrides."""
    data = dict(data or {})
    unknown = set(data) - set(SECTIONS) - {"preset", PER_AGENT}
    if unknown:
        known = ", ".join([*SECTIONS, PER_AGENT])
        raise ConfigError(sorted(unknown)[0], f"no such table or key; a config holds 'preset' and the tables {known}")
    name = preset or data.get("preset") or "paper-single"
    if not isinstance(name, str):
        raise ConfigError("preset", f"expected a preset name, got {name!r}")
    scenario_mod.preset(name)  # an unknown name is refused before anything else
    recipe = RECIPES.get(name, {})
    tables: dict[str, dict[str, Any]] = {s: dict(recipe.get(s, {})) for s in SECTIONS}
    for section in SECTIONS:
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(section, "expected a table of settings")
        tables[section].update(table)
    per_agent: dict[str, dict[str, Any]] = {}
    if not isinstance(data.get(PER_AGENT, {}), dict):
        raise ConfigError(PER_AGENT, "expected tables [agents.uav_I] of agent settings")
    for uav, table in data.get(PER_AGENT, {}).items():
        if not isinstance(table, dict):
            raise ConfigError(f"{PER_AGENT}.{uav}", "expected a table of agent settings")
        per_agent[uav] = dict(table)
    for text in overrides:
        key, value = settings.parse_override(text)
        section, dot, field = key.partition(".")
        if not dot:
            section, field = "scenario", key
        if section == PER_AGENT:
            uav, dot, field = field.partition(".")
            if not dot:
                raise ConfigError(key, f"a per-UAV setting is written {PER_AGENT}.uav_I.KEY=VALUE")
            per_agent.setdefault(uav, {})[field] = value
            continue
        if section not in SECTIONS:
            raise ConfigError(key, f"unknown table {section!r}; tables are {', '.join([*SECTIONS, PER_AGENT])}")
        tables[section][field] = value
    scenario = scenario_mod.from_mapping(tables["scenario"], base=scenario_mod.preset(name))
    agent = settings.from_mapping(AgentConfig, tables["agent"], section="agent")
    train = settings.from_mapping(TrainConfig, tables["train"], section="train")
    tasks = settings.from_mapping(TaskConfig, tables["tasks"], section="tasks")
    agents: tuple[AgentConfig, ...] = ()
    if per_agent:
        uavs = [f"uav_{i}" for i in range(scenario.n_uavs)]
        for key in per_agent:
            if key not in uavs:
                raise ConfigError(
                    f"{PER_AGENT}.{key}", f"no such UAV; this scenario's UAVs are uav_0 ... uav_{scenario.n_uavs - 1}"
                )
        agents = tuple(
            settings.from_mapping(AgentConfig, per_agent.get(u, {}), section=f"{PER_AGENT}.{u}", base=agent)
            for u in uavs
        )
    return RunConfig(scenario=scenario, agent=agent, train=train, preset=name, agents=agents, tasks=tasks)


def scenario_with(scenario: Scenario, overrides: Iterable[str], random_layouts: bool = False) -> Scenario:
    """``scenario`` changed by ``key=value`` scenario settings, as ``dqtcp evaluate --set`` plays a run's
    weights elsewhere. A grid of another size moves a base that sat at the old grid's centre to the new
    centre; where the grid or the target count changes, or ``random_layouts`` asks for it, an explicit
    layout gives way to random draws (the listed targets would not fit)."""
    changes: dict[str, Any] = {}
    for text in overrides:
        key, value = settings.parse_override(text)
        section, dot, field = key.partition(".")
        if dot and section != "scenario":
            raise ConfigError(key, "evaluate --set changes the scenario only; a run's learning settings are its own")
        changes[field if dot else key] = value
    resized = "width" in changes or "height" in changes
    centred = scenario.base is not None and tuple(scenario.base) == (scenario.width // 2, scenario.height // 2)
    if resized and centred and "base" not in changes:
        changes["base"] = None
    redrawn = random_layouts or resized or "n_targets" in changes
    if scenario.layout == "explicit" and redrawn and "layout" not in changes and "targets" not in changes:
        changes["layout"] = "random"
    return scenario.replace(**changes) if changes else scenario


def load(path: Path | None = None, preset: str | None = None, overrides: Iterable[str] = ()) -> RunConfig:
    """Resolve a configuration from an optional TOML file, an optional preset and overrides."""
    data = read_toml(path) if path is not None else {}
    return build(data, preset=preset, overrides=overrides)


def commented_toml(config: RunConfig) -> str:
    """The configuration as TOML with every setting's help text above it: a start for one's own."""
    lines = [
        f"# dqtcp configuration, from the preset {config.preset!r}. Train with: dqtcp train --config FILE",
        "# Every key is optional; a key that does not exist or a value out of range is refused by name.",
        f'preset = "{config.preset}"',
        "",
    ]
    for name, cls in SECTIONS.items():
        lines.append(f"[{name}]")
        values = settings.to_mapping(getattr(config, name))
        for f in dataclasses.fields(cls):
            lines.append(f"# {f.metadata.get('help', '')}")
            if f.name in values:
                lines.append(f"{f.name} = {toml_value(values[f.name])}")
            else:
                lines.append(f"# {f.name} =")
        lines.append("")
    lines.append(f"# [{PER_AGENT}.uav_1]   one UAV's own [agent] settings, for example:")
    lines.append("# epsilon_decay_episodes = 800")
    return "\n".join(lines) + "\n"

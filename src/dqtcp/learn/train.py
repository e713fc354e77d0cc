"""Training DQN UAVs over the vectorised engine: the whole loop, top to bottom.

B environments are stepped together; the learner (:mod:`dqtcp.learn.learners`: independent DQNs, one shared
DQN, VDN, or the assign learner's plans) picks every UAV's action, stores the step and takes its gradient
steps. Episodes are counted over the batch, so the count grows by up to B per step. What else happens
(visit counts, the teacher, tasks, evaluations, the time budget, checkpoints) hangs on the loop as
:class:`Callback` objects. No oracle is asked here: evaluations are scored by the ``evaluate`` function
given, and :mod:`dqtcp.experiments.training` gives the judge's.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import signal
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from dqtcp.config import PilotName, RunConfig, TaskConfig, draw_task, task
from dqtcp.errors import CheckpointError, ConfigError, RunError, TrainingDiverged, TrainingInterrupted
from dqtcp.learn.learners import Learner, make_learner
from dqtcp.learn.memory import check_memory
from dqtcp.learn.replay import NO_ADVICE
from dqtcp.policies import rollout
from dqtcp.policies.baselines import PlacementPolicy
from dqtcp.policies.rollout import Evaluator
from dqtcp.rundir import checkpoints
from dqtcp.rundir.lock import WriterLock, writing
from dqtcp.rundir.plots import plot_runs
from dqtcp.rundir.replay_files import ReplayFiles, is_manifest
from dqtcp.rundir.runs import RunWriter, check_logs, check_no_links, check_run_id, load_config, remove_temporaries
from dqtcp.settings import read_text
from dqtcp.world import engine
from dqtcp.world.layouts import Pool
from dqtcp.world.observation import observe
from dqtcp.world.scenario import Scenario


@dataclasses.dataclass
class TrainResult:
    """What a finished training run hands back (the run folder holds the same, as files)."""

    learner: Learner
    episodes: int
    wall_time: float
    evaluations: list[dict[str, float]]
    """Greedy evaluations during training, each with its ``episode`` and ``wall_time``."""
    ended_by: str = "episodes"
    """What ended training: ``episodes`` (train.episodes reached), ``minutes`` (the time budget; a rerun
    with ``train.episodes`` set to :attr:`episodes` and no budget repeats the run exactly) or ``stop``."""

    @property
    def final(self) -> dict[str, float]:
        """The last greedy evaluation."""
        return self.evaluations[-1]

    def first_reaching(self, key: str, threshold: float) -> dict[str, float] | None:
        """The first evaluation whose ``key`` reached ``threshold``, if any."""
        return next((e for e in self.evaluations if e.get(key, -math.inf) >= threshold), None)


@dataclasses.dataclass
class LoopState:
    """The training loop's own state between steps, beside the learner, the world and the random
    streams: when to evaluate and checkpoint next, which environments the teacher drives, the visit
    counts, the recent returns and losses, the time spent, and the best weights kept so far."""

    next_eval: int
    next_checkpoint: int
    teaching: NDArray[np.bool_]
    """(B,) whether the teacher drives each environment's current episode."""
    visits: NDArray[np.int64]
    """(W, H) how often a UAV stood on each cell."""
    losses: list[float]
    """Each UAV's last TD loss (NaN before learning starts)."""
    recent: list[float] = dataclasses.field(default_factory=list)
    """The last 100 episodes' returns, for the progress bar."""
    elapsed: float = 0.0
    """Wall seconds of training before this process (a resumed run goes on from them)."""
    best: tuple[tuple[float, ...], dict[str, Any]] | None = None
    """keep_best's merit and the learner state that earned it."""

    def saved(self, result: TrainResult) -> dict[str, Any]:
        """The checkpoint's ``loop``, ``best`` and ``visits`` entries (with the result's counters)."""
        return {
            "loop": {
                "episodes": result.episodes,
                "evaluations": [dict(e) for e in result.evaluations],
                "next_eval": self.next_eval,
                "next_checkpoint": self.next_checkpoint,
                "recent": list(self.recent),
                "losses": list(self.losses),
                "elapsed": self.elapsed,
                "teaching": self.teaching.copy(),
            },
            "best": None if self.best is None else {"merit": list(self.best[0]), "state": self.best[1]},
            "visits": self.visits,
        }

    def restore(self, training: dict[str, Any], result: TrainResult) -> None:
        """Take back what :meth:`saved` wrote (the teaching flags come with the teacher's random stream)."""
        loop = training["loop"]
        result.episodes = int(loop["episodes"])
        result.evaluations = [{k: float(v) for k, v in e.items()} for e in loop["evaluations"]]
        self.next_eval, self.next_checkpoint = int(loop["next_eval"]), int(loop["next_checkpoint"])
        self.recent = [float(v) for v in loop["recent"]]
        losses = [float(v) for v in loop["losses"]]
        if len(losses) != len(self.losses):
            raise ValueError(f"checkpoint holds losses for {len(losses)} UAVs, the config has {len(self.losses)}")
        self.losses = losses
        self.elapsed = float(loop["elapsed"])
        best = training["best"]
        if best is not None:
            self.best = (tuple(float(v) for v in best["merit"]), best["state"])
        visits = np.asarray(training["visits"])
        if visits.shape != self.visits.shape:
            raise ValueError(f"checkpoint's visit counts have shape {visits.shape}, the grid {self.visits.shape}")
        self.visits = visits.astype(np.int64)


def seeds(seed: int) -> dict[str, int]:
    """Independent seeds for each random stream of a run, all derived from one."""
    names = ("world", "act", "replay", "eval", "agents", "teacher", "tasks")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {name: int(child.generate_state(1)[0]) for name, child in zip(names, children)}


def new_learner(config: RunConfig) -> Learner:
    """The run's learner with its initial weights (the same for the same seed)."""
    return make_learner(config, seeds(config.train.seed)["agents"])


def load_learner(
    folder: Path,
    symmetric_play: bool | None = None,
    scenario: Scenario | None = None,
    pilot: PilotName | None = None,
    plan_samples: int | None = None,
    plan_search: bool | None = None,
) -> tuple[RunConfig, Learner]:
    """A run's configuration and its trained learner, ready to act; ``symmetric_play`` (True or False)
    ``pilot`` (what flies an assign learner's plans) and ``plan_samples`` (the plans it decodes to fly the
    best) and ``plan_search`` (local search on each plan) override how the run's greedy policy plays, which
    needs no retraining. With ``scenario`` the run's
    weights, unchanged, play that scenario instead (another team size, k, grid or target count): the
    configuration returned has it, and a network that cannot play it is refused with the reason."""
    config = load_config(folder)
    if symmetric_play is not None:
        config = dataclasses.replace(
            config,
            agent=dataclasses.replace(config.agent, symmetric_play=symmetric_play),
            agents=tuple(dataclasses.replace(a, symmetric_play=symmetric_play) for a in config.agents),
        )
    if pilot is not None:
        config = dataclasses.replace(config, train=dataclasses.replace(config.train, pilot=pilot))
    if plan_samples is not None:
        config = dataclasses.replace(config, agent=dataclasses.replace(config.agent, plan_samples=plan_samples))
    if plan_search is not None:
        config = dataclasses.replace(config, agent=dataclasses.replace(config.agent, plan_search=plan_search))
    payload = checkpoints.load(Path(folder) / checkpoints.NAME)
    if payload["config"] != read_text(Path(folder) / "config.toml", "config"):
        raise CheckpointError(
            f"checkpoint in {str(folder)!r} was written by another configuration than its config.toml; "
            "it belongs to another run"
        )
    if not checkpoints.finite(payload["state"]):
        raise CheckpointError(f"checkpoint in {str(folder)!r} holds NaN or infinite weights; the run diverged")
    if payload.get("learner") != config.train.learner:
        raise CheckpointError(
            f"checkpoint in {str(folder)!r} holds a {payload.get('learner')!r} learner, its config names {config.train.learner!r}"
        )
    if scenario is not None and scenario != config.scenario:
        return _playing_elsewhere(folder, config, scenario, payload["state"])
    learner = new_learner(config)
    try:
        learner.load_state_dict(payload["state"])
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint in {str(folder)!r} does not fit its config: {exc}") from None
    return config, learner


def _playing_elsewhere(
    folder: Path, trained: RunConfig, scenario: Scenario, state: dict[str, Any]
) -> tuple[RunConfig, Learner]:
    """The run's weights in a learner built for ``scenario`` (without the run's task distribution)."""
    config = dataclasses.replace(trained, scenario=scenario, tasks=TaskConfig())
    learner = new_learner(config)
    try:
        learner.load_weights(state)
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        why = str(exc).splitlines()[0]
        raise ConfigError(
            "--set",
            f"the {trained.train.learner} network of {str(folder)!r} was trained for {trained.scenario.n_uavs} UAVs "
            f"and {trained.scenario.n_targets} targets on {trained.scenario.width} x {trained.scenario.height} and "
            f"cannot play this scenario ({why}); networks with no weight tied to the team or the grid are "
            "train.learner = 'assign' and agent.network = 'team'",
        ) from None
    return config, learner


def train(
    config: RunConfig,
    out: Path | None = None,
    progress: bool = True,
    stop: Callable[[TrainResult], bool] | None = None,
    evaluate: Evaluator = rollout.summary,
    plots: bool = True,
) -> TrainResult:
    """Train the configured learner on ``config``; write a run folder to ``out`` when given.

    ``stop`` is asked after every greedy evaluation and ends training early when it returns true
    (benchmarks use it to time how long a run takes to reach a quality). ``evaluate`` scores those
    evaluations: the plain means here; :func:`dqtcp.experiments.training.train` adds the judge's.
    ``plots = False`` leaves the folder's figures to ``dqtcp plot`` (they cost a second or so of CPU).
    """
    return Trainer(config, out, evaluate, plots).run(progress, stop)


def resume(out: Path, progress: bool = True, evaluate: Evaluator = rollout.summary, plots: bool = True) -> TrainResult:
    """Go on with the run in ``out`` from its last checkpoint, exactly as if it had never stopped.

    A run killed before its first checkpoint starts again from the beginning. The checkpoint is read
    and checked before any file of the run changes, so a bad one leaves the folder as it was.
    """
    out = Path(out)
    check_no_links(out)
    config = load_config(out)
    path = out / checkpoints.NAME
    if not path.exists():
        if (out / "summary.json").exists():
            raise RunError(
                f"run {str(out)!r} has finished but its checkpoint is gone; there is nothing to resume "
                "(train it again with --force)"
            )
        with writing(out) as lock:
            remove_temporaries(out)
            trainer = Trainer(config, None, evaluate, plots)
            trainer.attach(out, None, lock)
            return trainer.run(progress)
    payload = checkpoints.load(path)
    if payload.get("complete"):
        raise RunError(f"run {str(out)!r} has finished; there is nothing to resume")
    if payload["config"] != read_text(out / "config.toml", "config"):
        raise CheckpointError(f"checkpoint in {str(out)!r} was written by another configuration than its config.toml")
    training = payload.get("training")
    if not isinstance(training, dict):
        raise CheckpointError(f"checkpoint in {str(out)!r} holds no training state to resume from")
    tied = payload["version"] >= checkpoints.TIED
    if tied:
        check_run_id(out, training.get("run") if isinstance(training.get("run"), str) else None)
    files = training.get("files", {})
    check_logs(out, files if isinstance(files, dict) else {}, digests=tied)
    trainer = Trainer(config, None, evaluate, plots)
    replay_files = ReplayFiles(out, saved=training.get("replay"), verify=tied)
    try:
        trainer.load_state_dict(payload["state"], training, replay_files)
    except (KeyError, IndexError, RuntimeError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint in {str(out)!r} does not fit its config: {exc}") from None
    # Everything was read and checked without a change; from here on this process is the folder's writer.
    with writing(out) as lock:
        remove_temporaries(out)
        trainer.attach(out, files, lock, replay_files)
        return trainer.run(progress)


@dataclasses.dataclass(frozen=True)
class RunFolder:
    """The run folder a trainer writes, as its only writer: where it is, the lock that makes it the
    only one, its logs and its replay chunks."""

    path: Path
    lock: WriterLock
    writer: RunWriter
    replay: ReplayFiles


class Trainer:
    """One training run: the batch of worlds, the learner, the random streams and the loop's state
    (:class:`LoopState`).

    Everything here is saved by :meth:`training_state` and restored by :meth:`load_state_dict`, which
    is what makes a resumed run the same, episode for episode and weight for weight.
    """

    def __init__(
        self, config: RunConfig, out: Path | None, evaluate: Evaluator = rollout.summary, plots: bool = True
    ) -> None:
        sc, tc = config.scenario, config.train
        torch.set_num_threads(tc.threads)
        self.config = config
        self.evaluate = evaluate
        self.plots = plots
        self.seed = seeds(tc.seed)
        self.act_rng = np.random.default_rng(self.seed["act"])
        self.replay_rng = np.random.default_rng(self.seed["replay"])
        check_memory(config)
        self.world = engine.World(sc, batch=tc.num_envs, seed=self.seed["world"])
        self.learner = new_learner(config)
        self.task_rng = np.random.default_rng(self.seed["tasks"])
        self.task: dict[str, int] | None = None
        """The drawn settings of the task the world plays now (None: the scenario itself)."""
        if config.tasks.active:
            self._new_task()
        self.teacher = (
            PlacementPolicy(sc, sc.objective, rematch=tc.teacher_advice, pilot=tc.pilot)
            if tc.teacher == "placement"
            else None
        )
        self.teacher_rng = np.random.default_rng(self.seed["teacher"])
        self.result = TrainResult(learner=self.learner, episodes=0, wall_time=0.0, evaluations=[])
        self.loop = LoopState(
            next_eval=tc.eval_every or tc.episodes,
            next_checkpoint=tc.checkpoint_every or tc.episodes,
            teaching=np.zeros(tc.num_envs, dtype=bool),
            visits=np.zeros((sc.width, sc.height), dtype=np.int64),
            losses=[math.nan] * config.max_uavs,
        )
        if self.teacher is not None:  # who the teacher drives in the first episodes
            Teaching(self).on_episodes_end(np.ones(tc.num_envs, dtype=bool))
        self.run_id: str | None = uuid.uuid4().hex
        """Names this run in its checkpoints and provenance.json (None: a run begun before runs had ids)."""
        self.folder: RunFolder | None = None
        if out is not None:
            self.attach(Path(out), None)

    def attach(
        self,
        out: Path,
        files: dict[str, int] | None,
        lock: WriterLock | None = None,
        replay_files: ReplayFiles | None = None,
    ) -> None:
        """Write the run folder ``out`` (a resumed run appends from the checkpoint's file lengths and
        keeps its replay chunks), as its only writer: a RunError, and nothing changed, while another
        process holds it."""
        held = (lock or WriterLock(out)).acquire()
        try:
            writer = RunWriter(out, self.config, resume_from=files, run_id=self.run_id)
        except BaseException:  # a full disk, say: the folder is left to be used again
            held.release()
            raise
        self.folder = RunFolder(out, held, writer, replay_files or ReplayFiles(out))

    def run(self, progress: bool = True, stop: Callable[[TrainResult], bool] | None = None) -> TrainResult:
        """Train to ``train.episodes`` (or until ``stop``), checkpointing on the way; then finish the folder."""
        try:
            return self._run(progress, stop)
        finally:
            if self.folder is not None:
                self.folder.lock.release()

    def _run(self, progress: bool, stop: Callable[[TrainResult], bool] | None) -> TrainResult:
        tc, learner, result = self.config.train, self.learner, self.result
        bar = _progress(tc.episodes, progress, initial=result.episodes)
        clock = _Clock(time.perf_counter() - self.loop.elapsed, 60.0 * tc.minutes, _Interrupt())
        callbacks = self._callbacks(clock, stop)
        try:
            obs = observe(self.world)
            while result.episodes < tc.episodes:
                episode = result.episodes
                view = self.world.view()
                actions, epsilons = learner.act(obs, episode, self.act_rng, view)
                advice = next((a for a in (c.on_actions(obs, actions, view) for c in callbacks) if a is not None), None)
                step = self.world.step(actions)
                for callback in callbacks:
                    callback.on_step()
                next_obs = observe(self.world)
                learner.store(obs, actions, step, next_obs, advice)
                if step.done.any():
                    self._log_episodes(step.done, epsilons)
                    self.world.reset(step.done)
                    for callback in callbacks:
                        callback.on_episodes_end(step.done)
                    next_obs = observe(self.world)
                    bar.update(int(step.done.sum()))
                    bar.set_postfix(ret=f"{np.mean(self.loop.recent):.0f}", eps=f"{epsilons[0]:.2f}", refresh=False)
                obs = next_obs
                losses = learner.update(self.replay_rng, episode)
                if losses is not None:
                    self._check_finite(losses)
                    self.loop.losses = losses
                ended_by = next((e for e in (c.on_update_end(bool(step.done.any())) for c in callbacks) if e), None)
                if ended_by is not None:
                    result.ended_by = ended_by
                    break
        except BaseException:
            if self.folder is not None:
                self.folder.writer.close()
            raise
        finally:
            clock.interrupted.restore()
            bar.close()
        self._finish(clock.start)
        return result

    def _callbacks(self, clock: _Clock, stop: Callable[[TrainResult], bool] | None) -> list[Callback]:
        """What hangs on this run's loop, in the order it is told of each moment (the random streams
        are each drawn by one callback, so the order keeps a resumed run the same)."""
        found: list[Callback] = [Visits(self)]
        if self.teacher is not None:
            found.append(Teaching(self))
        if self.task is not None:
            found.append(Tasks(self))
        return [*found, Evaluations(self, clock, stop), Checkpoints(self, clock)]

    def _finish(self, start: float) -> None:
        """After the last episode: the best weights back, the folder's summary and final checkpoint, then
        the plots (off the run's clock, once the run is saved: a plot that fails loses nothing)."""
        tc, result = self.config.train, self.result
        if self.loop.best is not None:
            self._restore_best(start)
        result.wall_time = time.perf_counter() - start
        if self.folder is not None:
            out = self.folder.path
            self.folder.writer.finish(
                result.evaluations, result.wall_time, self.loop.visits, result.episodes, result.ended_by
            )
            checkpoints.save(
                out / checkpoints.NAME, self.config.to_toml(), tc.learner, self.learner.state_dict(), training=None
            )
            self.folder.replay.committed(None)
            if self.plots:
                plot_runs([out], out)  # the lines the run recorded; `dqtcp plot` solves for more

    def _new_task(self, values: dict[str, int] | None = None) -> engine.World:
        """A world of B environments on the next task of the distribution (or on the task ``values``)."""
        if values is None:
            values, scenario = draw_task(self.config, self.task_rng)
        else:
            scenario = task(self.config, values)
        self.task = values
        self.world = engine.World(scenario, batch=self.config.train.num_envs, seed=int(self.task_rng.integers(2**62)))
        self.learner.task(scenario)
        return self.world

    def _log_episodes(self, done: NDArray[np.bool_], epsilons: list[float]) -> None:
        finished, per_uav = self.world.episode_metrics(), self.world.agent_metrics()
        for env in np.flatnonzero(done):
            self.result.episodes += 1
            row = {name: float(values[env]) for name, values in finished.items()}
            self.loop.recent = [*self.loop.recent, row["return"]][-100:]
            if self.folder is not None:
                uavs = {name: values[env].tolist() for name, values in per_uav.items()}
                task = self.world.scenario if self.task is not None else None
                self.folder.writer.episode(self.result.episodes, row, uavs, epsilons, self.loop.losses, task)

    def _check_finite(self, losses: list[float]) -> None:
        bad = next(((i, v) for i, v in enumerate(losses) if not math.isfinite(v)), None)
        if bad is None:
            return
        out = self.folder.path if self.folder is not None else None
        kept = (
            f"; the last good checkpoint in {str(out)!r} is kept (dqtcp train --resume {out})"
            if out is not None and (out / checkpoints.NAME).exists()
            else ""
        )
        raise TrainingDiverged(
            f"training diverged at episode {self.result.episodes}: UAV {bad[0]}'s TD loss is {bad[1]}{kept}; "
            "try a smaller agent.lr, agent.reward_scale or agent.grad_clip"
        )

    def _evaluate(self, start: float) -> None:
        tc, result = self.config.train, self.result
        self.loop.next_eval = _next(result.episodes, tc.eval_every, tc.episodes)
        report = evaluate_greedy(self.config, self.learner, self.seed["eval"], self.evaluate)
        report.update(episode=float(result.episodes), wall_time=time.perf_counter() - start)
        result.evaluations.append(report)
        if self.folder is not None:
            self.folder.writer.evaluation(report)
        if tc.keep_best and (self.loop.best is None or _merit(self.config, report) >= self.loop.best[0]):
            self.loop.best = (_merit(self.config, report), copy.deepcopy(self.learner.state_dict()))

    def _restore_best(self, start: float) -> None:
        assert self.loop.best is not None
        result = self.result
        self.learner.load_state_dict(self.loop.best[1])
        report = evaluate_greedy(self.config, self.learner, self.seed["eval"], self.evaluate)
        kept = next(e["episode"] for e in reversed(result.evaluations) if _merit(self.config, e) == self.loop.best[0])
        report.update(episode=float(result.episodes), wall_time=time.perf_counter() - start, kept_from=kept)
        result.evaluations.append(report)
        if self.folder is not None:
            self.folder.writer.evaluation(report)

    def _checkpoint(self) -> None:
        if self.folder is None:
            return
        folder = self.folder
        state = self.learner.state_dict()
        if not checkpoints.finite(state):
            kept = (
                f"the last good checkpoint in {str(folder.path)!r} is kept"
                if (folder.path / checkpoints.NAME).exists()
                else "no checkpoint had been written yet"
            )
            raise TrainingDiverged(
                f"training diverged by episode {self.result.episodes}: the networks hold NaN or infinite weights; {kept}"
            )
        training = self.training_state()
        replay = folder.replay.save(self.learner.replays()) if self.config.train.checkpoint_replay else None
        training.update(replay=replay, files=folder.writer.sync(self.result.episodes))
        checkpoints.save(
            folder.path / checkpoints.NAME, self.config.to_toml(), self.config.train.learner, state, training
        )
        folder.replay.committed(replay)

    def training_state(self) -> dict[str, Any]:
        """Everything but the learner's weights and the replay that the run needs to go on exactly."""
        return {
            **self.loop.saved(self.result),
            "run": self.run_id,
            "world": self.world.state_dict(),
            "task": self.task,
            "rngs": {
                "act": self.act_rng.bit_generator.state,
                "replay": self.replay_rng.bit_generator.state,
                "teacher": self.teacher_rng.bit_generator.state,
                "tasks": self.task_rng.bit_generator.state,
                "torch": torch.get_rng_state(),
            },
        }

    def load_state_dict(
        self, state: dict[str, Any], training: dict[str, Any], replay_files: ReplayFiles | None = None
    ) -> None:
        """Restore the learner's ``state`` and a checkpoint's ``training`` state, its replay read from
        ``replay_files`` where the checkpoint names chunk files."""
        self.learner.load_state_dict(state)
        self.loop.restore(training, self.result)
        self.run_id = training["run"] if isinstance(training.get("run"), str) else None
        if self.task is not None:
            self._new_task({key: int(v) for key, v in training["task"].items()})
        self.world.load_state_dict(training["world"])
        replays = self.learner.replays()
        if training["replay"] is not None:
            if len(training["replay"]) != len(replays):
                raise ValueError(
                    f"checkpoint holds {len(training['replay'])} replay buffers, the learner {len(replays)}"
                )
            for buffer, saved in zip(replays, training["replay"]):
                if is_manifest(saved):
                    if replay_files is None:
                        raise ValueError("the checkpoint's replay lies in chunk files, and no run folder was given")
                    saved = replay_files.load(saved)
                buffer.load_state_dict(saved)
        rngs = training["rngs"]
        self.act_rng.bit_generator.state = rngs["act"]
        self.replay_rng.bit_generator.state = rngs["replay"]
        if self.task is not None:
            self.task_rng.bit_generator.state = rngs["tasks"]
        if rngs["teacher"] is not None:  # None: a checkpoint from before teachers, with no teaching flags
            self.teacher_rng.bit_generator.state = rngs["teacher"]
            self.loop.teaching = np.asarray(training["loop"]["teaching"], dtype=bool).copy()
        torch.set_rng_state(rngs["torch"])


@dataclasses.dataclass(frozen=True)
class _Clock:
    """When the run (re)started on the wall clock, its budget in seconds (0: none) and the Ctrl-C flag."""

    start: float
    budget: float
    interrupted: _Interrupt

    def out_of_time(self) -> bool:
        return self.budget > 0 and time.perf_counter() - self.start >= self.budget


class Callback:
    """Something that hangs on the training loop, in Stable-Baselines3's manner: told of each moment of
    the loop, it keeps its state in the trainer's :class:`LoopState` (so checkpoints hold it) and draws
    only its own random stream."""

    def __init__(self, trainer: Trainer) -> None:
        self.trainer = trainer

    def on_actions(
        self, obs: NDArray[np.float32], actions: NDArray[np.int64], view: engine.WorldView
    ) -> NDArray[np.int64] | None:
        """Before the step: may change ``actions`` in place, and return advice for the replay (one
        callback at most advises)."""
        return None

    def on_step(self) -> None:
        """After the world stepped."""

    def on_episodes_end(self, done: NDArray[np.bool_]) -> None:
        """After the ``done`` episodes were logged and their worlds reset."""

    def on_update_end(self, episodes_ended: bool) -> str | None:
        """After the learner's gradient steps: what ends training now (``TrainResult.ended_by``), or None."""
        return None


class Visits(Callback):
    """Counts how often a UAV stood on each cell of the run's grid (tasks on other grids are not counted)."""

    def on_step(self) -> None:
        trainer = self.trainer
        world, visits = trainer.world, trainer.loop.visits
        if (world.scenario.width, world.scenario.height) == visits.shape:
            np.add.at(visits, (world.uav_pos[..., 0].ravel(), world.uav_pos[..., 1].ravel()), 1)


class Teaching(Callback):
    """The teacher (``train.teacher``): drives a falling share of the episodes and advises in every step.
    Its state (the teaching flags, its random stream) is the trainer's, so checkpoints hold it."""

    def on_actions(
        self, obs: NDArray[np.float32], actions: NDArray[np.int64], view: engine.WorldView
    ) -> NDArray[np.int64] | None:
        """The teacher's actions (NO_ADVICE where it gives none), put in ``actions`` where it drives."""
        trainer = self.trainer
        assert trainer.teacher is not None
        teaching = trainer.loop.teaching
        advice = np.full_like(actions, NO_ADVICE)
        if trainer.config.train.teacher_advice:
            advice[:] = trainer.teacher.act(obs, view)
        elif teaching.any():
            advice[teaching] = trainer.teacher.act(obs[teaching], view.rows(teaching))
        actions[teaching] = advice[teaching]
        return advice

    def on_episodes_end(self, done: NDArray[np.bool_]) -> None:
        """Which of the episodes starting now the teacher drives: a share falling linearly to zero."""
        trainer, tc = self.trainer, self.trainer.config.train
        share = tc.teacher_share * max(0.0, 1.0 - trainer.result.episodes / tc.teacher_episodes)
        trainer.loop.teaching[done] = trainer.teacher_rng.random(int(done.sum())) < share


class Tasks(Callback):
    """The run's task distribution (``[tasks]``): a round of episodes that ends together draws the next task."""

    def on_episodes_end(self, done: NDArray[np.bool_]) -> None:
        if done.all():
            self.trainer._new_task()


class Evaluations(Callback):
    """Greedy evaluations every ``train.eval_every`` episodes and at the end, the time budget (checked
    only as episodes end, so a budgeted run stops at an episode count a rerun can name) and ``stop``."""

    def __init__(self, trainer: Trainer, clock: _Clock, stop: Callable[[TrainResult], bool] | None) -> None:
        super().__init__(trainer)
        self.clock, self.stop = clock, stop

    def on_update_end(self, episodes_ended: bool) -> str | None:
        trainer, tc = self.trainer, self.trainer.config.train
        episodes = trainer.result.episodes
        out_of_time = episodes_ended and self.clock.out_of_time()
        if episodes < trainer.loop.next_eval and episodes < tc.episodes and not out_of_time:
            return None
        trainer._evaluate(self.clock.start)
        if out_of_time:
            return "minutes"
        return "stop" if self.stop is not None and self.stop(trainer.result) else None


class Checkpoints(Callback):
    """A checkpoint every ``train.checkpoint_every`` episodes, and one at the first Ctrl-C before stopping."""

    def __init__(self, trainer: Trainer, clock: _Clock) -> None:
        super().__init__(trainer)
        self.clock = clock

    def on_update_end(self, episodes_ended: bool) -> str | None:
        trainer, tc = self.trainer, self.trainer.config.train
        episodes, interrupted = trainer.result.episodes, bool(self.clock.interrupted)
        if episodes < trainer.loop.next_checkpoint and not interrupted:
            return None
        if episodes >= trainer.loop.next_checkpoint:
            trainer.loop.next_checkpoint = _next(episodes, tc.checkpoint_every, tc.episodes)
        trainer.loop.elapsed = time.perf_counter() - self.clock.start
        trainer._checkpoint()
        if interrupted:
            where = f"; go on with: dqtcp train --resume {trainer.folder.path}" if trainer.folder else ""
            raise TrainingInterrupted(f"interrupted at episode {episodes}{where}")
        return None


def _next(episodes: int, every: int, total: int) -> int:
    return (episodes // every + 1) * every if every else total


class _Interrupt:
    """Turns the first Ctrl-C into a flag the loop checks between steps, so it can checkpoint first."""

    def __init__(self) -> None:
        self.raised = False
        self._previous: Any = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        self.raised = True
        self.restore()

    def __bool__(self) -> bool:
        return self.raised

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _merit(config: RunConfig, report: dict[str, float]) -> tuple[float, ...]:
    """What keep_best maximises: the return, or under objective 'k_coverage' the k-coverage first."""
    if config.scenario.objective == "k_coverage":
        return (report["k_coverage"], report["return"])
    return (report["return"],)


def evaluate_greedy(
    config: RunConfig, learner: Learner, seed: int, evaluate: Evaluator = rollout.summary
) -> dict[str, float]:
    """Mean metrics of the learner's greedy policy over ``train.eval_episodes`` episodes (on held-out
    layouts when training draws random ones, so the curve shows generalisation, not memory)."""
    sc = config.scenario
    pool: Pool = "heldout" if sc.layout == "random" and sc.holdout > 0 else "train"
    return evaluate(sc, learner.policy(), config.train.eval_episodes, seed, pool)


class _Quiet:
    def update(self, n: int = 1) -> None: ...
    def set_postfix(self, *args: object, **kwargs: object) -> None: ...
    def close(self) -> None: ...


def _progress(total: int, show: bool, initial: int = 0) -> Any:
    if not show:
        return _Quiet()
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="ep", desc="train", dynamic_ncols=True, mininterval=0.5)

"""Gradient steps per CPU-second: dqtcp's learner and trainer against a bare torch loop on the same shapes.

For two networks, the default MLP of paper-single and the relational network of
``examples/random-single.toml`` (with its batch, offset table, mirroring and Polyak target), times in
interleaved rounds, one torch thread, CPU seconds of this process:

- ``bare torch``: the limit. The same network and batch in a hand-written Double-DQN loop: batches
  indexed from tensors already in torch, ``torch.optim.Adam(fused=True)``, ``clip_grad_norm_``, the
  target synced as the config says. No environment, no replay bookkeeping, no augmentation.
- ``learner.update``: dqtcp's learner on a replay filled by random play, as the trainer calls it
  (sampling, mirroring where the config asks, the TD step, the target sync).
- ``train()``: a whole training run in this process (environments, acting, evaluations and all),
  its gradient steps over its CPU seconds.
- ``train() in a fresh process`` (paper-single only): the same run as a script that imports the trainer
  and calls it, with no run folder: what the loop costs with its imports.
- ``dqtcp train`` (paper-single only): the command as a fresh process, imports and the run folder's
  files and plots included, its gradient steps over the child's CPU seconds; and the same with
  ``--no-plots``, which leaves the figures to ``dqtcp plot``.

The last column is each measure's share of ``train()``'s rate, the loop alone.

Writes ``benchmarks/results/gradient_steps.md``.

    python -m benchmarks.gradient_steps
    python -m benchmarks.gradient_steps --rounds 1 --steps 300
"""

from __future__ import annotations

import argparse
import copy
import functools
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import RESULTS
from dqtcp import config
from dqtcp.config import RunConfig
from dqtcp.experiments.training import train
from dqtcp.learn.dqn import DQNAgent
from dqtcp.learn.learners import IndependentLearner
from dqtcp.learn.train import new_learner
from dqtcp.rundir import checkpoints
from dqtcp.world import engine
from dqtcp.world.observation import observe

REPORT = RESULTS / "gradient_steps.md"
EXAMPLES = Path(__file__).parent.parent / "examples"
NETWORKS: dict[str, tuple[Path | None, list[str], list[str]]] = {
    "MLP (paper-single)": (None, [], []),  # the default run: 600 episodes, evaluated every 40
    "relational (random-single)": (
        EXAMPLES / "random-single.toml",
        [],
        ["train.episodes=1200", "train.minutes=0", "train.eval_every=600", "train.eval_episodes=20"],
    ),
}
"""Each network: its config file, overrides for every measure, and the extra ones of the train() run."""


def _config(name: str, extra: Sequence[str] = ()) -> RunConfig:
    path, common, _ = NETWORKS[name]
    return config.load(path, preset=None if path else "paper-single", overrides=[*common, *extra])


def _filled(cfg: RunConfig) -> IndependentLearner:
    """A learner whose replay holds what random play stores until learning starts."""
    learner = new_learner(cfg)
    assert isinstance(learner, IndependentLearner), "the bare loop stands for one DQN agent"
    world = engine.World(cfg.scenario, batch=cfg.train.num_envs, seed=0)
    rng = np.random.default_rng(0)
    obs = observe(world)
    while len(learner.buffers[0]) < max(cfg.train.learning_starts, cfg.agent.batch_size) * 2:
        actions = rng.integers(0, engine.N_ACTIONS, size=(cfg.train.num_envs, cfg.scenario.n_uavs))
        step = world.step(actions)
        next_obs = observe(world)
        learner.store(obs, actions, step, next_obs)
        if step.done.any():
            world.reset(step.done)
            next_obs = observe(world)
        obs = next_obs
    return learner


def bare(cfg: RunConfig, steps: int) -> float:
    """Gradient steps per CPU-second of the hand-written loop."""
    learner = _filled(cfg)
    agent: DQNAgent = learner.agents[0]
    buffer = learner.buffers[0]
    ac = cfg.agent
    n = buffer.filled * buffer.width
    obs = torch.from_numpy(buffer.obs[: buffer.filled].reshape(n, -1).copy())
    next_obs = torch.from_numpy(buffer.next_obs[: buffer.filled].reshape(n, -1).copy())
    actions = torch.from_numpy(buffer.actions[: buffer.filled].reshape(n).copy())
    rewards = torch.from_numpy(buffer.rewards[: buffer.filled].reshape(n).copy())
    discount = torch.where(torch.from_numpy(buffer.ends[: buffer.filled].reshape(n)), 0.0, ac.gamma)
    online = copy.deepcopy(agent.online)
    target = copy.deepcopy(online).requires_grad_(False)
    adam = torch.optim.Adam(online.parameters(), lr=ac.lr, fused=True)
    gen = torch.Generator().manual_seed(0)

    def one(t: int) -> None:
        i = torch.randint(n, (ac.batch_size,), generator=gen)
        o, o2 = obs[i], next_obs[i]
        with torch.no_grad():
            best = online(o2).argmax(-1, keepdim=True)
            y = rewards[i] * agent.reward_scale + discount[i] * target(o2).gather(1, best).squeeze(1)
        q = online(o).gather(1, actions[i][:, None]).squeeze(1)
        loss = torch.nn.functional.mse_loss(q, y)
        adam.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(online.parameters(), ac.grad_clip)
        adam.step()
        with torch.no_grad():
            if ac.tau < 1:
                torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), ac.tau)
            elif t % ac.target_update == 0:
                target.load_state_dict(online.state_dict())

    return _rate(one, steps)


def learner_update(cfg: RunConfig, steps: int) -> float:
    """Gradient steps per CPU-second of dqtcp's learner, as the trainer calls it."""
    learner = _filled(cfg)
    rng = np.random.default_rng(0)
    per_call = cfg.train.updates_per_step
    calls = max(1, steps // per_call)
    return _rate(lambda t: learner.update(rng, episode=0), calls) * per_call


def _rate(one: Callable[[int], object], count: int) -> float:
    for t in range(min(20, count)):  # warm: the first steps allocate the optimiser's moments
        one(t)
    cpu = time.process_time()
    for t in range(count):
        one(t)
    return count / (time.process_time() - cpu)


def whole_run(cfg: RunConfig) -> float:
    """Gradient steps per CPU-second of train() in this process."""
    cpu = time.process_time()
    result = train(cfg, progress=False)
    assert isinstance(result.learner, IndependentLearner)
    updates = sum(a.updates for a in result.learner.agents)
    return updates / (time.process_time() - cpu)


SCRIPT = """
import sys, torch
from dqtcp import config
from dqtcp.learn.train import train
torch.set_num_threads(1)
result = train(config.build(preset="paper-single", overrides=sys.argv[1:]), progress=False)
print(sum(agent.updates for agent in result.learner.agents))
"""


def fresh_process(overrides: list[str]) -> float:
    """Gradient steps per CPU-second of train() run by a fresh Python process (paper-single), imports included."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run([sys.executable, "-c", SCRIPT, *overrides], check=True, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return int(done.stdout.split()[-1]) / cpu


def command(overrides: list[str], flags: Sequence[str] = ()) -> float:
    """Gradient steps per CPU-second of ``dqtcp train`` as a fresh process (paper-single)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        dqtcp = Path(sys.executable).with_name("dqtcp")
        args = [str(dqtcp), "train", "--preset", "paper-single", "--out", str(out), "--quiet", *flags]
        subprocess.run(
            [*args, *[f"--set={o}" for o in overrides]],
            check=True,
            stdout=subprocess.DEVNULL,
            env={**os.environ, "MPLBACKEND": "Agg"},
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        state = checkpoints.read(out / checkpoints.NAME, "checkpoint")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return sum(agent["updates"] for agent in state["state"]["agents"]) / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the table shows medians")
    parser.add_argument("--steps", type=int, default=1000, help="gradient steps per timed loop")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rates: dict[tuple[str, str], list[float]] = {}
    for r in range(args.rounds):
        for name, (_, _, run_extra) in NETWORKS.items():
            cfg, run_cfg = _config(name), _config(name, run_extra)
            measures: dict[str, Callable[[], float]] = {
                "bare torch": functools.partial(bare, cfg, args.steps),
                "learner.update": functools.partial(learner_update, cfg, args.steps),
                "train()": functools.partial(whole_run, run_cfg),
            }
            if NETWORKS[name][0] is None:
                measures["train() in a fresh process"] = functools.partial(fresh_process, run_extra)
                measures["dqtcp train"] = functools.partial(command, run_extra)
                measures["dqtcp train --no-plots"] = functools.partial(command, run_extra, ["--no-plots"])
            for what, measure in measures.items():
                rates.setdefault((name, what), []).append(measure())
                print(
                    f"round {r + 1}: {name}, {what}: {rates[name, what][-1]:.0f} gradient steps per CPU-s", flush=True
                )
    REPORT.write_text(report(rates, args))
    print(REPORT.read_text())


def report(rates: dict[tuple[str, str], list[float]], args: argparse.Namespace) -> str:
    load = os.getloadavg()[0]
    lines = [
        "# Gradient steps per CPU-second: dqtcp against a bare torch loop",
        "",
        f"Median of {args.rounds} interleaved round(s), {args.steps} gradient steps per timed loop, one torch "
        f"thread; load average {load:.2f} on {os.cpu_count()} cores when it ended. "
        "Command: `python -m benchmarks.gradient_steps`.",
        "",
        "| network | measure | gradient steps per CPU-s | share of bare torch | share of train() |",
        "|---|---|---|---|---|",
    ]
    for name in NETWORKS:
        limit = statistics.median(rates[name, "bare torch"])
        loop = statistics.median(rates[name, "train()"])
        for (net, what), values in rates.items():
            if net == name:
                rate = statistics.median(values)
                lines.append(f"| {name} | {what} | {rate:,.0f} | {rate / limit:.2f} | {rate / loop:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()

"""Training throughput and time to quality on paper-single: dqtcp's trainer against Stable-Baselines3 DQN.

Every run uses one torch thread and the same seeds, and is evaluated greedily on the preset's layout
as it trains, every 20 episodes (SB3 every 600 steps, the same). A run stops once its greedy policy scores >= 0.99 (the optimality score of docs/semantics.md), or
at its cap, when a failure is reported as a failure. Seconds count from the call that builds the
learner (``train()``, SB3's ``DQN(...)``) to the evaluation that saw the score, setup included on
both sides. Runs:

- ``dqtcp default``: the preset's recipe (8 environments, 2 gradient steps per batch step, learning rate
  2e-3, exploration over 200 episodes), tuned on seeds 0-9 by ``scripts/tune_paper_single.py``;
- ``dqtcp throughput``: 256 environments and 2 gradient steps of 256 per batch step, which trades
  samples for wall time;
- ``SB3 DQN``: Stable-Baselines3's DQN on our Gymnasium environment, rewards scaled by 0.01,
  ``train_freq=4``, ``gradient_steps=1``, capped at ``--sb3-steps`` steps;
- ``SB3 DQN, RL Zoo settings``: the same with RL Zoo's tuned DQN settings for CartPole-v1 (a small
  discrete task like ours: 2.3e-3, batch 64, 128 gradient steps every 256 steps, target update every
  10, exploration over 16% of its 50,000 steps to 0.04, a [256, 256] MLP): SB3 at its strongest.
- ``SB3 PPO, RL Zoo settings``: Stable-Baselines3's PPO with RL Zoo's tuned CartPole-v1 settings (8
  environments, 32 steps each per rollout, 20 epochs of batches of 256, GAE 0.8, gamma 0.98, learning
  rate and clip range falling linearly from 1e-3 and 0.2 over 100,000 steps). Four variants of it
  (``PPO_RUNS``: entropy 0.01 and 0.05, gamma 0.99 with GAE 0.95, a learning rate of 3e-3) were tried
  on seeds 0-4 (``results/ppo_tuning.md``): none reached 0.99 there, so the table keeps the zoo's.

Writes ``benchmarks/results/training.md``. Needs ``pip install stable-baselines3`` for the SB3 rows.

    python -m benchmarks.training --workers 2                      # seeds 11-15, which no setting was tuned on
    python -m benchmarks.training --seeds 0 1 --sb3-steps 20000
    python -m benchmarks.training --runners "dqtcp default" "SB3 DQN, RL Zoo settings"
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, Stopwatch, run_jobs, write_report

REPORT = RESULTS / "training.md"
EVAL_EPISODES = 20
"""Episodes between greedy evaluations, for dqtcp's default and both SB3 runs alike."""
OURS = {
    "dqtcp default": ["train.episodes=3000", f"train.eval_every={EVAL_EPISODES}"],
    "dqtcp throughput": [
        "train.num_envs=256",
        "train.updates_per_step=2",
        "agent.batch_size=256",
        "agent.epsilon_decay_episodes=8000",
        "train.episodes=60000",
        "train.eval_every=512",
    ],
}


def ours(job: tuple[str, int, int]) -> dict[str, object]:
    name, seed, _ = job
    return {"runner": name, **to_quality(OURS[name], seed)}


def to_quality(overrides: list[str], seed: int) -> dict[str, object]:
    """One dqtcp run on paper-single with these settings, stopped at 0.99: its speed and when it got there."""
    from dqtcp import config
    from dqtcp.experiments.training import train

    cfg = config.build(preset="paper-single", overrides=[f"train.seed={seed}", *overrides])
    marks: dict[float, tuple[float, float, float]] = {}
    clock = Stopwatch()  # from the call, as SB3's runs count from building the model

    def stop(result: Any) -> bool:
        score = result.final.get("optimality", 0.0)
        for level in (0.95, 0.99):
            if score >= level and level not in marks:
                marks[level] = (result.episodes, clock.wall, clock.cpu)
        return score >= 0.99

    result = train(cfg, progress=False, stop=stop)
    steps = result.episodes * cfg.scenario.max_steps
    updates = sum(getattr(a, "updates", 0) for a in getattr(result.learner, "agents", []))
    return {
        "seed": seed,
        "env_sps": steps / result.wall_time,
        "grad_sps": updates / result.wall_time,
        **_marks(marks),
        "final": result.final["optimality"],
        "wall": result.wall_time,
    }


SB3: dict[str, dict[str, Any]] = {
    "SB3 DQN": {"learning_starts": 1000, "train_freq": 4, "gradient_steps": 1, "target_update_interval": 1000},
    "SB3 DQN, RL Zoo settings": {
        "learning_rate": 2.3e-3,
        "batch_size": 64,
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "gamma": 0.99,
        "target_update_interval": 10,
        "train_freq": 256,
        "gradient_steps": 128,
        "exploration_fraction": 0.16,
        "exploration_final_eps": 0.04,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
}
"""Stable-Baselines3's settings per runner (RL Zoo's hyperparams/dqn.yml, CartPole-v1, for the tuned one)."""
PPO_ZOO: dict[str, Any] = {
    "n_envs": 8,
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": ("linear", 1e-3),
    "clip_range": ("linear", 0.2),
}
"""RL Zoo's tuned PPO settings for CartPole-v1 (hyperparams/ppo.yml, 100,000 steps); ("linear", x) falls
from x to 0 over the run, as the zoo's ``lin_x``."""
PPO_RUNS: dict[str, dict[str, Any]] = {
    "SB3 PPO, RL Zoo settings": PPO_ZOO,
    "SB3 PPO, entropy 0.01": {**PPO_ZOO, "ent_coef": 0.01},
    "SB3 PPO, entropy 0.05": {**PPO_ZOO, "ent_coef": 0.05},
    "SB3 PPO, gamma 0.99, GAE 0.95": {**PPO_ZOO, "gamma": 0.99, "gae_lambda": 0.95},
    "SB3 PPO, lr 3e-3": {**PPO_ZOO, "learning_rate": ("linear", 3e-3)},
}
"""Stable-Baselines3's PPO per runner: RL Zoo's CartPole-v1 settings, and the variants the tuning sweep
tried on seeds 0-4 (``--runners`` picks them; ``scripts/tune_paper_single.py`` does not run them)."""
SB3_STEPS = {"SB3 DQN, RL Zoo settings": 50_000, **dict.fromkeys(PPO_RUNS, 100_000)}
"""Runs whose schedule is set by their own step budget (RL Zoo's n_timesteps) rather than --sb3-steps."""
DEFAULT_RUNNERS = [
    "dqtcp default",
    "dqtcp throughput",
    "SB3 DQN",
    "SB3 DQN, RL Zoo settings",
    "SB3 PPO, RL Zoo settings",
]


def sb3(job: tuple[str, int, int]) -> dict[str, object]:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    import dqtcp
    from dqtcp.judge import oracle
    from dqtcp.world.engine import optimality_score

    name, seed, cap = job
    settings = dict(SB3.get(name) or PPO_RUNS[name])
    cap = SB3_STEPS.get(name, cap)
    torch.set_num_threads(1)
    scenario = dqtcp.preset("paper-single")
    optimum = oracle.optimal_return(scenario)

    def scaled() -> gym.Env[Any, Any]:
        return gym.wrappers.TransformReward(gym.make("dqtcp/TargetCoverage-v1", scenario=scenario), lambda r: 0.01 * r)

    probe = gym.make("dqtcp/TargetCoverage-v1", scenario=scenario)
    marks: dict[float, tuple[float, float, float]] = {}
    clock = Stopwatch()

    class Probe(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % (EVAL_EPISODES * scenario.max_steps):
                return True
            obs, _ = probe.reset(seed=0)
            total, done = 0.0, False
            while not done:
                action, _ = self.model.predict(obs, deterministic=True)
                obs, reward, term, trunc, _ = probe.step(int(action))
                total += float(reward)
                done = term or trunc
            score = float(optimality_score(total, optimum, scenario))
            for level in (0.95, 0.99):
                if score >= level and level not in marks:
                    marks[level] = (self.num_timesteps / scenario.max_steps, clock.wall, clock.cpu)
            self.last_score = score
            return score < 0.99

    model = sb3_model("ppo" if name in PPO_RUNS else "dqn", settings, scaled, seed)
    probe_cb = Probe()
    model.learn(total_timesteps=cap, callback=probe_cb)
    wall = clock.wall
    steps = model.num_timesteps
    if name in PPO_RUNS:
        rollout = model.n_steps * model.n_envs
        grads = steps // rollout * model.n_epochs * -(-rollout // model.batch_size)
    else:
        grads = max(0, steps - settings["learning_starts"]) // settings["train_freq"] * settings["gradient_steps"]
    return {
        "runner": name,
        "seed": seed,
        "env_sps": steps / wall,
        "grad_sps": grads / wall,
        **_marks(marks),
        "final": getattr(probe_cb, "last_score", float("nan")),
        "wall": wall,
    }


def sb3_model(algorithm: str, settings: dict[str, Any], make_env: Callable[[], Any], seed: int) -> Any:
    """SB3's ``"ppo"`` (on ``n_envs`` copies of ``make_env``'s env) or ``"dqn"`` with ``settings`` as RL Zoo
    writes them: a ("linear", x) learning rate or clip range falls from x to 0 over the run."""
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_util import make_vec_env

    settings = dict(settings)
    if algorithm == "dqn":
        return DQN("MlpPolicy", make_env(), seed=seed, verbose=0, **settings)
    n_envs = settings.pop("n_envs")
    for key in ("learning_rate", "clip_range"):
        if isinstance(settings.get(key), tuple):
            _, start = settings[key]
            settings[key] = lambda left, start=start: left * start  # SB3 passes the share of the run left
    return PPO("MlpPolicy", make_vec_env(make_env, n_envs=n_envs, seed=seed), seed=seed, verbose=0, **settings)


def _marks(marks: dict[float, tuple[float, float, float]]) -> dict[str, float | None]:
    """Episodes, wall seconds and CPU seconds at which a run first reached 0.95 and 0.99 (None: never)."""
    row: dict[str, float | None] = {}
    for level, tag in ((0.95, "95"), (0.99, "99")):
        episodes, wall, cpu = marks.get(level, (None, None, None))
        row |= {f"episodes_{tag}": episodes, f"seconds_{tag}": wall, f"cpu_{tag}": cpu}
    return row


def one_run(job: tuple[str, int, int]) -> dict[str, object]:
    return sb3(job) if job[0] in SB3 or job[0] in PPO_RUNS else ours(job)


def _against_tuned(rows: list[dict[str, object]]) -> str:
    """The bar: dqtcp's default CPU time to 0.99 as a share of tuned SB3's, medians over seeds (a run that
    never got there counts as slower than every other); wall seconds beside them."""

    def median(runner: str, key: str) -> float:
        times = [r[key] for r in rows if r["runner"] == runner]
        return statistics.median(math.inf if t is None else float(t) for t in times)  # type: ignore[arg-type]

    ours, tuned = "dqtcp default", "SB3 DQN, RL Zoo settings"
    if not any(r["runner"] == tuned for r in rows) or not any(r["runner"] == ours for r in rows):
        return "dqtcp default and tuned SB3 were not both run, so there is no ratio."
    cpu, wall = (
        (median(ours, "cpu_99"), median(tuned, "cpu_99")),
        (median(ours, "seconds_99"), median(tuned, "seconds_99")),
    )
    if math.isinf(cpu[0]) or math.isinf(cpu[1]):
        return "dqtcp default or tuned SB3 did not reach 0.99 on most seeds, so there is no ratio."
    return (
        f"Median CPU-seconds to 0.99 (a run that never got there counts as the slowest): dqtcp default {cpu[0]:.2f}, "
        f"SB3 with RL Zoo's settings {cpu[1]:.2f}, a ratio of {cpu[0] / cpu[1]:.2f} (the target is 0.33 or less); "
        f"in wall seconds {wall[0]:.2f} against {wall[1]:.2f}, {wall[0] / wall[1]:.2f}."
    )


def _median(values: list[object]) -> str:
    hits = [float(v) for v in values if v is not None]  # type: ignore[arg-type]
    if not hits:
        return "never"
    text = f"{statistics.median(hits):.1f}" if max(hits) < 100 else f"{statistics.median(hits):.0f}"
    return text + (f" ({len(values) - len(hits)} never)" if len(hits) < len(values) else "")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[11, 12, 13, 14, 15],
        help="seeds to run (default 11-15: dqtcp's recipe was tuned on seeds 0-9, so these test it)",
    )
    p.add_argument("--sb3-steps", type=int, default=100_000, help="cap of each SB3 run in environment steps")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=REPORT)
    p.add_argument("--runners", nargs="+", choices=[*OURS, *SB3, *PPO_RUNS], default=DEFAULT_RUNNERS, metavar="RUNNER")
    args = p.parse_args()
    runners = args.runners
    # Interleaved, seed by seed, so that a change in the machine's load falls on every runner alike.
    jobs = [(r, s, args.sb3_steps) for s in args.seeds for r in runners]
    clock = Stopwatch()
    rows = run_jobs(
        one_run,
        jobs,
        args.workers,
        lambda r: f"{r['runner']} seed {r['seed']}: {r['env_sps']:,.0f} env steps/s, 0.99 after {r['seconds_99']} s",
    )
    lines = [
        "| runner | env steps/s | gradient steps/s | episodes to 0.95 | episodes to 0.99 | s to 0.95 | s to 0.99 | CPU-s to 0.99 | final score | x SB3 env steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    sb3_rows = [r for r in rows if r["runner"] == "SB3 DQN"]  # the defaults: the column's unit
    sb3_sps = statistics.mean(float(r["env_sps"]) for r in sb3_rows) if sb3_rows else float("nan")  # type: ignore[arg-type]
    for runner in runners:
        rs = [r for r in rows if r["runner"] == runner]
        sps = statistics.mean(float(r["env_sps"]) for r in rs)  # type: ignore[arg-type]
        lines.append(
            f"| {runner} | {sps:,.0f} | {statistics.mean(float(r['grad_sps']) for r in rs):,.0f} "  # type: ignore[arg-type]
            f"| {_median([r['episodes_95'] for r in rs])} | {_median([r['episodes_99'] for r in rs])} "
            f"| {_median([r['seconds_95'] for r in rs])} | {_median([r['seconds_99'] for r in rs])} "
            f"| {_median([r['cpu_99'] for r in rs])} "
            f"| {statistics.mean(float(r['final']) for r in rs):.3f} "  # type: ignore[arg-type]
            f"| {'-' if math.isnan(sb3_sps) else f'{sps / sb3_sps:.1f}x'} |"
        )
    header = (
        "# Training on paper-single: dqtcp against Stable-Baselines3 DQN and PPO\n\n"
        f"Seeds {', '.join(map(str, args.seeds))} per runner (dqtcp's recipe and RL Zoo's settings were tuned on "
        "other seeds: dqtcp's on 0-9 by `scripts/tune_paper_single.py`), "
        f"{args.workers} run(s) at once, one torch thread each; runs stop at an optimality "
        f"score of 0.99, SB3 runs are capped at {args.sb3_steps:,} steps (the RL Zoo one at its own 50,000). "
        f"Total {clock.wall:.0f} s, "
        f"the runners interleaved seed by seed; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
        "when it ended. "
        f"Command: `python -m benchmarks.training --workers {args.workers} --seeds {' '.join(map(str, args.seeds))}"
        + ("" if runners == DEFAULT_RUNNERS else " --runners " + " ".join(f'"{r}"' for r in runners))
        + ("" if args.out == REPORT else f" --out {args.out}")
        + "`. "
        "The env reports the step limit as terminated (time left is observed), so SB3 does not bootstrap "
        "there, as dqtcp does not.\n\n" + _against_tuned(rows)
    )
    columns = ("runner", "seed", "env steps/s", "s to 0.99", "CPU-s to 0.99", "episodes to 0.99", "final score")
    per_run = [
        (
            r["runner"],
            r["seed"],
            f"{float(r['env_sps']):,.0f}",
            "never" if r["seconds_99"] is None else f"{float(r['seconds_99']):.1f}",
            "never" if r["cpu_99"] is None else f"{float(r['cpu_99']):.1f}",
            r["episodes_99"] or "never",
            f"{float(r['final']):.3f}",
        )  # type: ignore[arg-type]
        for r in sorted(rows, key=lambda r: (runners.index(str(r["runner"])), str(r["seed"])))
    ]
    write_report(args.out, header, "\n".join(lines), columns, per_run)
    plot(rows, runners, args.out.with_suffix(".png"))


def plot(rows: list[dict[str, object]], runners: list[str], path: Path) -> None:
    """Two bar charts of medians over the seeds that got there (dots: each seed; a label counts the others):
    environment steps per second, and seconds until the greedy policy scores 0.99."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=100)
    for ax, key, label in (
        (axes[0], "env_sps", "environment steps per second"),
        (axes[1], "seconds_99", "seconds to an optimality score of 0.99"),
    ):
        for i, runner in enumerate(runners):
            values = [float(r[key]) for r in rows if r["runner"] == runner and r[key] is not None]  # type: ignore[arg-type]
            missed = sum(1 for r in rows if r["runner"] == runner and r[key] is None)
            colour = ("#c63", "#e95")[i % 2] if runner in SB3 else ("#136", "#38a")[i % 2]
            ax.bar(i, statistics.median(values) if values else 0.0, color=colour)
            ax.plot([i] * len(values), values, "k.", ms=5)
            if missed:
                ax.annotate(
                    f"{missed} never", (i, 0), xytext=(0, 4), textcoords="offset points", ha="center", fontsize=7
                )
        ax.set_xticks(range(len(runners)), [r.replace(", ", "\n") for r in runners], fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_yscale("log")
    fig.suptitle("paper-single: dqtcp against Stable-Baselines3 DQN (one torch thread each)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main()

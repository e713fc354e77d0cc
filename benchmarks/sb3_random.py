"""Stable-Baselines3's DQN and PPO on random-single, scored on held-out layouts as dqtcp's runs are.

Each run trains SB3 on ``dqtcp/TargetCoverage-v1`` with paper-single's rules and a new random layout
every episode (rewards scaled by 0.01, one torch thread) for a set number of environment steps, then its
deterministic policy plays one episode on each held-out layout, scored against each layout's exact
optimum: the same judge and layouts (seed 2026) as ``benchmarks.random_layouts``. A step budget, not
a clock, so a run is the same however loaded the machine is; the report gives each run's CPU and wall
seconds beside it.

A sweep first (``--sweep``): every setting of ``SETTINGS`` on tuning seed 0, scored on 200 validation
layouts (seed 7) that the test never uses. Then ``--runners`` with test seeds (11 12 13 by default) on
1000 layouts of seed 2026. Writes ``benchmarks/results/sb3_random.md`` (``sb3_random.json`` keeps the rows;
``--report-only`` rewrites the page from it).

    python -m benchmarks.sb3_random --sweep --scale 0.5 --workers 2
    python -m benchmarks.sb3_random --runners "DQN, zoo, lr 5e-4" "PPO, zoo, 32 envs x 128 steps" --workers 2
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, TEST_SEED, VALIDATION_SEED, interval, iqm_text, run_jobs, update_saved
from benchmarks.training import PPO_ZOO, SB3, sb3_model

REPORT = RESULTS / "sb3_random.md"
ROWS = RESULTS / "sb3_random.json"

DQN_ZOO = SB3["SB3 DQN, RL Zoo settings"]
"""RL Zoo's tuned DQN settings for CartPole-v1, as ``benchmarks.training`` runs them."""

SETTINGS: dict[str, tuple[str, int, dict[str, Any]]] = {
    "DQN, zoo": ("dqn", 500_000, DQN_ZOO),
    "DQN, zoo, lr 5e-4": ("dqn", 500_000, {**DQN_ZOO, "learning_rate": 5e-4}),
    "DQN, zoo, slow epsilon": (
        "dqn",
        500_000,
        {**DQN_ZOO, "exploration_fraction": 0.4, "target_update_interval": 1000, "buffer_size": 300_000},
    ),
    "PPO, zoo": ("ppo", 2_000_000, PPO_ZOO),
    "PPO, zoo, ent 0.01": ("ppo", 2_000_000, {**PPO_ZOO, "ent_coef": 0.01}),
    "PPO, zoo, 32 envs x 128 steps": (
        "ppo",
        3_500_000,
        {**PPO_ZOO, "n_envs": 32, "n_steps": 128, "batch_size": 512, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95},
    ),
}
"""Per setting: the algorithm, its environment steps in a test run (set for about 10 CPU-minutes on an
idle core, what dqtcp's 5-minute recipe spends on 2; DQN's updates cost more per step than PPO's), its
settings.
The sweep varies what matters most on a new layout every episode: the learning rate, how long epsilon
explores (DQN), entropy and the rollout's size (PPO). Networks: the zoo's 256 x 256 for DQN, SB3's
64 x 64 for PPO."""


def train_and_score(job: tuple[str, int, int, int, float]) -> dict[str, Any]:
    """Train one setting on one seed and score its policy on held-out layouts."""
    import gymnasium as gym
    import torch

    import dqtcp
    from dqtcp.judge import heldout

    name, seed, layouts_seed, count, scale = job
    algorithm, steps, settings = SETTINGS[name]
    torch.set_num_threads(1)
    scenario = dqtcp.preset("paper-single").replace(layout="random")

    def scaled() -> gym.Env[Any, Any]:
        return gym.wrappers.TransformReward(
            gym.make("dqtcp/TargetCoverage-v1", scenario=scenario), lambda r: 0.01 * float(r)
        )

    cpu, wall = time.process_time(), time.perf_counter()
    model = sb3_model(algorithm, settings, scaled, seed)
    model.learn(total_timesteps=int(steps * scale))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    episodes = heldout.run(scenario, SB3Policy(model), heldout.heldout_layouts(scenario, count, layouts_seed))
    _, values = heldout.scores(episodes)
    return {
        "runner": name,
        "seed": seed,
        "layouts_seed": layouts_seed,
        "layouts": count,
        "steps": int(model.num_timesteps),
        "cpu": cpu,
        "wall": wall,
        **{key: value for key, value in heldout.summarize(values).items() if key != "layouts"},
    }


class SB3Policy:
    """An SB3 model as a dqtcp policy (one UAV): its deterministic action for each world of a batch."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def act(self, obs: Any, world: Any = None) -> Any:
        actions, _ = self.model.predict(obs[:, 0], deterministic=True)
        return np.asarray(actions, dtype=np.int64).reshape(-1, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help="every setting on tuning seed 0, validation layouts")
    parser.add_argument("--runners", nargs="+", choices=list(SETTINGS), metavar="SETTING", default=[])
    parser.add_argument("--seeds", type=int, nargs="+", default=[11, 12, 13], help="test seeds of --runners")
    parser.add_argument("--layouts", type=int, default=1000, help="held-out test layouts (seed 2026)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scale", type=float, default=1.0, help="share of each setting's steps (for a smoke run)")
    parser.add_argument("--report-only", action="store_true", help="rewrite the page from sb3_random.json")
    args = parser.parse_args()
    if args.scale <= 0 or args.layouts < 1:
        parser.error(f"--scale must be > 0 and --layouts >= 1, got {args.scale} and {args.layouts}")
    rows: list[dict[str, Any]] = json.loads(ROWS.read_text()) if ROWS.exists() else []
    if not args.report_only:
        jobs = [(name, 0, VALIDATION_SEED, 200, args.scale) for name in SETTINGS] if args.sweep else []
        jobs += [(name, seed, TEST_SEED, args.layouts, args.scale) for name in args.runners for seed in args.seeds]
        done = run_jobs(
            train_and_score, jobs, args.workers, lambda r: f"{r['runner']} seed {r['seed']}: {r['mean']:.3f}"
        )
        keys = {(r["runner"], r["seed"], r["layouts_seed"]) for r in done}
        rows = update_saved(
            ROWS, lambda saved: [r for r in saved if (r["runner"], r["seed"], r["layouts_seed"]) not in keys] + done, []
        )
    report(rows)


def report(rows: list[dict[str, Any]]) -> None:
    """The page: the sweep on validation layouts, then the test seeds' rows."""
    sweep = sorted((r for r in rows if r["layouts_seed"] == VALIDATION_SEED), key=lambda r: -r["mean"])
    lines = [
        "# Stable-Baselines3 on random-single: held-out layouts",
        "",
        "SB3's DQN and PPO trained on paper-single's rules with a new random layout every episode (rewards "
        "scaled by 0.01, one torch thread, two runs at a time on this 2-core machine), each for a set number "
        "of environment steps, then played deterministically, one episode per held-out layout, scored against "
        "each layout's exact optimum (optimality). The sweep ran each setting for the steps in its row (about 5 "
        "CPU-minutes); the test runs' CPU-seconds are in their rows, beside the 9.8 CPU-minutes dqtcp's 5-minute "
        "recipe spends on 2 cores (`examples/random-single-5min.toml`: 0.987 ± 0.003 over 5 seeds, "
        "`benchmarks/results/random_layouts.md`). "
        "Written by `python -m benchmarks.sb3_random`.",
        "",
        "## Sweep: tuning seed 0, 200 validation layouts (seed 7)",
        "",
        "| setting | steps | CPU-s | mean | median | layouts >= 0.99 |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['runner']} | {r['steps']:,} | {r['cpu']:.0f} | {r['mean']:.3f} | {r['median']:.3f} | "
        f"{100 * r['at_least_0.99']:.0f}% |"
        for r in sweep
    ]
    lines += [
        "",
        f"## Test: seeds no setting was tuned on, held-out layouts of seed {TEST_SEED}",
        "",
        "Mean over seeds ± the half-width of the 95% Student-t interval; the IQM over seeds with its 95% "
        "bootstrap interval.",
        "",
        "| setting | seeds | layouts | steps | CPU-s per run | mean | mean: IQM over seeds | median | layouts >= 0.99 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    tested: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r["layouts_seed"] == TEST_SEED:
            tested.setdefault(r["runner"], []).append(r)
    for name, runs in tested.items():
        means = [r["mean"] for r in runs]
        lines.append(
            f"| {name} | {', '.join(str(r['seed']) for r in sorted(runs, key=lambda r: r['seed']))} | "
            f"{runs[0]['layouts']} | {runs[0]['steps']:,} | {np.mean([r['cpu'] for r in runs]):.0f} | "
            f"{interval(means)} | {iqm_text([means]) if len(runs) > 2 else '-'} | "
            f"{interval([r['median'] for r in runs])} | {interval([100 * r['at_least_0.99'] for r in runs], 0)}% |"
        )
    REPORT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Energy: learned policies on energy-single and energy-kcov against the no-energy learner and the greedy baseline.

For each preset, trains the energy-aware learner (``examples/energy-*.toml``) and the same learner on
the preset without batteries or energy cost (the "no-energy learner"). Then plays one episode of each
policy: the energy learner and the greedy baseline on the preset, and the no-energy learner both
without batteries (what it reaches there) and with them. Reports the k-coverage achievement at the
end of the episode, the mean k-coverage over it, the energy spent and the UAVs lost. Writes
``benchmarks/results/energy.md`` and ``energy.png``.

    python -m benchmarks.energy              # about 20 minutes, two runs at a time
    python -m benchmarks.energy --seeds 0 1  # about 40; trained runs are reused
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, run_jobs, write_report

EXAMPLES = Path(__file__).parent.parent / "examples"
PRESETS = ("energy-single", "energy-kcov")


def no_energy(scenario: Any) -> Any:
    return scenario.replace(battery=0.0, energy_cost=0.0, penalty_lost=0.0)


def train_one(job: tuple[str, bool, int, str]) -> dict[str, Any]:
    name, energy, seed, out = job
    import dataclasses

    import torch

    from dqtcp import config
    from dqtcp.learn.train import train

    torch.set_num_threads(1)
    cfg = config.load(EXAMPLES / f"{name}.toml", overrides=[f"train.seed={seed}"])
    if not energy:
        cfg = dataclasses.replace(cfg, scenario=no_energy(cfg.scenario))
    folder = Path(out) / f"{name}-{'energy' if energy else 'plain'}-seed{seed}"
    if (folder / "summary.json").exists():  # trained by an earlier call: only measure again
        import json

        minutes = json.loads((folder / "summary.json").read_text())["wall_time"] / 60
    else:
        minutes = train(cfg, out=folder, progress=False).wall_time / 60
    return {"name": name, "energy": energy, "seed": seed, "folder": str(folder), "minutes": minutes}


class BatteryBlind:
    """A policy trained without batteries, played with them: it is shown its observation without the
    three energy values (battery level, offset to a charger), which it never learned to read."""

    def __init__(self, policy: Any, scenario: Any) -> None:
        from dqtcp.world.observation import target_slice

        start, m = target_slice(scenario)
        self.policy, self.cut = policy, start + 4 * m

    def act(self, obs: Any) -> Any:
        import numpy as np

        return self.policy.act(np.concatenate([obs[..., : self.cut], obs[..., self.cut + 3 :]], axis=-1))


def measure(scenario: Any, policy: Any) -> dict[str, float]:
    from dqtcp.judge.evaluate import run_episodes

    s = run_episodes(scenario, policy, 1).summary()
    return {k: s[k] for k in ("k_coverage", "mean_k_coverage", "energy", "uavs_lost", "return")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/energy"))
    args = parser.parse_args()
    from dqtcp.judge.policies import PlacementPolicy
    from dqtcp.learn.train import load_learner
    from dqtcp.world.scenario import preset

    jobs = [(name, energy, seed, str(args.out)) for name in PRESETS for seed in args.seeds for energy in (True, False)]
    runs = run_jobs(
        train_one, jobs, args.workers, lambda r: f"{Path(r['folder']).name} in {float(r['minutes']):.1f} min"
    )
    rows: list[dict[str, Any]] = []
    for name in PRESETS:
        sc = preset(name)
        for r in sorted((r for r in runs if r["name"] == name), key=lambda r: (r["seed"], not r["energy"])):
            _, learner = load_learner(Path(r["folder"]))
            policy = learner.policy()
            if r["energy"]:
                rows.append({"preset": name, "policy": "energy learner", "seed": r["seed"], **measure(sc, policy)})
            else:
                rows.append(
                    {
                        "preset": name,
                        "policy": "no-energy learner, no batteries",
                        "seed": r["seed"],
                        **measure(no_energy(sc), policy),
                    }
                )
                rows.append(
                    {
                        "preset": name,
                        "policy": "no-energy learner, with batteries",
                        "seed": r["seed"],
                        **measure(sc, BatteryBlind(policy, sc)),
                    }
                )
        rows.append({"preset": name, "policy": "greedy baseline", "seed": "", **measure(sc, PlacementPolicy(sc))})
        rows.append(
            {
                "preset": name,
                "policy": "greedy baseline, no batteries",
                "seed": "",
                **measure(no_energy(sc), PlacementPolicy(no_energy(sc))),
            }
        )
    lines = [
        "| preset | policy | seed | k-coverage (end) | mean k-coverage | energy | UAVs lost | return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['preset']} | {row['policy']} | {row['seed']} | {row['k_coverage']:.2f} | {row['mean_k_coverage']:.3f} "
            f"| {row['energy']:.0f} | {row['uavs_lost']:.0f} | {row['return']:.0f} |"
        )
    kept = []
    for name in PRESETS:
        for seed in args.seeds:
            mine = next(
                r for r in rows if r["preset"] == name and r["policy"] == "energy learner" and r["seed"] == seed
            )
            ref = next(
                r
                for r in rows
                if r["preset"] == name and r["policy"] == "no-energy learner, no batteries" and r["seed"] == seed
            )
            share = mine["k_coverage"] / ref["k_coverage"] if ref["k_coverage"] > 0 else float("nan")
            mean_share = (
                mine["mean_k_coverage"] / ref["mean_k_coverage"] if ref["mean_k_coverage"] > 0 else float("nan")
            )
            kept.append(
                f"{name} seed {seed}: {share:.0%} of the no-energy learner's end-of-episode k-coverage "
                f"({mean_share:.0%} of its mean k-coverage), {mine['uavs_lost']:.0f} UAVs lost"
            )
    header = (
        "# Energy: batteries, recharging and no-fly zones\n\n"
        "One greedy episode per policy (the layouts are fixed). 'No batteries' is the same preset with "
        "battery = 0, energy_cost = 0 and penalty_lost = 0; energy is counted there too, with the same "
        "per-action costs. Written by `python -m benchmarks.energy`.\n\n" + "\n".join(f"- {k}" for k in kept)
    )
    write_report(
        RESULTS / "energy.md",
        header,
        "\n".join(lines),
        ("run", "minutes"),
        [(Path(r["folder"]).name, f"{float(r['minutes']):.1f}") for r in runs],
    )
    _figure(rows)


def _figure(rows: list[dict[str, Any]]) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, key, title in zip(
        axes, ("mean_k_coverage", "energy", "uavs_lost"), ("mean k-coverage", "energy per episode", "UAVs lost")
    ):
        labels = [
            f"{r['preset'].replace('energy-', '')}: {r['policy']}" + (f" s{r['seed']}" if r["seed"] != "" else "")
            for r in rows
        ]
        ax.barh(
            range(len(rows)),
            [r[key] for r in rows],
            color=["tab:green" if r["policy"] == "energy learner" else "tab:grey" for r in rows],
        )
        ax.set_yticks(range(len(rows)), labels if ax is axes[0] else [""] * len(rows), fontsize=7)
        ax.set_title(title)
        ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(RESULTS / "energy.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()

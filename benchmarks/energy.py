"""Energy: learned policies on energy-single and energy-kcov against their limit, the no-energy learner and the greedy baseline.

For each preset and seed, trains the energy-aware learner (``examples/energy-*.toml``) and the same
learner on the preset without batteries or energy cost (the "no-energy learner"). Then plays one
episode of each policy: the energy learner and the greedy baseline on the preset, and the no-energy
learner both without batteries (what it reaches there) and with them. Reports the k-coverage
achievement at the end of the episode, the mean k-coverage over it, the energy spent, the UAVs lost
and the return over the preset's limit: the exact optimum for one UAV (the battery DP), the path
bound for a team (:mod:`dqtcp.judge.path_bound`, batteries counted; about two minutes on energy-kcov). ``--assign RUN...`` adds assign
runs played zero-shot on the team preset, their plans flown by the pilot, which recharges. Each is a
mean over seeds with its 95% interval. Writes
``benchmarks/results/energy.md`` and ``energy.png``.

Every run's measurements are kept in ``benchmarks/results/energy.json``, and the report is built from
all of them: a call measures the runs it names and keeps the others from earlier calls, so seeds can
be added without their run folders or retraining the rest. Delete the file to start afresh.

    python -m benchmarks.energy --seeds 0 1 2 3 4  # about 100 minutes, two runs at a time
    python -m benchmarks.energy --seeds 0          # about 20; trained runs are reused
    python -m benchmarks.energy --preset-seeds energy-single= energy-kcov= --reference-seeds energy-kcov=1,2
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, interval, iqm_text, run_jobs, update_saved, write_report

EXAMPLES = Path(__file__).parent.parent / "examples"
PRESETS = ("energy-single", "energy-kcov")
SAVED = RESULTS / "energy.json"
PLAYED = {True: ("energy learner",), False: ("no-energy learner, no batteries", "no-energy learner, with batteries")}
"""The policies each kind of run is played as: the energy learner's run, and the no-energy learner's."""


def no_energy(scenario: Any) -> Any:
    return scenario.replace(battery=0.0, energy_cost=0.0, penalty_lost=0.0)


def train_one(job: tuple[str, bool, int, str]) -> dict[str, Any]:
    name, energy, seed, out = job

    import torch

    from dqtcp import config
    from dqtcp.experiments.training import train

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

    def act(self, obs: Any, world: Any = None) -> Any:
        import numpy as np

        return self.policy.act(np.concatenate([obs[..., : self.cut], obs[..., self.cut + 3 :]], axis=-1), world)


def measure(scenario: Any, policy: Any) -> dict[str, float]:
    from dqtcp.judge.evaluate import run_episodes

    s = run_episodes(scenario, policy, 1).summary()
    return {k: s[k] for k in KEYS}


KEYS = ("k_coverage", "mean_k_coverage", "energy", "uavs_lost", "return")
HEADS = ("k-coverage (end)", "mean k-coverage", "energy", "UAVs lost", "return")
DIGITS = (2, 3, 0, 1, 0)


@dataclasses.dataclass(frozen=True)
class Ruler:
    """A scenario's limit: the exact optimum's episode (one UAV, the battery DP) or, for a team, only
    a bound on the return (the path bound, batteries counted)."""

    scenario: Any
    best: dict[str, float] | None
    """The exact optimum's own episode, where there is one."""
    value: float
    said: str

    @property
    def exact(self) -> bool:
        return self.best is not None

    def score(self, episode_return: float) -> float:
        from dqtcp.world.engine import optimality_score

        return float(optimality_score(episode_return, self.value, self.scenario))


def limit(sc: Any) -> Ruler:
    from dqtcp.judge import oracle
    from dqtcp.judge.oracle_policy import OraclePolicy

    if sc.n_uavs == 1:
        best = measure(sc, OraclePolicy(sc))
        dp = "a DP over cell, charge and step" if sc.battery > 0 else "a DP over cell and step"
        return Ruler(sc, best, best["return"], f"the exact optimum ({dp}) is {best['return']:.0f}")
    from dqtcp.judge.episode_bound import episode_bound
    from dqtcp.judge.path_bound import path_bound

    static = oracle.best_placement(sc).step_reward * sc.max_steps
    reach = episode_bound(sc).value
    paths = path_bound(sc, progress=True)
    bound = min(reach, paths.value)
    counted = f"with the batteries counted ({paths.rounds} rounds)" if sc.energy else f"({paths.rounds} rounds)"
    return Ruler(
        sc,
        None,
        bound,
        f"no exact optimum for a team here; the return is at most {bound:.0f}, the path bound {counted}; the "
        f"reach bound says {reach:.0f}, the best placement every step {static:.0f}",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument(
        "--preset-seeds",
        nargs="*",
        default=[],
        metavar="PRESET=SEEDS",
        help="the energy learner's seeds for one preset, e.g. energy-kcov=0,1,2 or energy-kcov= for none "
        "(default: --seeds)",
    )
    parser.add_argument(
        "--reference-seeds",
        nargs="*",
        default=[],
        metavar="PRESET=SEEDS",
        help="the no-energy learner's seeds for a preset, e.g. energy-kcov=0,1 or energy-kcov= for none "
        "(default: the preset's seeds)",
    )
    parser.add_argument(
        "--assign",
        type=Path,
        nargs="*",
        default=None,
        metavar="RUN",
        help="assign runs (seeds as NAME-SEED; the swarm recipe's are trained without batteries) played "
        "zero-shot on the team presets, their plans flown by the pilot, which recharges (default: the "
        "rows an earlier call measured)",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/energy"))
    args = parser.parse_args()
    from dqtcp.learn.train import load_learner
    from dqtcp.policies.baselines import PlacementPolicy
    from dqtcp.world.scenario import preset

    def per_preset(option: str, items: list[str], default: dict[str, list[int]]) -> dict[str, list[int]]:
        chosen = dict(default)
        for item in items:
            name, _, seeds = item.partition("=")
            if name not in PRESETS:
                parser.error(f"{option}: {name!r} is not one of {PRESETS}")
            chosen[name] = [int(v) for v in seeds.split(",") if v]
        return chosen

    seeds = per_preset("--preset-seeds", args.preset_seeds, {name: list(args.seeds) for name in PRESETS})
    reference = per_preset("--reference-seeds", args.reference_seeds, seeds)
    jobs = [
        (name, energy, seed, str(args.out))
        for name in PRESETS
        for energy in (True, False)
        for seed in (seeds if energy else reference)[name]
    ]
    runs = run_jobs(
        train_one, jobs, args.workers, lambda r: f"{Path(r['folder']).name} in {float(r['minutes']):.1f} min"
    )
    rows: list[dict[str, Any]] = []  # one per policy and seed
    for name in PRESETS:
        sc = preset(name)
        for r in sorted((r for r in runs if r["name"] == name), key=lambda r: (r["seed"], not r["energy"])):
            _, learner = load_learner(Path(r["folder"]))
            policy = learner.policy()
            played = (
                [measure(sc, policy)]
                if r["energy"]
                else [measure(no_energy(sc), policy), measure(sc, BatteryBlind(policy, sc))]
            )
            rows += [
                {"preset": name, "policy": p, "seed": r["seed"], **m} for p, m in zip(PLAYED[bool(r["energy"])], played)
            ]
    runs, rows = _with_saved(runs, rows, None if args.assign is None else _assigned(args.assign))
    for name in PRESETS:
        sc = preset(name)
        rows.append({"preset": name, "policy": "greedy baseline", "seed": "", **measure(sc, PlacementPolicy(sc))})
        plain = no_energy(sc)
        rows.append(
            {
                "preset": name,
                "policy": "greedy baseline, no batteries",
                "seed": "",
                **measure(plain, PlacementPolicy(plain)),
            }
        )
    lines = [
        "| preset | policy | seeds | " + " | ".join(HEADS) + " | optimality score | score IQM |",
        "|---|---|---|" + "---|" * (len(HEADS) + 2),
    ]
    bullets, summary = [], []
    for name in PRESETS:
        rulers = {False: limit(preset(name)), True: limit(no_energy(preset(name)))}
        same = rulers[False].value == rulers[True].value
        bullets.append(f"{name}: {rulers[False].said}" + ("" if same else f"; without batteries, {rulers[True].said}"))
        policies = dict.fromkeys(r["policy"] for r in rows if r["preset"] == name)
        groups = [(p, [r for r in rows if r["preset"] == name and r["policy"] == p]) for p in policies]
        if rulers[False].best is not None:
            groups.append(("exact optimum", [{"seed": "", **rulers[False].best}]))
        for policy, group in groups:
            ruler = rulers["no batteries" in policy]
            cells = [interval([float(r[k]) for r in group], d) for k, d in zip(KEYS, DIGITS)]
            values = [ruler.score(r["return"]) for r in group]
            count = len(group) if group[0]["seed"] != "" else "-"
            lines.append(
                f"| {name} | {policy} | {count} | "
                + " | ".join(cells)
                + f" | {interval(values, 3)}{'' if ruler.exact else ' (bound)'}"
                + f" | {iqm_text([values]) if len(values) > 2 else '-'} |"
            )
            summary.append({"preset": name, "policy": policy, "rows": group, "ruler": ruler})
        mine = [r for r in rows if r["preset"] == name and r["policy"] == "energy learner"]
        ref = {r["seed"]: r for r in rows if r["preset"] == name and r["policy"] == "no-energy learner, no batteries"}
        shares = [
            r["mean_k_coverage"] / ref[r["seed"]]["mean_k_coverage"]
            for r in mine
            if r["seed"] in ref and ref[r["seed"]]["mean_k_coverage"] > 0
        ]
        kept = (
            f"keeps {interval(shares, 2)} of the no-energy learner's mean k-coverage ({len(shares)} seed{'s' * (len(shares) > 1)}), "
            if shares
            else ""
        )
        ruler = rulers[False]
        against = "the optimum" if ruler.exact else "the bound (a lower bound on its score against the optimum)"
        bullets.append(
            f"{name}: the energy learner ({len(mine)} seed{'s' * (len(mine) > 1)}) {kept}scores "
            f"{interval([ruler.score(r['return']) for r in mine], 3)} against {against}, ends with "
            f"{interval([r['k_coverage'] for r in mine], 2)} of the targets k-covered and loses "
            f"{interval([r['uavs_lost'] for r in mine], 1)} UAVs"
        )
    header = (
        "# Energy: batteries, recharging and no-fly zones\n\n"
        "One greedy episode per policy and seed (the layouts are fixed); each cell is the mean over seeds "
        "± the half-width of its 95% Student-t interval, and the last the interquartile mean of the scores "
        "with its 95% bootstrap interval (rliable's IQM; three seeds or more). 'No batteries' is the same preset with battery = 0, "
        "energy_cost = 0 and penalty_lost = 0; energy is counted there too, with the same per-action "
        f"costs. Seeds of the energy learner and of the no-energy learner: {_seeds(runs)}. Last written by "
        f"`python -m benchmarks.energy --seeds {' '.join(map(str, args.seeds))}"
        + "".join(
            f" {o} {' '.join(v)}"
            for o, v in (
                ("--preset-seeds", args.preset_seeds),
                ("--reference-seeds", args.reference_seeds),
                ("--assign", [str(run) for run in args.assign or ()]),
            )
            if v
        )
        + "`, with the runs of earlier calls read back from `energy.json`.\n\n"
        + "\n".join(f"- {b}" for b in bullets)
    )
    write_report(
        RESULTS / "energy.md",
        header,
        "\n".join(lines),
        ("run", "minutes", *HEADS),
        [
            (Path(r["folder"]).name, f"{float(r['minutes']):.1f}", *_per_run(rows, r))
            for r in sorted(runs, key=lambda r: (r["name"], not r["energy"], r["seed"]))
        ],
    )
    _figure(summary)


def _assigned(runs: list[Path]) -> list[dict[str, Any]]:
    """One episode of each assign run on each team preset, its weights unchanged."""
    from benchmarks.team_sizes import recipe_of, seed_of, zero_shot
    from dqtcp.world.scenario import preset

    rows = []
    for name in PRESETS:
        sc = preset(name)
        if sc.n_uavs > 1:
            for run in runs:
                policy = f"assign learner ({recipe_of(run)}), zero-shot"
                rows.append(
                    {
                        "preset": name,
                        "policy": policy,
                        "seed": seed_of(run),
                        **measure(sc, zero_shot(run, sc)),
                    }
                )
    return rows


def _with_saved(
    runs: list[dict[str, Any]], rows: list[dict[str, Any]], assigned: list[dict[str, Any]] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """This call's runs and rows, and those of earlier calls for every run this call did not measure;
    the assign runs' rows (an earlier call's where ``assigned`` is None); all of them saved back to
    :data:`SAVED`."""

    def key(run: dict[str, Any]) -> tuple[str, bool, int]:
        return run["name"], bool(run["energy"]), int(run["seed"])

    fresh = {key(r) for r in runs}

    def merged(saved: dict[str, Any]) -> dict[str, Any]:
        kept = [r for r in saved["runs"] if key(r) not in fresh]
        of_kept = {(r["name"], p, r["seed"]) for r in kept for p in PLAYED[bool(r["energy"])]}
        every = sorted([*kept, *runs], key=lambda r: (PRESETS.index(r["name"]), not r["energy"], r["seed"]))
        old = [r for r in saved["rows"] if (r["preset"], r["policy"], r["seed"]) in of_kept]
        return {
            **saved,
            "runs": every,
            "rows": [*old, *rows],
            "assigned": saved.get("assigned", []) if assigned is None else assigned,
        }

    saved = update_saved(SAVED, merged, {"runs": [], "rows": []})
    runs, rows, assigned = saved["runs"], saved["rows"], saved["assigned"]
    return runs, [*rows, *assigned]


def _seeds(runs: list[dict[str, Any]]) -> str:
    def of(name: str, energy: bool) -> list[int]:
        return sorted(int(r["seed"]) for r in runs if r["name"] == name and bool(r["energy"]) == energy)

    return "; ".join(f"{n} {of(n, True)} and {of(n, False)}" for n in PRESETS)


def _per_run(rows: list[dict[str, Any]], run: dict[str, Any]) -> list[str]:
    """The run's own episode: the energy learner on the preset, the no-energy learner without batteries."""
    policy = PLAYED[bool(run["energy"])][0]
    row = next(r for r in rows if (r["preset"], r["policy"], r["seed"]) == (run["name"], policy, run["seed"]))
    return [f"{float(row[k]):.{d}f}" for k, d in zip(KEYS, DIGITS)]


def _figure(summary: list[dict[str, Any]]) -> None:
    import matplotlib.pyplot as plt

    from dqtcp.world.metrics import mean_interval

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    labels = [f"{s['preset'].replace('energy-', '')}: {s['policy']}" for s in summary]
    for ax, key, title in zip(
        axes, ("mean_k_coverage", "return", "uavs_lost"), ("mean k-coverage", "optimality score", "UAVs lost")
    ):
        stats = [
            mean_interval([s["ruler"].score(r[key]) if key == "return" else float(r[key]) for r in s["rows"]])
            for s in summary
        ]
        means = [m for m, _ in stats]
        halves = [0.0 if h != h else h for _, h in stats]  # NaN: one value, no interval
        colours = [
            "tab:green"
            if s["policy"] == "energy learner"
            else "tab:blue"
            if s["policy"].startswith("assign learner")
            else "tab:red"
            if s["policy"] == "exact optimum"
            else "tab:grey"
            for s in summary
        ]
        ax.barh(range(len(summary)), means, xerr=halves, color=colours, capsize=3)
        ax.set_yticks(range(len(summary)), labels if ax is axes[0] else [""] * len(summary), fontsize=7)
        ax.set_title(title + (" (95% intervals over seeds)" if ax is axes[0] else ""), fontsize=9)
        if key == "return":
            ax.axvline(1.0, color="tab:red", ls="--", lw=1, label="the optimum (single), the bound (kcov)")
            ax.legend(fontsize=7, loc="lower right")
        ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(RESULTS / "energy.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()

"""Random layouts: one policy for any mission, judged on 1000 held-out layouts it never saw.

Trains on paper-single's settings with a fresh random layout every episode, stopping at a wall-clock
budget (14 minutes by default), for each observation and network: the flat vector read by a plain MLP,
with its targets as a set (Deep Sets), or as a relational set with offset embeddings and mirrored
replay, and the grid read by a CNN. Each
policy, and the random and scan-in-place baselines, then plays one episode on each of 1000 held-out
layouts, scored against that layout's oracle (paper-kcov's team has its own benchmark,
``benchmarks.random_kcov``). Writes ``benchmarks/results/random_layouts.md``,
``random_layouts.png`` (histograms) and ``random_layouts_curve.png`` (held-out score during training).

    python -m benchmarks.random_layouts                     # about 50 minutes, two runs at a time
    python -m benchmarks.random_layouts --minutes 3 --only relational
    python -m benchmarks.random_layouts --only relational --seeds 0 1 2 3 4
    python -m benchmarks.random_layouts --only relational-5min --seeds 0 1 2 3 4 --workers 1

Runs already in ``random_layouts.json`` for other networks or seeds are kept, so the table grows; a
network's row is its mean over seeds with a 95% interval.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, Stopwatch, interval, iqm_text, run_jobs, write_report

EXAMPLES = Path(__file__).parent.parent / "examples"
RUNS = {
    "relational": EXAMPLES / "random-single.toml",
    "relational-5min": EXAMPLES / "random-single-5min.toml",
    "set": EXAMPLES / "random-single-set.toml",
    "mlp": EXAMPLES / "random-single-mlp.toml",
    "grid": EXAMPLES / "random-single-grid.toml",
}
WHAT = {
    "relational": "paper-single, vector, relational set network, offset embeddings, mirrored replay",
    "relational-5min": "the same in 5 minutes on both cores (64 worlds, epsilon over 6000 episodes, symmetric play)",
    "set": "paper-single, vector, set network",
    "mlp": "paper-single, vector, MLP",
    "grid": "paper-single, grid, CNN",
}
LAYOUTS, LAYOUT_SEED = 1000, 2026


def train_for(job: tuple[str, float, int, str, int]) -> dict[str, Any]:
    """Train one config until its episodes or the wall-clock budget run out (an episode budget, when
    given, replaces both); score it on held-out layouts."""
    name, minutes, episodes, out, seed = job
    import torch

    from dqtcp import config
    from dqtcp.experiments.training import train
    from dqtcp.judge import heldout
    from dqtcp.policies.baselines import RandomPolicy, ScanInPlacePolicy

    torch.set_num_threads(1)
    budget = [f"train.episodes={episodes}", "train.minutes=0"] if episodes else []
    cfg = config.load(RUNS[name], overrides=[f"train.seed={seed}", *budget])
    clock = Stopwatch()
    stop = None if episodes else lambda r: clock.wall > 60 * minutes
    result = train(cfg, out=Path(out) / f"{name}-{seed}", progress=False, stop=stop)
    layouts = heldout.heldout_layouts(cfg.scenario, LAYOUTS, LAYOUT_SEED)
    row: dict[str, Any] = {
        "name": name,
        "seed": seed,
        "episodes": result.episodes,
        "minutes": result.wall_time / 60,
        "cpu_minutes": clock.cpu / 60,
    }
    for label, policy in (
        ("learned", result.learner.policy()),
        ("random", RandomPolicy(0)),
        ("scan in place", ScanInPlacePolicy()),
    ):
        score, values = heldout.scores(heldout.run(cfg.scenario, policy, layouts, seed=LAYOUT_SEED))
        row[label] = {"score": score, "values": values.tolist(), **heldout.summarize(values)}
    row["curve"] = [
        (e["episode"], e["wall_time"], e.get("optimality", e.get("k_coverage_ratio"))) for e in result.evaluations
    ]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--minutes", type=float, default=14.0, help="training budget per run (checked at each evaluation)"
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=0,
        help="train exactly this many episodes instead (the same run on any machine, however loaded)",
    )
    parser.add_argument("--only", nargs="+", choices=list(RUNS), default=list(RUNS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/random-layouts"))
    parser.add_argument("--plot-only", action="store_true", help="draw the figures again from random_layouts.json")
    parser.add_argument(
        "--report-only", action="store_true", help="write the table and figures again from random_layouts.json"
    )
    args = parser.parse_args()
    if args.plot_only or args.report_only:
        saved_rows = json.loads((RESULTS / "random_layouts.json").read_text())
        if args.report_only:
            report(saved_rows, args.minutes)
        _figures(saved_rows)
        return

    jobs = [(name, args.minutes, args.episodes, str(args.out), seed) for name in args.only for seed in args.seeds]
    rows: list[dict[str, Any]] = run_jobs(
        train_for,
        jobs,
        args.workers,
        lambda r: f"{r['name']} seed {r['seed']}: {r['learned']['mean']:.3f} mean on held-out layouts",  # type: ignore[index]
    )
    # Runs not redone this time keep their last results (from random_layouts.json; seed 0 where none is named).
    saved = RESULTS / "random_layouts.json"
    fresh = {(r["name"], r["seed"]) for r in rows}
    kept = (
        [r for r in json.loads(saved.read_text()) if (r["name"], r.get("seed", 0)) not in fresh]
        if saved.exists()
        else []
    )
    rows = sorted([*kept, *rows], key=lambda r: (list(RUNS).index(r["name"]), r.get("seed", 0)))
    saved.write_text(json.dumps(rows))
    report(rows, args.minutes)
    _figures(rows)


def report(rows: list[dict[str, Any]], minutes_cap: float) -> None:
    """Write ``random_layouts.md`` from the runs (``random_layouts.json`` holds them)."""
    lines = [
        "| run | name | seeds | training (mean per seed) | policy | score | mean | mean: IQM over seeds | median "
        "| 5th pct. | layouts >= 0.99 |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(str(r["name"]) for r in rows):
        mine = [r for r in rows if r["name"] == name]
        episodes = sum(r["episodes"] for r in mine) / len(mine)
        minutes = sum(r["minutes"] for r in mine) / len(mine)
        for label in ("learned", "scan in place", "random"):
            stats: list[Any] = [r[label] for r in mine]
            cells = [interval([x[key] for x in stats]) for key in ("mean", "median", "p5")]
            cells.insert(1, iqm_text([[x["mean"] for x in stats]]) if len(stats) > 2 else "-")
            share = interval([100 * x["at_least_0.99"] for x in stats], 0)
            lines.append(
                f"| {WHAT[name]} | {name} | {len(mine)} | {episodes:,.0f} episodes, {minutes:.1f} min | {label} "
                f"| {stats[0]['score']} | {' | '.join(cells)} | {share}% |"
            )
    header = (
        "# Random layouts: scored on held-out layouts\n\n"
        f"Each run trains with a new random layout every episode for at most {minutes_cap:g} minutes on this 2-core machine "
        "(one torch thread, two runs at a time; the 5-minute recipe for its own 5 minutes on both cores, one run "
        "at a time), or for a set number of episodes where the training column "
        f"says so (`--episodes`: the same run however loaded the machine is), then plays one greedy episode on each of {LAYOUTS} "
        f"held-out layouts (seed {LAYOUT_SEED}), layouts that training never draws. Score: the optimality score "
        "against each layout's exact optimum. A row with several seeds gives the mean over seeds of each "
        "statistic, ± the half-width of its 95% Student-t interval, and the interquartile mean of the seeds' means "
        "with its 95% bootstrap interval (rliable's IQM; three seeds or more). Configs in `examples/`. Written by "
        "`python -m benchmarks.random_layouts`."
    )
    write_report(
        RESULTS / "random_layouts.md",
        header,
        "\n".join(lines),
        ("run", "seed", "evaluation episode", "wall time s", "held-out score"),
        [(r["name"], r.get("seed", 0), int(e), f"{w:.0f}", f"{v:.3f}") for r in rows for e, w, v in r["curve"]],
    )


def _figures(rows: list[dict[str, Any]]) -> None:
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(dict.fromkeys(r["name"] for r in rows if r["learned"].get("values") is not None))
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 3.4), squeeze=False)
    for ax, name in zip(axes[0], names):
        mine = [r for r in rows if r["name"] == name and r["learned"].get("values") is not None]
        values = np.concatenate([r["learned"]["values"] for r in mine])  # every seed's layouts
        ax.hist(np.clip(values, -0.2, 1.0), bins=np.linspace(-0.2, 1.0, 49).tolist(), color="tab:blue")
        ax.axvline(values.mean(), color="black", linestyle="--", label=f"mean {values.mean():.3f}")
        runs = f"{len(mine)} seeds x " if len(mine) > 1 else ""
        ax.set(
            title=f"{name}: {runs}{LAYOUTS} held-out layouts",
            xlabel=mine[0]["learned"]["score"].replace("_", " "),
            ylabel="layouts",
        )
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(RESULTS / "random_layouts.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8.5, 3.8))
    recipes = list(dict.fromkeys(r["name"] for r in rows))
    colours = plt.get_cmap("tab10" if len(recipes) <= 10 else "tab20")
    styles = ["-", "--", ":", "-."]
    for r in rows:
        curve = np.asarray([(w, v) for _, w, v in r["curve"]], dtype=float)
        if len(curve) == 0:
            continue
        seeds = sorted({x.get("seed", 0) for x in rows if x["name"] == r["name"]})
        seed = r.get("seed", 0)
        ax.plot(
            curve[:, 0] / 60,
            curve[:, 1],
            styles[seeds.index(seed) % len(styles)],
            marker=".",
            color=colours(recipes.index(r["name"])),
            label=f"{r['name']}, seed {seed}",
        )
    ax.axhline(0.95, color="grey", linestyle=":", label="0.95 of the optimum")
    ax.set(
        xlabel="training wall time (min)",
        ylabel="held-out score",
        ylim=(0, 1.02),
        title="held-out score during training",
    )
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(RESULTS / "random_layouts_curve.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()

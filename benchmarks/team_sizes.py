"""Zero-shot team sizes: a team-network policy trained on one (n, k, m, grid), played on others.

The team network (``agent.network = "team"``) has no weight tied to n, m or the grid, so the weights
a run learned on paper-kcov can drive 2 UAVs or 12, over 3 targets or 15, on 16 x 16 or 32 x 32. Each
combination is played on held-out layouts against the greedy placement baseline (k-coverage
objective), scan-in-place and random play, scored as end-of-episode k-coverage over the oracle's
maximum. Writes ``benchmarks/results/team_sizes.md``.

    python -m benchmarks.team_sizes runs/random-kcov/random-kcov-0
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from benchmarks.common import RESULTS

REPORT = RESULTS / "team_sizes.md"
COMBINATIONS = [  # n, k, m, width = height, max_steps
    (4, 2, 5, 20, 30),
    (2, 1, 3, 16, 30),
    (3, 2, 4, 20, 30),
    (6, 2, 8, 24, 40),
    (8, 3, 10, 24, 40),
    (12, 3, 15, 32, 50),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run folder trained with agent.network = 'team'")
    parser.add_argument("--layouts", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    import torch

    from dqtcp import config
    from dqtcp.judge import heldout
    from dqtcp.judge.policies import PlacementPolicy, RandomPolicy, ScanInPlacePolicy
    from dqtcp.learn.learners import make_learner
    from dqtcp.rundir import checkpoints

    torch.set_num_threads(1)
    trained = config.load(args.run / "config.toml")
    if trained.agent.network != "team" or trained.train.learner != "shared":
        raise SystemExit("the run must use agent.network = 'team' and train.learner = 'shared'")
    weights = checkpoints.load(args.run / checkpoints.NAME)["state"]["agents"][0]["online"]
    rows = []
    for n, k, m, size, steps in COMBINATIONS:
        sc = trained.scenario.replace(
            n_uavs=n, k=k, n_targets=m, width=size, height=size, max_steps=steps, base=(size // 2, size // 2)
        )
        learner = make_learner(dataclasses.replace(trained, scenario=sc), seed=0)
        learner.agent.online.load_state_dict(weights)  # type: ignore[attr-defined]
        layouts = heldout.heldout_layouts(sc, args.layouts, args.seed)
        policies = {
            "learned (zero-shot)": learner.policy(),
            "greedy placement": PlacementPolicy(sc, "k_coverage"),
            "scan in place": ScanInPlacePolicy(),
            "random": RandomPolicy(0),
        }
        for name, policy in policies.items():
            episodes = heldout.run(sc, policy, layouts, seed=args.seed)
            ratio = episodes.k_coverage_ratio
            assert ratio is not None
            rows.append(
                (
                    f"n={n} k={k} m={m} {size}x{size} T={steps}",
                    name,
                    f"{ratio.mean():.3f}",
                    f"{(ratio >= 1 - 1e-9).mean():.3f}",
                    f"{episodes.metrics['return'].mean():.0f}",
                )
            )
            print(*rows[-1], flush=True)
    header = (
        "# Zero-shot team sizes\n\n"
        f"The team-network weights of `{args.run.name}` (trained on {trained.scenario.n_uavs} UAVs, "
        f"k = {trained.scenario.k}, {trained.scenario.n_targets} targets, {trained.scenario.width} x "
        f"{trained.scenario.height}) played unchanged on {args.layouts} held-out layouts of each combination "
        "(seed {args.seed}). Written by `python -m benchmarks.team_sizes RUN`."
    ).replace("{args.seed}", str(args.seed))
    table = "| combination | policy | k-coverage / oracle | layouts at the maximum | return |\n|---|---|---|---|---|\n"
    table += "\n".join("| " + " | ".join(r) + " |" for r in rows)
    REPORT.write_text(f"{header}\n\n{table}\n")
    print(f"wrote {REPORT}")


if __name__ == "__main__":
    main()

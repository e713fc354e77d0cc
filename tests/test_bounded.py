"""No single setting, pushed to the limit its check allows, makes the first steps of work hang: building
an environment and stepping it, the oracle, and one training step each answer within a bound.

Each case runs in a subprocess with a generous wall-clock bound (a hang, not a speed, is what fails).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

BOUND = 120.0
"""Seconds a case may take on a loaded 2-core machine; a hang is minutes or forever."""

EXTREMES = {
    "a 4096 x 4096 grid": ("paper-single", ["width=4096", "height=4096"]),
    "399 UAVs on 400 cells": ("paper-kcov", ["n_uavs=399", "k=399", "n_targets=1", "layout='fixed'"]),
    "399 targets on 400 cells": ("paper-single", ["n_targets=399", "layout='fixed'"]),
    "100000 steps an episode": ("paper-single", ["max_steps=100000"]),
    "a radius of 1e9": ("paper-kcov", ["radius=1e9"]),
    "a 4096-wide team grid": ("paper-kcov", ["width=4096", "height=64"]),
}

WORK = """
import sys
import numpy as np
from dqtcp import config
from dqtcp.envs.pettingzoo_env import parallel_env
from dqtcp.judge import oracle
from dqtcp.learn.train import new_learner
from dqtcp.world import engine
from dqtcp.world.observation import observe

preset, sets = sys.argv[1], sys.argv[2:]
cfg = config.build(preset=preset, overrides=[*sets, "train.learning_starts=1", "agent.batch_size=2"])
sc = cfg.scenario
env = parallel_env(sc)
env.reset(seed=0)
env.step({a: 4 for a in env.agents})
if sc.n_uavs == 1:
    oracle.optimal_return(sc)
else:
    oracle.best_placement(sc, objective="k_coverage", time_limit=10.0)
learner = new_learner(cfg)
world = engine.World(sc, batch=cfg.train.num_envs, seed=0)
rng = np.random.default_rng(0)
obs = observe(world)
for _ in range(2):
    actions, _ = learner.act(obs, 0, rng)
    step = world.step(actions)
    next_obs = observe(world)
    learner.store(obs, actions, step, next_obs)
    obs = next_obs
assert learner.update(rng, 0) is not None
print("ok")
"""


@pytest.mark.slow
@pytest.mark.parametrize("case", EXTREMES)
def test_no_single_setting_at_its_limit_hangs_the_env_the_oracle_or_a_training_step(case):
    preset, sets = EXTREMES[case]
    try:
        done = subprocess.run(
            [sys.executable, "-c", WORK, preset, *sets], capture_output=True, text=True, timeout=BOUND
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{case}: no answer within {BOUND:.0f} s")
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]

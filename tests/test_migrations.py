"""Older checkpoints are read in today's shape, in one place (dqtcp.rundir.migrations)."""

import numpy as np

from dqtcp.learn.decisions import DecisionReplay
from dqtcp.learn.replay import NO_ADVICE, ReplayBuffer
from dqtcp.rundir import migrations
from dqtcp.rundir.replay_files import whole_state


def test_a_best_kept_by_its_return_alone_gets_that_return_as_its_merit() -> None:
    old = {"best": {"return": 12.5, "state": {"w": 1}}, "rngs": {"act": 1}}
    new = migrations.training_state(old)
    assert new["best"] == {"merit": [12.5], "state": {"w": 1}}
    assert new["rngs"] == {"act": 1, "teacher": None}  # no teacher stream then: the trainer keeps its own
    assert "merit" not in old["best"] and "teacher" not in old["rngs"]  # the checkpoint read is not changed


def test_current_training_states_pass_unchanged() -> None:
    now = {"best": {"merit": [1.0, 2.0], "state": {}}, "rngs": {"teacher": {"s": 3}}}
    assert migrations.training_state(now) == now
    assert migrations.training_state({"best": None, "rngs": {"teacher": None}})["best"] is None


def _filled(buffer: ReplayBuffer, steps: int) -> None:
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs = rng.random((2, 3), dtype=np.float32)
        buffer.add(obs, rng.integers(0, 6, 2), rng.random(2), obs, np.zeros(2, dtype=bool), None)


def test_a_replay_saved_before_rows_were_counted_loads_with_a_consistent_count() -> None:
    buffer = ReplayBuffer(8, 2, 3)
    _filled(buffer, 6)  # 4 rows: wrapped, cursor 2
    state = whole_state(buffer)
    del state["added"]
    again = ReplayBuffer(8, 2, 3)
    again.load_state_dict(state)
    assert (again.filled, again.cursor, again.added) == (4, 2, 6)  # 4 rows plus the cursor: each counts as changed
    assert np.array_equal(again.obs[:4], buffer.obs[:4]) and (again.advice[:4] == NO_ADVICE).all()

    decisions = DecisionReplay(5, 3)
    decisions.add(np.ones((2, 3, 17), np.float32), np.array([0, 1]), 1.0)
    saved = whole_state(decisions)
    del saved["added"]
    loaded = DecisionReplay(5, 3)
    loaded.load_state_dict(saved)
    assert loaded.added == 2 and loaded.chains == 1

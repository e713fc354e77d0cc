import numpy as np
import pytest
import torch

from dqtcp.errors import ConfigError
from dqtcp.learn.replay import NO_ADVICE, ReplayBuffer


def filled(ends_at=(2,), rows=6) -> ReplayBuffer:
    buf = ReplayBuffer(capacity=rows, width=1, obs_shape=1)
    for t in range(rows):
        end = t in ends_at
        buf.add(
            np.array([[t]], np.float32),
            np.array([0]),
            np.array([float(t + 1)]),
            np.array([[t + 0.5]], np.float32),
            np.array([end]),
        )
    return buf


def sample_all(buf, n, gamma):
    batch = buf.sample(400, np.random.default_rng(0), n, gamma)
    seen = {}
    for o, ret, nxt, disc in zip(
        batch.obs[:, 0].tolist(), batch.returns.tolist(), batch.next_obs[:, 0].tolist(), batch.discount.tolist()
    ):
        seen[o] = (ret, nxt, disc)
    return seen


def test_n_step_returns_stop_at_episode_ends():
    seen = sample_all(filled(ends_at=(2,)), n=3, gamma=0.5)
    # rewards are t + 1; the episode ends after step 2.
    assert seen[0] == pytest.approx((1 + 0.5 * 2 + 0.25 * 3, 2.5, 0.0))
    assert seen[1] == pytest.approx((2 + 0.5 * 3, 2.5, 0.0))
    assert seen[2] == pytest.approx((3, 2.5, 0.0))
    assert seen[3] == pytest.approx((4 + 0.5 * 5 + 0.25 * 6, 5.5, 0.125))
    assert set(seen) == {0, 1, 2, 3}  # windows that run past the newest row wait


def test_an_episode_end_never_bootstraps_and_the_next_step_does():
    seen = sample_all(filled(ends_at=(2,)), n=1, gamma=0.5)
    assert seen[2] == pytest.approx((3, 2.5, 0.0)) and seen[3] == pytest.approx((4, 3.5, 0.5))


def test_ring_overwrites_the_oldest_rows():
    buf = ReplayBuffer(capacity=4, width=1, obs_shape=1)
    for t in range(7):
        buf.add(
            np.array([[t]], np.float32),
            np.array([0]),
            np.array([0.0]),
            np.array([[t]], np.float32),
            np.array([False]),
        )
    assert set(sample_all(buf, n=1, gamma=0.9)) == {3, 4, 5, 6}


def test_advice_comes_with_its_samples_and_checkpoints_from_before_advice_load():
    buf = ReplayBuffer(capacity=8, width=2, obs_shape=1)
    for t in range(4):
        obs = np.array([[t], [10 + t]], np.float32)
        actions = np.array([1, 2], np.int64)
        buf.add(obs, actions, np.zeros(2), obs, np.zeros(2, bool), np.array([NO_ADVICE, 3 + t % 2]))
    batch = buf.sample(64, np.random.default_rng(0), 1, 0.9)
    assert batch.advice is not None
    teacher = batch.obs[:, 0] >= 10  # the second column was the teacher's
    assert (batch.advice[~teacher] == NO_ADVICE).all()
    assert batch.advice[teacher].tolist() == [3 + int(v) % 2 for v in batch.obs[teacher, 0] - 10]
    state = buf.state_dict()
    fields = state["fields"]
    fields["expert"] = fields.pop("advice") != NO_ADVICE  # how a checkpoint of the last version holds it
    buf.load_state_dict(state)
    batch = buf.sample(64, np.random.default_rng(0), 1, 0.9)
    assert batch.advice is not None
    assert batch.advice.tolist() == torch.where(batch.obs[:, 0] >= 10, batch.actions, NO_ADVICE).tolist()
    del fields["expert"]
    buf.load_state_dict(state)
    assert buf.sample(8, np.random.default_rng(0), 1, 0.9).advice is None


def test_demonstration_loss_is_the_teachers_shortfall_against_a_margin():
    import torch

    from dqtcp import config
    from dqtcp.learn.qlearning import demonstration_loss

    agent = config.build(overrides=["agent.demo_margin=0.5", "agent.demo_weight=2"]).agent
    q = torch.tensor([[1.0, 3.0, 0.0], [1.0, 0.0, 0.2], [5.0, 0.0, 0.0]])
    advice = torch.tensor([0, 0, NO_ADVICE])
    # Row 0: another action is worth 3 + 0.5 against the teacher's 1 -> 2.5. Row 1: the teacher's leads by
    # more than the margin -> 0. Row 2 has no advice -> not counted. Mean over the batch, times 2.
    assert demonstration_loss(q, advice, agent).item() == pytest.approx(2 * 2.5 / 3)
    assert demonstration_loss(q, None, agent).item() == 0
    assert demonstration_loss(q, torch.full((3,), NO_ADVICE), agent).item() == 0


@pytest.mark.parametrize("learner", ["independent", "shared", "vdn", "assign"])
def test_the_memory_estimate_is_what_the_learner_allocates(learner):
    from dqtcp import config
    from dqtcp.learn.learners import make_learner
    from dqtcp.learn.memory import check_memory, memory_needed, replay_bytes, replay_layout

    cfg = config.build(
        preset="paper-kcov",
        overrides=[f"train.learner={learner}", "train.buffer_size=999", "train.num_envs=3", "train.teacher=none"],
    )
    buffers = make_learner(cfg, 0).replays()
    held = sum(getattr(b, name).nbytes for b in buffers for name in type(b).FIELDS)
    estimate = sum(replay_bytes(*spec) for spec in replay_layout(cfg))
    if learner == "assign":  # decisions keep one copy of their candidates' features, the estimate two
        assert held <= estimate <= 2 * held
    else:
        assert held == estimate
    assert memory_needed(cfg) > held
    check_memory(cfg, available=10 * memory_needed(cfg))
    with pytest.raises(ConfigError, match=r"train.buffer_size.*GiB of memory"):
        check_memory(cfg, available=memory_needed(cfg))


def test_one_step_samples_are_the_windows_of_one_bit_for_bit():
    """n = 1 skips the n-step window; its batches must be the window's, so seeded runs do not move."""
    rng = np.random.default_rng(3)
    buf = ReplayBuffer(capacity=64, width=5, obs_shape=(2, 3), action_shape=(2,))
    for _ in range(23):  # past the ring's end, with episodes ending at random
        ends = rng.random(5) < 0.3
        buf.add(
            rng.random((5, 2, 3), dtype=np.float32),
            rng.integers(0, 6, (5, 2)),
            rng.normal(size=5).astype(np.float32),
            rng.random((5, 2, 3), dtype=np.float32),
            ends,
            rng.integers(-1, 6, (5, 2)),
        )
    start, col = rng.integers(0, buf.rows, 300), rng.integers(0, 5, 300)
    fast, window = buf._one_step(start % buf.rows, col, 0.97), buf._window(start, col, 1, 0.97)
    for name in ("obs", "actions", "returns", "next_obs", "discount", "advice"):
        a, b = getattr(fast, name), getattr(window, name)
        assert a.dtype == b.dtype and torch.equal(a, b), name

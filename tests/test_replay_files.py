"""Replay chunk files: a checkpoint rewrites only the chunks holding rows added since the last one, reads
back exactly what was saved, and leaves no file the checkpoint on disk does not name."""

from __future__ import annotations

import numpy as np
import pytest

from dqtcp.errors import CheckpointError
from dqtcp.learn.decisions import FEATURES, DecisionReplay
from dqtcp.learn.replay import ReplayBuffer
from dqtcp.rundir import replay_files
from dqtcp.rundir.replay_files import ReplayFiles


@pytest.fixture(autouse=True)
def small_chunks(monkeypatch):
    """Chunks of a few rows, so a small buffer has many of them."""
    buffer = ReplayBuffer(capacity=4, width=4, obs_shape=3)
    row = sum(getattr(buffer, name)[0].nbytes for name in buffer.FIELDS)
    monkeypatch.setattr(replay_files, "CHUNK_BYTES", 5 * row)


def fill(buffer: ReplayBuffer, rows: int, rng: np.random.Generator) -> None:
    for _ in range(rows):
        obs = rng.random((4, 3), dtype=np.float32)
        buffer.add(obs, rng.integers(0, 6, 4), rng.random(4), obs + 1, rng.random(4) < 0.1)


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k]) if not isinstance(a[k], dict) else same(a[k], b[k]) for k in a
    )


def test_chunks_read_back_exactly_and_a_checkpoint_rewrites_only_changed_rows(tmp_path):
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(capacity=4 * 50, width=4, obs_shape=3)  # 50 rows, chunks of 5 rows
    files = ReplayFiles(tmp_path)
    fill(buffer, 23, rng)
    first = files.save([buffer])
    files.committed(first)
    assert len(first[0]["chunks"]) == 5  # 23 rows: 4 whole chunks and 3 rows of the fifth
    assert same(files.load(first[0]), buffer.state_dict())

    fill(buffer, 3, rng)  # rows 23-25: the end of chunk 4 and the start of chunk 5
    second = files.save([buffer])
    files.committed(second)
    assert second[0]["chunks"][:4] == first[0]["chunks"][:4]
    assert second[0]["chunks"][4] != first[0]["chunks"][4]
    assert len(second[0]["chunks"]) == 6
    assert sorted(p.name for p in (tmp_path / "replay").iterdir()) == sorted(second[0]["chunks"])
    assert same(files.load(second[0]), buffer.state_dict())

    fill(buffer, 30, rng)  # past the end of the ring: rows 26-49 and 0-5 change
    third = files.save([buffer])
    files.committed(third)
    assert third[0]["chunks"][2:5] == second[0]["chunks"][2:5]
    restored = ReplayBuffer(capacity=4 * 50, width=4, obs_shape=3)
    restored.load_state_dict(ReplayFiles(tmp_path).load(third[0]))
    assert same(restored.state_dict(), buffer.state_dict())
    sample = np.random.default_rng(1)
    a, b = buffer.sample(64, sample, 3, 0.9), restored.sample(64, np.random.default_rng(1), 3, 0.9)
    assert all(np.array_equal(getattr(a, f).numpy(), getattr(b, f).numpy()) for f in ("obs", "returns", "discount"))


def test_a_resumed_store_keeps_the_chunks_of_the_checkpoint_it_resumed(tmp_path):
    rng = np.random.default_rng(2)
    buffer = ReplayBuffer(capacity=4 * 50, width=4, obs_shape=3)
    files = ReplayFiles(tmp_path)
    fill(buffer, 42, rng)
    saved = files.save([buffer])
    files.committed(saved)
    again = ReplayFiles(tmp_path, saved=saved)  # a new process, resumed from that checkpoint
    fill(buffer, 1, rng)
    assert sum(a != b for a, b in zip(again.save([buffer])[0]["chunks"], saved[0]["chunks"])) == 1


def test_other_chunk_sizes_never_overwrite_the_chunks_the_checkpoint_on_disk_names(tmp_path, monkeypatch):
    buffer = ReplayBuffer(capacity=4 * 50, width=4, obs_shape=3)
    fill(buffer, 20, np.random.default_rng(6))
    files = ReplayFiles(tmp_path)
    old = files.save([buffer])
    files.committed(old)
    monkeypatch.setattr(replay_files, "CHUNK_BYTES", replay_files.CHUNK_BYTES * 3 // 5)  # another dqtcp's chunks
    new = ReplayFiles(tmp_path, saved=old).save([buffer])  # resumed, and killed before its checkpoint landed
    assert new[0]["chunks"] != old[0]["chunks"]
    assert same(ReplayFiles(tmp_path).load(old[0]), buffer.state_dict())
    assert same(ReplayFiles(tmp_path).load(new[0]), buffer.state_dict())


def test_the_decision_replay_is_saved_in_chunks_too(tmp_path):
    rng = np.random.default_rng(3)
    replay = DecisionReplay(capacity=60, candidates=7)
    for _ in range(25):
        replay.add(rng.random((4, 7, FEATURES), dtype=np.float32), rng.integers(0, 7, 4), float(rng.random()))
    files = ReplayFiles(tmp_path)
    saved = files.save([replay])
    files.committed(saved)
    assert len(saved[0]["chunks"]) > 1
    restored = DecisionReplay(capacity=60, candidates=7)
    restored.load_state_dict(files.load(saved[0]))
    assert same(restored.state_dict(), replay.state_dict())


def test_no_replay_in_a_checkpoint_deletes_the_chunks(tmp_path):
    buffer = ReplayBuffer(capacity=40, width=4, obs_shape=3)
    fill(buffer, 8, np.random.default_rng(4))
    files = ReplayFiles(tmp_path)
    files.committed(files.save([buffer]))
    files.committed(None)
    assert not (tmp_path / "replay").exists()


def test_a_chunk_name_outside_the_replay_folder_is_refused(tmp_path):
    buffer = ReplayBuffer(capacity=40, width=4, obs_shape=3)
    fill(buffer, 8, np.random.default_rng(5))
    files = ReplayFiles(tmp_path)
    manifest = files.save([buffer])[0]
    with pytest.raises(CheckpointError, match="never writes"):
        files.load({**manifest, "chunks": ["../../secret.pt"]})

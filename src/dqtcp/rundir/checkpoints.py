"""Checkpoints: a run's weights, and while it trains everything needed to go on exactly.

A checkpoint is a ``torch.save`` of tensors and plain containers only (numpy arrays become tensors),
written atomically, and read back with ``torch.load(weights_only=True)``: a checkpoint from anyone can
be opened without running their code. Its keys::

    format, version   "dqtcp-checkpoint", 4
    config            the run's config.toml, as text (a checkpoint from another run is refused)
    learner           the learner's name (train.learner)
    state             the learner's networks, target networks, optimiser states and counters
    complete          true once training has finished (``state`` is then the final policy)
    training          while training, the rest of the run: loop counters, evaluations so far, the
                      replay buffers, the world, every random generator and the lengths of the
                      metrics files at that moment (resume cuts them back to these lengths). The
                      replay is a manifest of chunk files in the run's replay/ folder
                      (dqtcp.rundir.replay_files); version 2 held the rows themselves.

Version 4 ties every file of a run to its checkpoint, so that resume refuses, by name, a file that is
not the run's own: ``training`` holds the run's id (also in provenance.json) and the SHA-256 of each log
up to its length, and each replay manifest the SHA-256 of each chunk. Older checkpoints are read in
today's shape (:mod:`dqtcp.rundir.migrations`).
"""

from __future__ import annotations

import io
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dqtcp.errors import CheckpointError
from dqtcp.files import FileRefused, atomic_write, read_bytes
from dqtcp.rundir import migrations

FORMAT = "dqtcp-checkpoint"
VERSION = 4
READABLE = (1, 2, 3, 4)
"""Versions whose weights this dqtcp reads (version 1 had no training state, so it cannot resume)."""
TIED = 4
"""The first version whose run id and digests tie a run's files to its checkpoint."""
NAME = "checkpoint.pt"


def tensors(value: Any) -> Any:
    """``value`` with every numpy array turned into a tensor, so ``weights_only`` loading accepts it."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, dict):
        return {k: tensors(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [tensors(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def save(
    path: Path,
    config_toml: str,
    learner: str,
    state: dict[str, Any],
    training: dict[str, Any] | None = None,
) -> None:
    """Write a checkpoint atomically: a reader (or a crash) sees the old file or the new one, whole."""
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": config_toml,
        "learner": learner,
        "state": tensors(state),
        "complete": training is None,
        "training": tensors(training),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write(Path(path), buffer.getvalue())


def load(path: Path) -> dict[str, Any]:
    """A checkpoint's contents, read as data only, or one CheckpointError saying what is wrong."""
    path = Path(path)
    payload = read(path, "checkpoint")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a dqtcp checkpoint")
    if payload.get("version") not in READABLE:
        raise CheckpointError(
            f"checkpoint {str(path)!r} has version {payload.get('version')!r}; "
            f"this dqtcp reads versions {', '.join(map(str, READABLE))}"
        )
    for key, kind in (("config", str), ("learner", str), ("state", dict)):
        if not isinstance(payload.get(key), kind):
            raise CheckpointError(f"checkpoint {str(path)!r} has no valid {key!r} entry")
    if isinstance(payload.get("training"), dict):
        payload["training"] = migrations.training_state(payload["training"])
    return payload


CHECKPOINT_LIMIT = 8 * 2**30
"""Largest checkpoint read (bytes): weights and the loop's state, the replay lying in chunk files."""


def read(path: Path, what: str, limit: int = CHECKPOINT_LIMIT) -> Any:
    """What ``torch.save`` wrote to ``path``, read as data only, or one CheckpointError calling the file
    ``what`` (a checkpoint, or one of its replay chunks)."""
    return parse(read_file(path, what, limit), path, what)


def read_file(path: Path, what: str, limit: int = CHECKPOINT_LIMIT) -> bytes:
    """The bytes of a checkpoint file: a regular file no larger than ``limit``, or a CheckpointError."""
    try:
        return read_bytes(path, limit)
    except FileRefused as exc:
        raise CheckpointError(f"{what} {str(path)!r} {exc.reason}") from None


def parse(data: bytes, path: Path, what: str) -> Any:
    """What ``torch.save`` wrote, from the bytes of the file ``path``, read as data only."""
    _check_archive(data, path, what)
    try:
        with warnings.catch_warnings():  # torch's long warning on a refused pickle; our one line says it
            warnings.simplefilter("ignore")
            return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for bad bytes; all mean the same to a user
        raise CheckpointError(
            f"{what} {str(path)!r} cannot be read safely ({type(exc).__name__}): "
            "it is truncated, corrupt or not a dqtcp checkpoint"
        ) from None


def _check_archive(data: bytes, path: Path, what: str) -> None:
    """Refuse, before torch reads a byte of it, a file that is not torch's zip archive or whose entries
    are compressed: torch.save stores them as they are, so what a checkpoint unpacks to is never more
    than its size on disk, and a small compressed file cannot grow into gigabytes while it loads."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            packed = [i.filename for i in archive.infolist() if i.compress_type != zipfile.ZIP_STORED]
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise CheckpointError(
            f"{what} {str(path)!r} cannot be read safely ({type(exc).__name__}): "
            "it is truncated, corrupt or not a dqtcp checkpoint"
        ) from None
    if packed:
        raise CheckpointError(
            f"{what} {str(path)!r} holds compressed entries ({packed[0]}); torch.save never writes "
            "those, so it is not a dqtcp checkpoint"
        )


def finite(state: Any) -> bool:
    """Whether every floating tensor in a (nested) state is free of NaN and infinity."""
    if isinstance(state, torch.Tensor):
        return not state.is_floating_point() or bool(torch.isfinite(state).all())
    if isinstance(state, dict):
        return all(finite(v) for v in state.values())
    if isinstance(state, list | tuple):
        return all(finite(v) for v in state)
    return True

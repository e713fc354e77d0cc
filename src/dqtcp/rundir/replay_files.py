"""A checkpoint's replay buffers as chunk files, so that a checkpoint rewrites only the rows that changed.

A replay buffer is a ring of rows, and between two checkpoints only the rows added since then change:
about 3,000 transitions of a 200,000-transition buffer at the default interval. Writing the whole
buffer into every checkpoint cost a random-layout run about 60 GB of writes. Instead each buffer's
fields are cut into chunks of whole rows (about CHUNK_BYTES each), each chunk a ``torch.save`` file in
the run's ``replay/`` folder, and the checkpoint holds per buffer only its counters and the names of
its chunks (a manifest).

A chunk file is never rewritten with other rows: its name holds the chunk, the count of rows ever added
to its buffer when it was written and the rows per chunk, so a changed chunk gets a new name, and a name
written again (a run resumed after a crash) gets the same rows. A file is deleted only once the checkpoint
on disk no longer names it, and only a file whose name is a chunk's. So a crash at any moment
leaves the last checkpoint and every chunk it names whole, and a resumed run is still exact.

The manifest holds each chunk's SHA-256 beside its name (checkpoints of version 4 on): a chunk from
another run, which has the same name for the same counts, is refused by name instead of read.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import torch

from dqtcp.errors import CheckpointError
from dqtcp.files import atomic_write
from dqtcp.rundir.checkpoints import parse, read_file, tensors
from dqtcp.rundir.runs import CHUNK_NAME, REPLAY_FOLDER

CHUNK_BYTES = 1 << 20
"""Target size of one chunk: a checkpoint rewrites a few of them, and a buffer has few enough files."""
CHUNK_LIMIT = 1 << 30
"""Largest chunk file read (one row may be larger than CHUNK_BYTES)."""


class Ring(Protocol):
    """What a replay buffer shows to be saved in chunks: named arrays of rows and its counters."""

    FIELDS: ClassVar[tuple[str, ...]]

    def counters(self) -> dict[str, int]:
        """At least ``cursor`` (the next row written), ``filled`` and ``added`` (rows ever added)."""
        ...


def whole_state(ring: Ring) -> dict[str, Any]:
    """A ring's state with its filled rows copied in (``fields``), as ``load_state_dict`` takes it and as
    checkpoints of version 2 held it."""
    counters = ring.counters()
    return {"fields": {name: getattr(ring, name)[: counters["filled"]].copy() for name in ring.FIELDS}, **counters}


class ReplayFiles:
    """The chunk files of one run folder's replay buffers.

    Args:
        run: the run folder.
        saved: the manifests of the checkpoint on disk (from a resumed checkpoint), so that its unchanged
            chunks are not written again.
    """

    def __init__(self, run: Path, saved: Sequence[dict[str, Any]] | None = None, verify: bool = True) -> None:
        self.folder = Path(run) / REPLAY_FOLDER
        self.saved = [m for m in saved or () if is_manifest(m)]
        self.verify = verify
        """Whether manifests must hold digests and every chunk must match its own (false only for
        checkpoints from before digests)."""

    def save(self, buffers: Sequence[Ring]) -> list[dict[str, Any]]:
        """Write what changed in ``buffers`` since the last save, and their manifests for the checkpoint.
        Call :meth:`committed` once the checkpoint that holds them is on disk."""
        self.folder.mkdir(exist_ok=True)
        previous = self.saved + [None] * (len(buffers) - len(self.saved))
        return [self._save(f"b{i}", buffer, previous[i]) for i, buffer in enumerate(buffers)]

    def committed(self, manifests: Sequence[dict[str, Any]] | None) -> None:
        """The checkpoint on disk now names ``manifests`` (None: no replay): delete every other chunk."""
        self.saved = list(manifests or [])
        if not self.folder.is_dir() or self.folder.is_symlink():
            return
        named = {name for m in self.saved for name in m["chunks"]}
        for path in self.folder.iterdir():
            if CHUNK_NAME.fullmatch(path.name) and path.name not in named:
                path.unlink(missing_ok=True)
        if not self.saved:
            with contextlib.suppress(OSError):  # a folder that holds anything else stays
                self.folder.rmdir()

    def load(self, manifest: dict[str, Any]) -> dict[str, Any]:
        """The buffer state a manifest names (the buffer's ``load_state_dict`` form), or a CheckpointError
        naming the chunk that is missing or damaged."""
        names = manifest.get("chunks")
        if not isinstance(names, list) or not all(isinstance(n, str) and CHUNK_NAME.fullmatch(n) for n in names):
            raise CheckpointError(
                f"checkpoint in {str(self.folder.parent)!r} names replay chunks that dqtcp never writes"
            )
        digests = manifest.get("digests")
        if self.verify and not (
            isinstance(digests, list) and len(digests) == len(names) and all(isinstance(d, str) for d in digests)
        ):
            raise CheckpointError(
                f"checkpoint in {str(self.folder.parent)!r} names replay chunks without their digests"
            )
        parts: dict[str, list[torch.Tensor]] = {}
        for c, name in enumerate(names):
            path = self.folder / name
            data = read_file(path, "the checkpoint's replay chunk", CHUNK_LIMIT)
            if self.verify and hashlib.sha256(data).hexdigest() != digests[c]:  # type: ignore[index]
                raise CheckpointError(
                    f"replay chunk {str(path)!r} is not the one its checkpoint names (copied from another run, "
                    "or changed), so the run was not resumed and nothing was changed"
                )
            chunk = parse(data, path, "the checkpoint's replay chunk")
            if not isinstance(chunk, dict) or not all(isinstance(v, torch.Tensor) for v in chunk.values()):
                raise CheckpointError(f"replay chunk {str(self.folder / name)!r} is not one dqtcp wrote")
            for field, rows in chunk.items():
                parts.setdefault(field, []).append(rows)
        fields = {field: torch.cat(rows).numpy() for field, rows in parts.items()}
        counters = {k: v for k, v in manifest.items() if k not in ("chunks", "digests", "per_chunk", "rows")}
        return {"fields": fields, **counters}

    def _save(self, key: str, buffer: Ring, previous: dict[str, Any] | None) -> dict[str, Any]:
        arrays = {name: getattr(buffer, name) for name in buffer.FIELDS}
        rows = len(arrays[buffer.FIELDS[0]])
        row_bytes = sum(a[0].nbytes for a in arrays.values())
        per_chunk = max(1, CHUNK_BYTES // max(1, row_bytes))
        counters = buffer.counters()
        chunks = math.ceil(counters["filled"] / per_chunk)
        changed = _changed(previous, counters["added"], rows, per_chunk)
        keep = previous is not None and changed is not None
        kept = list(zip(previous["chunks"], previous["digests"])) if keep else []  # type: ignore[index]
        names, digests = [], []
        for c in range(chunks):
            if c < len(kept) and c not in changed:  # type: ignore[operator]
                names.append(kept[c][0])
                digests.append(kept[c][1])
                continue
            name = f"{key}-{c:06d}-{counters['added']}-{per_chunk}.pt"  # one name, one content
            part = slice(c * per_chunk, min((c + 1) * per_chunk, counters["filled"]))
            data = _serialised({k: a[part] for k, a in arrays.items()})
            atomic_write(self.folder / name, data)
            names.append(name)
            digests.append(hashlib.sha256(data).hexdigest())
        return {**counters, "rows": rows, "per_chunk": per_chunk, "chunks": names, "digests": digests}


def is_manifest(state: Any) -> bool:
    """Whether a checkpoint's replay entry is a manifest of chunk files (rather than the rows themselves,
    as checkpoints of version 2 hold them)."""
    return isinstance(state, dict) and "chunks" in state


def _changed(previous: dict[str, Any] | None, added: int, rows: int, per_chunk: int) -> set[int] | None:
    """The chunks holding rows added since ``previous`` was saved (None: every chunk)."""
    if (
        previous is None
        or previous.get("rows") != rows
        or previous.get("per_chunk") != per_chunk
        or not isinstance(previous.get("digests"), list)  # saved before digests: write every chunk once
    ):
        return None
    count = added - int(previous["added"])
    if not 0 <= count < rows:
        return None
    positions = (int(previous["cursor"]) + np.arange(count)) % rows
    return set((positions // per_chunk).tolist())


def _serialised(fields: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    torch.save(tensors({k: np.ascontiguousarray(v) for k, v in fields.items()}), buffer)
    return buffer.getvalue()

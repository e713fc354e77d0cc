"""One writer per run folder: an advisory lock that a second writer meets as one clear error.

``fcntl.flock`` on a file in the folder: the kernel drops it when the holder exits, however it exits,
so a killed run never leaves a stale lock behind. The holder's PID is written in the file for the
message the next writer sees.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from dqtcp.errors import RunError

LOCK_NAME = ".writer.lock"


class WriterLock:
    """The right to write the run folder ``folder``; :meth:`acquire` fails at once if another holds it."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self._fh: IO[str] | None = None

    @property
    def path(self) -> Path:
        return self.folder / LOCK_NAME

    def check(self) -> None:
        """A RunError naming the PID if a live process holds the lock; changes nothing either way."""
        if self.path.is_file():
            self.acquire(record=False).release()

    def acquire(self, record: bool = True) -> WriterLock:
        """Hold the lock (writing this process's PID in it when ``record``), or raise a RunError naming
        the folder and the PID that holds it."""
        if self._fh is not None:
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        fh = self.path.open("a+", encoding="utf-8")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise RunError(
                f"run folder {str(self.folder)!r} is being written by process {holder}; "
                "wait for it to finish or stop it first (nothing was changed)"
            ) from None
        if record:
            fh.seek(0)
            fh.truncate()
            fh.write(str(os.getpid()))
            fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    @property
    def held(self) -> bool:
        return self._fh is not None


def held_elsewhere(folder: Path) -> bool:
    """Whether a live process writes ``folder`` now (its lock cannot be taken)."""
    try:
        WriterLock(folder).check()
    except RunError:
        return True
    return False


@contextlib.contextmanager
def writing(folder: Path) -> Iterator[WriterLock]:
    """Hold ``folder``'s writer lock for a block."""
    lock = WriterLock(folder).acquire()
    try:
        yield lock
    finally:
        lock.release()

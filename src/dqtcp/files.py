"""Files in and out: input files read as regular files up to a cap, output files written whole.

``open`` on a FIFO waits for a writer and ``read`` on ``/dev/zero`` never ends, so a checkpoint, layouts
file or config that is a link to one of them would hang a command. Every input file is opened without
blocking, checked to be a regular file and read up to a cap, and each refusal is one ``FileRefused``
that the caller turns into its own error naming the file's role.

Every file dqtcp writes goes through :func:`atomic_write`: a reader or a crash sees the old file or the new
one, and a link standing where the file goes is replaced, never written through (a user's file that a run
folder links to is left as it was).
"""

from __future__ import annotations

import io
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

MB = 2**20
TEMPORARY_PREFIX = ".tmp-"
"""How the files a write has not finished yet begin; a crash leaves them, and they are cleared later."""


class FileRefused(OSError):
    """A file that is missing, not a regular file, larger than its cap, or unreadable; ``reason`` says which."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(reason)
        self.filename = str(path)
        self.reason = reason


def read_bytes(path: Path, limit: int) -> bytes:
    """The bytes of the regular file ``path`` (links followed), or a FileRefused saying why not."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FileRefused(path, "does not exist") from None
    except IsADirectoryError:
        raise FileRefused(path, "is a folder, not a file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise FileRefused(path, f"cannot be opened: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise FileRefused(path, "is a folder, not a file")
        if not stat.S_ISREG(info.st_mode):
            raise FileRefused(path, f"is {_kind(info.st_mode)}, not a regular file")
        if info.st_size > limit:
            raise FileRefused(path, f"is larger than {_size(limit)}; is it the right file?")
        chunks, left = [], limit + 1
        while left > 0:
            chunk = os.read(fd, min(left, 16 * MB))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except FileRefused:
        raise
    except OSError as exc:
        raise FileRefused(path, f"cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:  # it grew while being read
        raise FileRefused(path, f"is larger than {_size(limit)}; is it the right file?")
    return data


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a plain file"


def _size(limit: int) -> str:
    return f"{limit // MB} MB" if limit < 1024 * MB else f"{limit // (1024 * MB)} GB"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


FILE_MODE = 0o666 & ~_umask()


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so no reader sees half a file
    and a link at ``path`` is replaced rather than followed."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{TEMPORARY_PREFIX}{path.name}.")
    try:
        os.chmod(tmp, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_save(path: Path, save: Callable[[BinaryIO], object]) -> None:
    """:func:`atomic_write` what ``save`` writes to a file object (a figure's ``savefig``, an image's ``save``)."""
    buffer = io.BytesIO()
    save(buffer)
    atomic_write(Path(path), buffer.getvalue())

"""The installed package's version, read from its metadata (pyproject.toml is the one place it is written)."""

from __future__ import annotations

import importlib.metadata

try:
    __version__ = importlib.metadata.version("dqtcp")
except importlib.metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

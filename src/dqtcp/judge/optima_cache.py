"""Team optima kept on disk, keyed by the scenario, the layout and the program, so that evaluations and
the README's numbers are not solved again.

Only answers that any machine would give again are kept: proven ones, and those the work limit (not the
wall clock) stopped. The folder is ``$DQTCP_CACHE`` (``off`` keeps nothing), else ``~/.cache/dqtcp``.
Each entry is one small JSON file, written whole; one that cannot be read is solved again.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dqtcp.files import FileRefused, atomic_write, read_bytes
from dqtcp.judge.team_oracle import TeamPlan
from dqtcp.world.scenario import Scenario

ENV = "DQTCP_CACHE"
FORMAT = 2
"""Bumped when a program's answer for the same inputs may change, so older entries are not read (2: the
episode program under the reward hull, whose node-limited answers are better than the indicator form's)."""
ENTRY_LIMIT = 16 * 2**20
KEPT = ("proven", "nodes")


def folder() -> Path | None:
    """Where optima are kept, or None when ``$DQTCP_CACHE`` is ``off``."""
    where = os.environ.get(ENV, "")
    if where.lower() == "off":
        return None
    return Path(where) if where else Path.home() / ".cache" / "dqtcp"


def key(scenario: Scenario, layout: NDArray[np.int64], program: str, node_limit: int) -> str:
    """The entry's name: a digest of everything the program's answer depends on."""
    what = repr((FORMAT, scenario, np.asarray(layout, dtype=np.int64).tolist(), program, node_limit))
    return hashlib.sha256(what.encode()).hexdigest()


def kept(
    scenario: Scenario,
    layout: NDArray[np.int64],
    program: str,
    node_limit: int,
    solve: Callable[[], TeamPlan],
) -> TeamPlan:
    """The kept answer of ``program`` on ``layout``, or ``solve()``'s, kept where any machine would
    give it again."""
    path = _path(scenario, layout, program, node_limit)
    if path is None:
        return solve()
    found = _read(path)
    if found is not None:
        try:
            return TeamPlan.from_dict(found)
        except (ValueError, KeyError, TypeError):
            pass
    plan = solve()
    if plan.stopped_by in KEPT:
        _write(path, plan.to_dict())
    return plan


def kept_count(scenario: Scenario, layout: NDArray[np.int64], program: str, solve: Callable[[], int]) -> int:
    """The kept answer of ``program``, an exact count with no limit (so any machine gives it again), on
    ``layout``, or ``solve()``'s, kept: the most targets a team can k-cover takes 13 s a layout at 64 UAVs."""
    path = _path(scenario, layout, program, 0)
    if path is None:
        return solve()
    found = _read(path)
    if found is not None and isinstance(found.get("count"), int):
        return int(found["count"])
    count = int(solve())
    _write(path, {"count": count})
    return count


def _path(scenario: Scenario, layout: NDArray[np.int64], program: str, node_limit: int) -> Path | None:
    where = folder()
    return None if where is None else where / "optima" / f"{key(scenario, layout, program, node_limit)}.json"


def _read(path: Path) -> dict[str, Any] | None:
    """An entry's data, or None where it is missing or cannot be read (then it is solved again)."""
    try:
        found = json.loads(read_bytes(path, ENTRY_LIMIT))
    except (FileRefused, OSError, ValueError):
        return None
    return found if isinstance(found, dict) else None


def _write(path: Path, data: dict[str, Any]) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(data).encode())
    except OSError:  # a read-only home or a full disk: the answer stands, unkept
        pass

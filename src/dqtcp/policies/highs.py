"""HiGHS, the integer-program solver, as the planners here call it.

On a few programs HiGHS writes lines of its own to the process's standard output, below Python's
``sys.stdout`` (e.g. ``HighsMipSolverData::transformNewIntegerFeasibleSolution``). They would break the
JSON that ``dqtcp oracle --json`` and ``dqtcp evaluate --json`` print, so they go to standard error.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def milp(*args: Any, **kwargs: Any) -> Any:
    """:func:`scipy.optimize.milp`, with whatever HiGHS prints sent to standard error."""
    from scipy.optimize import milp as solve

    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no standard output to guard
        return solve(*args, **kwargs)
    try:
        os.dup2(2, 1)
        return solve(*args, **kwargs)
    finally:
        os.dup2(saved, 1)
        os.close(saved)

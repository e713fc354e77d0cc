"""Training as users run it: the learner's loop with the judge's scores in every evaluation.

:mod:`dqtcp.learn.train` knows no oracle; here each greedy evaluation during training also reports the
layouts' optima and the scores against them (``optimality``, ``k_coverage_ratio``), which the run's
curves, ``keep_best`` reports and the benchmarks' stopping rules read.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dqtcp.config import RunConfig
from dqtcp.judge.evaluate import judged_summary
from dqtcp.learn import train as loop
from dqtcp.learn.train import TrainResult, load_learner

__all__ = ["TrainResult", "load_learner", "resume", "train"]


def train(
    config: RunConfig,
    out: Path | None = None,
    progress: bool = True,
    stop: Callable[[TrainResult], bool] | None = None,
    plots: bool = True,
) -> TrainResult:
    """Train the configured learner on ``config``, judged at every evaluation; write a run folder to
    ``out`` when given (with its figures unless ``plots`` is false). ``stop`` is asked after every
    evaluation and ends training when it returns true."""
    return loop.train(config, out, progress, stop, evaluate=judged_summary, plots=plots)


def resume(out: Path, progress: bool = True, plots: bool = True) -> TrainResult:
    """Go on with the run in ``out`` from its last checkpoint, exactly as if it had never stopped."""
    return loop.resume(out, progress, evaluate=judged_summary, plots=plots)

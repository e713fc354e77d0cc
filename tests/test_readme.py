"""The README's Python example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def python_block(heading: str) -> str:
    text = README.read_text(encoding="utf-8")
    section = text[text.index(heading) :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)  # type: ignore[union-attr]


@pytest.mark.slow
def test_the_train_load_act_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(compile(python_block("### From Python: train, load, act"), "README.md", "exec"), scope)
    summary, spread = scope["episodes"].summary(), scope["episodes"].spread()  # type: ignore[attr-defined]
    assert summary["episodes"] == 100 and "k_coverage" in spread["ci95"]
    assert scope["result"].final["k_coverage"] >= 1.0  # type: ignore[attr-defined]  # stopped by the callback
    assert (tmp_path / "runs" / "api" / "summary.json").is_file()

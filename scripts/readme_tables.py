"""Copy the benchmark tables from ``benchmarks/results/*.md`` into the marked places of the README and
docs/results.md.

.venv/bin/python scripts/readme_tables.py
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def first_table(text: str) -> str:
    """The first Markdown table of a results file."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


def main() -> None:
    for page in (ROOT / "README.md", ROOT / "docs" / "results.md"):
        fill(page)


def fill(readme: Path) -> None:
    """Replace every ``<!-- table:NAME -->`` block of ``readme`` with the first table of NAME.md."""
    text = readme.read_text()
    for name in re.findall(r"<!-- table:(\w+) -->", text):
        table = first_table((ROOT / "benchmarks" / "results" / f"{name}.md").read_text())
        block = f"<!-- table:{name} -->\n{table}\n<!-- /table:{name} -->"
        start = text.index(f"<!-- table:{name} -->")
        end = text.index(f"<!-- /table:{name} -->") + len(f"<!-- /table:{name} -->")
        text = text[:start] + block + text[end:]
    readme.write_text(text)


if __name__ == "__main__":
    main()

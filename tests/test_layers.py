"""dqtcp's layers import one way only: {errors, files} <- settings <- world <- config <- policies <- {envs, judge} <- rundir
<- learn <- experiments <- cli.

Every import counts, function-level and TYPE_CHECKING ones included, so no layer reaches up by hiding an
import inside a function. The README's layout section explains the layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import dqtcp

PACKAGE = Path(dqtcp.__file__).parent
RANK = {
    "errors": 0,
    "version": 0,
    "files": 0,
    "settings": 1,
    "world": 2,
    "config": 3,
    "policies": 4,
    "envs": 5,
    "judge": 5,
    "rundir": 6,
    "learn": 7,
    "experiments": 8,
    "cli": 9,
}


def layer_of(module: str) -> str | None:
    """The layer of a dotted ``dqtcp`` module name (None for the package facade ``dqtcp`` itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imported(tree: ast.AST) -> list[tuple[int, str]]:
    """Every dqtcp module an AST imports, with its line; ``from dqtcp.x import name`` counts x.name if it is a module."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "dqtcp"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                found.append((node.lineno, "<relative import>"))
            elif node.module and node.module.split(".")[0] == "dqtcp":
                for alias in node.names:
                    candidate = f"{node.module}.{alias.name}"
                    path = PACKAGE.joinpath(*candidate.split(".")[1:])
                    is_module = path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()
                    found.append((node.lineno, candidate if is_module else node.module))
    return found


def violations(source: str, module: str) -> list[str]:
    """Imports in ``source`` (the code of ``module``) that point up or sideways across layers."""
    mine = layer_of(module)
    if mine is None:  # the package facade may re-export anything
        return []
    bad = []
    for line, target in imported(ast.parse(source)):
        theirs = layer_of(target) if target != "<relative import>" else None
        if target == "<relative import>":
            bad.append(f"{module}:{line} uses a relative import; write dqtcp.<layer>.<module>")
        elif theirs is None:
            bad.append(f"{module}:{line} imports the package facade dqtcp; import the module it re-exports")
        elif theirs not in RANK:
            bad.append(f"{module}:{line} imports {target}, which belongs to no layer")
        elif theirs != mine and RANK[theirs] >= RANK[mine]:
            bad.append(f"{module}:{line} ({mine}) imports {target} ({theirs})")
    return bad


def modules() -> list[tuple[str, Path]]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found.append((".".join(("dqtcp", *parts)), path))
    return found


def test_every_module_belongs_to_a_layer() -> None:
    for module, _ in modules():
        layer = layer_of(module)
        assert layer is None or layer in RANK, f"{module} is in no layer; add it to one (README, layout)"


@pytest.mark.parametrize("module,path", modules(), ids=[m for m, _ in modules()])
def test_imports_point_down(module: str, path: Path) -> None:
    assert violations(path.read_text(encoding="utf-8"), module) == []


def test_the_check_sees_hidden_and_sideways_imports() -> None:
    upward = "def f():\n    from dqtcp.learn.train import train\n"
    assert violations(upward, "dqtcp.rundir.runs") == ["dqtcp.rundir.runs:2 (rundir) imports dqtcp.learn.train (learn)"]
    sideways = "from dqtcp.envs import render\n"
    assert violations(sideways, "dqtcp.judge.heldout") == [
        "dqtcp.judge.heldout:1 (judge) imports dqtcp.envs.render (envs)"
    ]
    guarded = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from dqtcp import cli\n"
    assert len(violations(guarded, "dqtcp.world.engine")) == 1
    assert violations("from dqtcp.world import engine\nfrom dqtcp import errors\n", "dqtcp.learn.dqn") == []


def import_graph() -> dict[str, set[str]]:
    """Each dqtcp module's dqtcp imports (modules only, function-level ones included)."""
    known = {module for module, _ in modules()}
    graph: dict[str, set[str]] = {}
    for module, path in modules():
        targets = set()
        for _, target in imported(ast.parse(path.read_text(encoding="utf-8"))):
            while target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != module:
                targets.add(target)
        graph[module] = targets
    return graph


def cycle_in(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``graph`` (its modules in order, the first again at the end), or []."""
    state: dict[str, int] = {}
    trail: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        trail.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*trail[trail.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = 2
        trail.pop()
        return []

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return []


def test_no_two_modules_import_each_other() -> None:
    graph = import_graph()
    facade = "dqtcp"
    graph.pop(facade, None)  # the facade re-exports; nothing below it imports it (test_imports_point_down)
    assert cycle_in(graph) == []


def test_the_cycle_check_finds_a_hidden_cycle() -> None:
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle_in({"a": {"b"}, "b": set()}) == []


def test_benchmarks_never_import_the_tests():
    """Tests may run a benchmark at a tiny budget; a benchmark never needs the test suite to run."""
    root = Path(__file__).parents[1] / "benchmarks"
    assert (root / "reference.py").is_file()
    found = [
        f"{path.name}:{node.lineno}"
        for path in sorted(root.glob("*.py"))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if (isinstance(node, ast.Import) and any(a.name.split(".")[0] in ("tests", "conftest") for a in node.names))
        or (isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in ("tests", "conftest"))
    ]
    assert found == [], found


@pytest.mark.parametrize("layer", ["rundir", "learn"])
def test_training_and_run_folders_never_import_the_judge(layer: str) -> None:
    """Training learns from the world alone and a run folder holds what the run recorded: the judge's
    oracles come in from above (experiments.training), or on request (dqtcp plot)."""
    found = [
        f"{module}:{line} imports {target}"
        for module, path in modules()
        if layer_of(module) == layer
        for line, target in imported(ast.parse(path.read_text(encoding="utf-8")))
        if layer_of(target) == "judge"
    ]
    assert found == [], found

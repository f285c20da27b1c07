"""The modules of ``imu_tui.io`` import each other without a cycle and without
reaching for another module's private (leading underscore) names. Read from the
source with ``ast``, so lazy imports inside functions count too."""

from __future__ import annotations

import ast
from pathlib import Path

import imu_tui.io

IO_DIR = Path(imu_tui.io.__file__).parent
PACKAGE = "imu_tui.io"


def io_modules() -> dict[str, ast.Module]:
    """{module name: its syntax tree} for every ``imu_tui/io/*.py``."""
    return {
        f"{PACKAGE}.{p.stem}": ast.parse(p.read_text(encoding="utf-8"), str(p))
        for p in sorted(IO_DIR.glob("*.py"))
        if p.stem != "__init__"
    }


def imports_of(tree: ast.Module, known: set[str]) -> list[tuple[str, list[str]]]:
    """(imported io module, names taken from it) for every import in ``tree``."""
    out: list[tuple[str, list[str]]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name in known]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [a.name for a in node.names]
            if node.module in known:
                out.append((node.module, names))
            elif node.module == PACKAGE:  # from imu_tui.io import framing
                out += [(f"{PACKAGE}.{n}", []) for n in names if f"{PACKAGE}.{n}" in known]
    return out


def import_graph() -> dict[str, set[str]]:
    """{io module: the io modules it imports}."""
    trees = io_modules()
    known = set(trees)
    return {name: {m for m, _ in imports_of(tree, known)} for name, tree in trees.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a path ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, str] = {}  # "open" while on the path, "done" after

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":  # on the current path: a cycle back to it
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start, [start])
            if found:
                return found
    return None


def test_the_graph_sees_the_readers_imports():
    graph = import_graph()
    assert {"imu_tui.io.csvreader", "imu_tui.io.rawlog", "imu_tui.io.sniff"} <= graph[
        "imu_tui.io.table"
    ]
    assert "imu_tui.io.textstream" in graph["imu_tui.io.rawlog"]


def test_io_modules_import_each_other_without_a_cycle():
    assert find_cycle(import_graph()) is None


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_io_module_imports_a_private_name_of_another():
    trees = io_modules()
    known = set(trees)
    private = [
        f"{name} imports {n} from {module}"
        for name, tree in trees.items()
        for module, names in imports_of(tree, known)
        for n in names
        if n.startswith("_")
    ]
    assert private == []

"""The package's layers (issue 35, item 9): every import between treewind's parts points
down, including the imports made inside functions, so no part reaches up to one that
imports it (before, `trees.load` imported `config.yaml_errors` inside two functions
because `treewind.config` imports `trees`).

A part is a subpackage (`treewind.trees`) or a top-level module (`treewind.yamlio`).
"""

import ast
from pathlib import Path

import treewind

PACKAGE = Path(treewind.__file__).resolve().parent


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def import_graph() -> dict[str, set[str]]:
    """part -> the other parts it imports anywhere in its source (function bodies too)."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        module = ".".join(("treewind",) + path.relative_to(PACKAGE).with_suffix("").parts)
        source = _part(module.removesuffix(".__init__"))
        out = graph.setdefault(source, set())
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            for name in names:
                if name.startswith("treewind.") and _part(name) != source:
                    out.add(_part(name))
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path of parts, or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_imports_between_parts_have_no_cycle():
    cycle = _cycle(import_graph())
    assert cycle is None, "an import points up: " + " -> ".join(cycle)


def test_the_yaml_reader_sits_below_config_and_trees():
    graph = import_graph()
    assert graph["yamlio"] <= {"errors"}
    assert graph["errors"] == set()
    assert "config" not in graph["trees"]
    assert "yamlio" in graph["trees"] and "yamlio" in graph["config"]


def test_the_cycle_finder_finds_a_cycle():
    # the check above is only as good as this: the graph of the earlier layout
    assert _cycle({"config": {"trees"}, "trees": {"config", "errors"}}) == [
        "config",
        "trees",
        "config",
    ]


def test_the_suites_file_order_names_only_files_that_exist():
    """conftest's FILE_ORDER (the order `make test` hands files to its processes) names
    test files that exist: a renamed file would silently lose its place."""
    from conftest import FILE_ORDER

    tests = Path(__file__).resolve().parent
    assert len(set(FILE_ORDER)) == len(FILE_ORDER)
    assert [name for name in FILE_ORDER if not (tests / name).is_file()] == []

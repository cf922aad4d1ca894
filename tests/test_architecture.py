"""The package's layering, checked on its import graph built from the source (imports inside functions count;
``if TYPE_CHECKING:`` blocks do not): no cycles; ``evo/`` imports nothing of the domains, the kernels, the
experiment layer or the CLI; ``physics/`` imports nothing of evolution, experiments or the CLI (docs/architecture.md).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ss_taichi"
FORBIDDEN = {
    "ss_taichi.evo": ("ss_taichi.maze", "ss_taichi.softbody", "ss_taichi.physics", "ss_taichi.experiment",
                      "ss_taichi.cli", "ss_taichi.domains", "ss_taichi.report"),
    "ss_taichi.physics": ("ss_taichi.evo", "ss_taichi.experiment", "ss_taichi.cli", "ss_taichi.domains",
                          "ss_taichi.maze", "ss_taichi.softbody"),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Modules of the package imported anywhere in ``tree`` except under ``if TYPE_CHECKING:``."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{a.name}" for a in node.names)  # ``from pkg import module``
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, set[str]]:
    """``module -> modules of the package it imports`` for every module under ``ss_taichi/``."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        raw = _imports(ast.parse(path.read_text(), str(path)), name, path.name == "__init__.py")
        graph[name] = {m for m in raw if m in files and m != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_graph_sees_imports_inside_functions_and_skips_type_checking_blocks():
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import ss_taichi.cli\n"
                     "def f():\n    from ss_taichi.evo import neat\n    from . import errors\n")
    assert _imports(tree, "ss_taichi.maze.astar", False) == {"typing", "typing.TYPE_CHECKING", "ss_taichi.evo",
                                                            "ss_taichi.evo.neat", "ss_taichi.maze",
                                                            "ss_taichi.maze.errors"}
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    assert _cycles(import_graph()) == []


def test_layers_import_only_downwards():
    bad = [f"{m} imports {t}" for m, targets in sorted(import_graph().items()) for layer, banned in FORBIDDEN.items()
           if m == layer or m.startswith(layer + ".") for t in sorted(targets) if t.startswith(banned)]
    assert bad == []

"""The package's layering, checked on its import graph built from the source (imports inside functions count;
``if TYPE_CHECKING:`` blocks do not): no cycles; ``evo/`` imports nothing of the domains, the kernels, the
experiment layer or the CLI; ``physics/`` imports nothing of evolution, experiments or the CLI; the domains
(``maze/``, ``softbody/``) import nothing of each other or of the layers above them; and an import of
the package's own modules inside a function is there only to defer a costly library, which its comment names
truly (docs/architecture.md).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ss_taichi"
FORBIDDEN = {
    "ss_taichi.evo": ("ss_taichi.maze", "ss_taichi.softbody", "ss_taichi.physics", "ss_taichi.experiment",
                      "ss_taichi.cli", "ss_taichi.domains", "ss_taichi.report"),
    "ss_taichi.physics": ("ss_taichi.evo", "ss_taichi.experiment", "ss_taichi.cli", "ss_taichi.domains",
                          "ss_taichi.maze", "ss_taichi.softbody"),
    # the domains sit below the experiment layer, the report and the CLI, and neither uses the other
    "ss_taichi.maze": ("ss_taichi.experiment", "ss_taichi.cli", "ss_taichi.report", "ss_taichi.domains",
                       "ss_taichi.softbody"),
    "ss_taichi.softbody": ("ss_taichi.experiment", "ss_taichi.cli", "ss_taichi.report", "ss_taichi.domains",
                           "ss_taichi.maze"),
}


#: Third-party libraries whose import is costly enough to defer (a function-level import's comment names them).
COSTLY = {"taichi": "Taichi", "scipy": "SciPy", "ray": "Ray", "matplotlib": "matplotlib", "trimesh": "trimesh",
          "pymoo": "pymoo", "moocore": "pymoo", "numpy": "NumPy", "sklearn": "scikit-learn", "tqdm": "tqdm",
          "numba": "Numba", "ribs": "pyribs"}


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


def _module_level_imports(tree: ast.Module) -> set[str]:
    """Modules (and ``module.name``) imported when the module itself is imported (not in functions or
    ``TYPE_CHECKING`` blocks)."""
    out: set[str] = set()
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                stack += node.body + node.orelse
        elif isinstance(node, ast.Try):
            stack += node.body
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def costly_loads() -> dict[str, set[str]]:
    """``module -> the costly libraries importing it loads`` (its own module-level imports, its packages'
    ``__init__`` and those of the package modules it imports, transitively)."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    tops = {m: _module_level_imports(ast.parse(p.read_text())) for m, p in files.items()}
    memo: dict[str, set[str]] = {}

    def loads(m: str, seen: frozenset = frozenset()) -> set[str]:
        if m not in memo:
            parts = m.split(".")
            res: set[str] = set()
            for x in tops[m] | {".".join(parts[:k]) for k in range(1, len(parts))}:
                if x.split(".")[0] in COSTLY:
                    res.add(COSTLY[x.split(".")[0]])
                if x in files and x != m and x not in seen:
                    res |= loads(x, seen | {m})
            memo[m] = res
        return memo[m]

    return {m: loads(m) for m in files}


def function_level_imports() -> list[tuple[str, int, set[str], str]]:
    """``(module, line, costly libraries the import defers, its source line)`` of every import of the package's own
    modules inside a function."""
    loads = costly_loads()
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module, text = _module_name(path), path.read_text()
        lines = text.splitlines()
        seen = set()
        for fn in ast.walk(ast.parse(text)):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ss_taichi"):
                    targets = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
                elif isinstance(node, ast.Import) and any(a.name.startswith("ss_taichi") for a in node.names):
                    targets = [a.name for a in node.names]
                else:
                    continue
                if node.lineno not in seen:
                    seen.add(node.lineno)
                    deferred = set().union(*(loads[t] for t in targets if t in loads)) - loads[module]
                    out.append((module, node.lineno, deferred, lines[node.lineno - 1]))
    return out


def test_function_level_imports_defer_a_costly_library_their_comment_names():
    """Every import of the package inside a function defers at least one costly library (else it belongs at the
    top of the module), and says which in a comment ``(A, B import cost)`` that names exactly those it defers."""
    bad = []
    for module, line, deferred, source in function_level_imports():
        said = re.search(r"\(([^()]*) import cost\)", source)
        named = {x.strip() for x in said.group(1).split(",")} if said else set()
        if not deferred:
            bad.append(f"{module}:{line}: defers nothing costly; import it at the top")
        elif named != deferred:
            bad.append(f"{module}:{line}: defers {sorted(deferred)}, its comment says {sorted(named)}")
    assert bad == []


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

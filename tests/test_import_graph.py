"""The package's modules import one way: no import cycle in ``src/obscurance`` (imports under
``TYPE_CHECKING`` and inside functions count too: a cycle through them is still two modules
that each need the other)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "obscurance"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """``module -> the package's modules it imports``, read from the sources (nothing runs)."""
    paths = [p for p in PACKAGE.rglob("*.py") if "qgis_plugin" not in p.parts]
    modules = {module_name(p): p for p in paths}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = package
                for _ in range(max(node.level - 1, 0)):
                    base = base.rpartition(".")[0]
                stem = (f"{base}.{node.module}" if node.module else base) if node.level \
                    else (node.module or "")
                targets.add(stem)
                targets.update(f"{stem}.{alias.name}" for alias in node.names)
        # a name imported from a package is the package's, unless it is a submodule
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_graph_sees_the_package() -> None:
    graph = import_graph()
    assert "obscurance.io.reading" in graph["obscurance.io.mosaic"]
    assert "obscurance.io.deminfo" in graph["obscurance.io.inputchecks"]


def test_no_import_cycles() -> None:
    graph = import_graph()
    # a package importing its own submodules (``__init__`` re-exports) is not a cycle of layers
    layered = {name: {t for t in targets if not t.startswith(f"{name}.")}
               for name, targets in graph.items()}
    assert cycles(layered) == []

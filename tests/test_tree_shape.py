"""The shape of the source tree: layering, no import circles, module size.

These are the structural rules of docs/architecture.md, checked on the source
text (``ast``), so a circle hidden behind ``TYPE_CHECKING`` or inside a function
counts like any other import:

* dependencies point one way: ``firmware_proto`` ← ``tilenet`` ← ``sim`` ← ``apps``;
* no import circle between modules;
* no module over 600 lines.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("firmware_proto", "tilenet", "sim", "apps")
LAYER = {name: i for i, name in enumerate(PACKAGES)}
MAX_MODULE_LINES = 600


def _module_files() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _module_files()


def _resolve(name: str) -> str | None:
    """The project module ``name`` denotes (a module, or the package owning a name)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def _imports(module: str) -> set[str]:
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    package = module if _is_package(module) else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [f"{base}.{alias.name}" for alias in node.names] or [base]
        else:
            continue
        for target in targets:
            resolved = _resolve(target)
            if resolved is not None and resolved != module:
                found.add(resolved)
    return found


def _graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    for module in MODULES:
        graph.add_node(module)
        for target in _imports(module):
            graph.add_edge(module, target)
    return graph


GRAPH = _graph()


def test_the_checker_sees_imports() -> None:
    # A checker that resolves nothing would pass every rule below.
    assert GRAPH.number_of_edges() > 2 * len(PACKAGES) * 10
    assert GRAPH.has_edge("tilenet.kinematics", "tilenet.geometry")


def test_dependencies_point_one_way() -> None:
    upward = sorted(
        (a, b) for a, b in GRAPH.edges if LAYER[a.partition(".")[0]] < LAYER[b.partition(".")[0]]
    )
    assert upward == [], "a lower layer imports a higher one"


def test_no_import_circle() -> None:
    circles = sorted(
        sorted(component)
        for component in nx.strongly_connected_components(GRAPH)
        if len(component) > 1
    )
    assert circles == [], "modules importing each other (TYPE_CHECKING imports included)"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_is_under_the_size_limit(module: str) -> None:
    lines = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_MODULE_LINES, f"{MODULES[module].relative_to(ROOT)}: {lines} lines"

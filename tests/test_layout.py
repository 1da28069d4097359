"""The package's shape, read from the source with ``ast``: stage packages that import one way, no
import cycle between modules, no module over 600 lines, a docstring on every package.

Every ``import`` counts, at module level or inside a function (a deferred import is still a
dependency), except those under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The toolkit's layers, lowest first: a module may import its own layer's modules and any lower
# layer's, never a higher one (toolkit/__init__.py names the order; package docstrings repeat it).
LAYERS = [
    ("toolkit.errors", "toolkit.protocol"),
    ("toolkit.runtime",),
    ("toolkit.io",),
    ("toolkit.arm",),
    ("toolkit.synergy",),
    ("toolkit.recordings",),
    ("toolkit.streams",),
    ("toolkit.analysis",),
    ("toolkit.viz",),
    ("toolkit.report",),
    ("planners",),
    ("toolkit.cli",),
]
MAX_LINES = 600


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    files = sorted((ROOT / "toolkit").rglob("*.py")) + sorted((ROOT / "planners").rglob("*.py"))
    return {_module_name(p): p for p in files}


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path) -> set[str]:
    """The toolkit and planners modules ``name`` imports (``from p import m`` counts as ``p.m``
    when ``p.m`` is a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skipped.update(id(n) for child in node.body for n in ast.walk(child))
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                full = f"{module}.{alias.name}"
                found.add(full if full in MODULES else module)
    return {m for m in found if m.split(".")[0] in ("toolkit", "planners") and m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    raise AssertionError(f"{module}: in no layer of tests/test_layout.py's LAYERS")


def test_every_module_has_a_layer():
    for name in MODULES:
        if name != "toolkit":
            _layer(name)


def test_no_import_against_the_layers():
    wrong = [f"{a} imports {b}" for a, deps in GRAPH.items() if a != "toolkit" for b in deps
             if b != "toolkit" and _layer(b) > _layer(a)]
    assert not wrong, "imports against the stated direction:\n" + "\n".join(sorted(wrong))


def test_only_the_cli_imports_planners():
    wrong = [f"{a} imports {b}" for a, deps in GRAPH.items() for b in deps
             if b.startswith("planners") and not (a.startswith("planners") or a.startswith("toolkit.cli"))]
    assert not wrong, "\n".join(wrong)


def test_io_imports_nothing_above_it():
    allowed = ("toolkit.errors", "toolkit.runtime", "toolkit.io")
    wrong = [f"{a} imports {b}" for a, deps in GRAPH.items() if a.startswith("toolkit.io") for b in deps
             if not b.startswith(allowed)]
    assert not wrong, "\n".join(wrong)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph``, as the list of its modules, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state and (found := visit(dep)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_no_import_cycle_between_modules():
    # A package's __init__ imports its children lazily or not at all; a child importing a sibling
    # through the package (``from toolkit.cli import checks``) is an edge to the sibling, not a cycle.
    cycle = _cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_cycle_between_packages():
    packages: dict[str, set[str]] = {}
    for a, deps in GRAPH.items():
        pa = a.rpartition(".")[0] if MODULES[a].name != "__init__.py" else a
        for b in deps:
            pb = b.rpartition(".")[0] if MODULES[b].name != "__init__.py" else b
            if pa != pb and not pa.startswith(pb + ".") and not pb.startswith(pa + "."):
                packages.setdefault(pa, set()).add(pb)
    cycle = _cycle(packages)
    assert cycle is None, "package cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_size_and_docstring(name):
    path = MODULES[name]
    lines = path.read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_LINES, f"{path.relative_to(ROOT)}: {lines} lines (at most {MAX_LINES}: one concept per module)"
    assert path.name != "utils.py"
    if path.name == "__init__.py" or name.count(".") == 1:
        assert ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))), f"{name}: no docstring"

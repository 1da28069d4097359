"""The README is the newcomer's page: at most 250 lines, the two set-up commands first, every module
path it names real, and a Layout section that names every package with its docstring. The pages
under docs/ are held to the same paths, and every package has an API page (`make docs` builds them).

Paths are resolved from the source (files and ``ast``), not by importing: ``import planners`` alone
loads CasADi and Pinocchio, and this test stays well under two seconds. A package with a
module-level ``__getattr__`` (lazy exports: ``toolkit``, ``toolkit.viz``) exports the names of
its ``__all__``.
"""

from __future__ import annotations

import ast
import importlib
import re
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").rglob("*.md"))
MAX_LINES = 250
# A dotted name starting at a word boundary that is not itself part of a path or a longer name.
DOTTED = re.compile(r"(?<![\w./-])((?:toolkit|planners)(?:\.[A-Za-z_]\w*)+)")
# A file or folder path inside the packages, as prose names them (`toolkit/report/claims.json`).
SLASHED = re.compile(r"(?<![\w./-])((?:toolkit|planners)/[\w./-]*[\w/])")


def _module_file(dotted: str) -> Path | None:
    base = ROOT.joinpath(*dotted.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def _bound_names(body: list[ast.stmt]) -> set[str]:
    """Names a module or class body binds: definitions, assignments, imports."""
    names: set[str] = set()
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def _class_body(body: list[ast.stmt], name: str) -> list[ast.stmt] | None:
    for node in body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return node.body
    return None


def _resolves(dotted: str) -> bool:
    """``dotted`` names a module, or an attribute defined in one (a class's member included)."""
    parts = dotted.split(".")
    i = 1
    while i < len(parts) and _module_file(".".join(parts[: i + 1])) is not None:
        i += 1
    module, attrs = ".".join(parts[:i]), parts[i:]
    path = _module_file(module)
    if path is None:
        return False
    if not attrs or _defined_by_text(path, attrs):
        return True
    body = _tree(path).body  # the exact answer, for what the quick look does not find
    for depth, attr in enumerate(attrs):
        if attr in _bound_names(body):
            inner = _class_body(body, attr)
            if inner is None:
                return True  # a function, constant or imported name: its members are not checked
            body = inner
            continue
        if depth == 0 and "__getattr__" in _bound_names(body):
            return attr in _lazy_all(module, body)
        return False
    return True


def _defined_by_text(path: Path, attrs: list[str]) -> bool:
    """A quick look that spares most ``ast.parse`` calls: ``attrs[0]`` defined or assigned at
    column 0 (and ``attrs[1]`` at the class body's indent of four spaces)."""
    text = path.read_text(encoding="utf-8")
    name = re.escape(attrs[0])
    head = re.search(rf"^(?:(?:async\s+)?def|class)\s+{name}\b|^{name}\s*[:=]", text, re.M)
    if head is None or len(attrs) > 2:
        return False
    if len(attrs) == 1:
        return True
    body = re.match(r".*?\n(?=\S)|.*", text[head.end():], re.S)
    member = re.escape(attrs[1])
    return re.search(rf"^    (?:(?:async\s+)?def\s+{member}\b|{member}\s*[:=])", body.group(0), re.M) is not None


def _lazy_all(module: str, body: list[ast.stmt]) -> set[str]:
    """``__all__`` of a package that exports on first use: a literal, ``sorted(<dict literal>)``, or
    (any other expression) the imported package's own."""
    values = {t.id: node.value for node in body if isinstance(node, ast.Assign)
              for t in node.targets if isinstance(t, ast.Name)}
    value = values.get("__all__")
    if isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id == "sorted" \
            and len(value.args) == 1 and isinstance(value.args[0], ast.Name):
        value = values.get(value.args[0].id)
    try:
        return set(ast.literal_eval(value)) if value is not None else set()
    except ValueError:
        return set(importlib.import_module(module).__all__)


def _names(text: str) -> tuple[set[str], set[str]]:
    return set(DOTTED.findall(text)), set(SLASHED.findall(text))


def _layout(text: str) -> str:
    m = re.search(r"^## Layout\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    assert m, "README has no '## Layout' section"
    return m.group(1)


def _first_paragraph(path: Path) -> str:
    """A package docstring's first paragraph as the README writes it: one line, roles as code."""
    doc = ast.get_docstring(_tree(path)) or ""
    text = " ".join(doc.split("\n\n")[0].split())
    text = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


PACKAGES = sorted(p.parent for p in (ROOT / "toolkit").glob("*/__init__.py")) + [ROOT / "planners"]


def test_readme_is_short_and_starts_with_the_two_commands():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_LINES, f"README has {len(lines)} lines, at most {MAX_LINES}"
    body = [line for line in lines if line.strip()]
    assert body[0].startswith("# ")
    assert body[1].startswith("```"), "the first thing after the title is the set-up block"
    commands = [line.split("#")[0].strip() for line in body[2:4]]
    assert commands == ["make demo", "make test"], commands


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_module_path_a_page_names_exists(page):
    dotted, slashed = _names(page.read_text(encoding="utf-8"))
    if page == README:
        assert dotted, "the README names no module path: the pattern is broken"
    assert sorted(d for d in dotted if not _resolves(d)) == []
    assert sorted(s for s in slashed if not (ROOT / s).exists()) == []


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_parse_and_import_real_names(page):
    # The blocks are run by hand (the README's prints what it says); here: they are Python, and
    # what they import from the packages exists where they import it from.
    blocks = re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.M | re.S)
    missing = []
    for block in blocks:
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in ("toolkit", "planners"):
                missing += [f"{node.module}.{a.name}" for a in node.names if not _resolves(f"{node.module}.{a.name}")]
            elif isinstance(node, ast.Import):
                missing += [a.name for a in node.names
                            if a.name.split(".")[0] in ("toolkit", "planners") and not _resolves(a.name)]
    assert missing == []


def test_layout_names_every_package_with_its_docstring():
    layout = " ".join(_layout(README.read_text(encoding="utf-8")).split())
    for package in PACKAGES:
        folder = f"{package.relative_to(ROOT).as_posix()}/"
        assert f"`{folder}`" in layout, f"Layout does not name {folder}"
        summary = _first_paragraph(package / "__init__.py")
        assert summary and summary in layout, f"Layout lacks {folder}'s docstring: {summary!r}"


def test_resolution_rejects_what_does_not_exist():
    # The checks above could pass by accepting everything: they cannot.
    assert _resolves("toolkit.arm.model.ArmModel.from_subject")
    assert _resolves("toolkit.ArmModel") and _resolves("toolkit.viz.export_preview")
    assert _resolves("planners.run_experiment") and _resolves("toolkit.recordings.replay.replay")
    assert not _resolves("toolkit.model")  # the flat layout's path
    assert not _resolves("toolkit.arm.model.ArmModel.no_such_method")
    assert not _resolves("toolkit.NoSuchName") and not _resolves("planners.no_such_module")
    assert _names("`toolkit.arm.model`, `toolkit/report/claims.json`.") == (
        {"toolkit.arm.model"}, {"toolkit/report/claims.json"})


def test_every_package_has_an_api_page():
    # mkdocstrings renders each package with its submodules (show_submodules), so a new module
    # appears by itself; a new package needs its `::: name` line under docs/api/.
    directives = set(re.findall(r"^::: ([\w.]+)", "\n".join(
        p.read_text(encoding="utf-8") for p in (ROOT / "docs/api").glob("*.md")), re.M))
    packages = {package.relative_to(ROOT).as_posix().replace("/", ".") for package in PACKAGES}
    assert sorted(packages - directives) == []

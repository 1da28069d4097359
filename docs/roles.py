"""Griffe extension for `make docs`: the docstrings' reST roles (:mod:`x`, :class:`~a.B`, ...) as Markdown.

A role whose target is a public object of the loaded packages becomes a cross-reference
(``[`B`][a.B]``, resolved by mkdocs-autorefs to the object's API entry); any other target
(NumPy, Pinocchio, a private helper) becomes inline code. Targets are looked up as written, then
relative to the docstring's module and class, then through the module's imports, as Sphinx does.
Double backticks (reST literals) become single ones.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:mod|class|func|meth|attr|data|exc|obj|const):`(~?)\.?([\w.]+)(\(\))?`")
LITERAL = re.compile(r"(?<!`)``(?!`)")  # not the fences of a code block


def _public(path: str) -> bool:
    return not any(part.startswith("_") and not part.startswith("__") for part in path.split("."))


def _final(obj: griffe.Object | griffe.Alias) -> griffe.Object | None:
    try:
        return obj.final_target if isinstance(obj, griffe.Alias) else obj
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def _lookup(collection: griffe.ModulesCollection, path: str) -> griffe.Object | None:
    try:
        return _final(collection[path])
    except KeyError:
        return None


class RolesToMarkdown(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        collection = loader.modules_collection
        for obj in self._walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = self._rewrite(obj, obj.docstring.value, collection)

    def _walk(self, obj: griffe.Object):
        yield obj
        for member in obj.members.values():
            if not isinstance(member, griffe.Alias):
                yield from self._walk(member)

    def _resolve(self, obj: griffe.Object, target: str, collection: griffe.ModulesCollection) -> str | None:
        scopes = [obj] + [p for p in (obj.parent, obj.module) if p is not None]
        candidates = [target] + [f"{scope.path}.{target}" for scope in scopes]
        head, _, rest = target.partition(".")
        imported = obj.module.members.get(head)
        if isinstance(imported, griffe.Alias):
            candidates.append(imported.target_path + (f".{rest}" if rest else ""))
        for path in candidates:
            found = _lookup(collection, path)
            if found is not None:
                return found.path if _public(found.path) else None
        return None

    def _rewrite(self, obj: griffe.Object, text: str, collection: griffe.ModulesCollection) -> str:
        def role(m: re.Match) -> str:
            short, target, call = m.group(1), m.group(2), m.group(3) or ""
            shown = (target.rsplit(".", 1)[-1] if short else target) + call
            path = self._resolve(obj, target, collection)
            return f"[`{shown}`][{path}]" if path else f"`{shown}`"

        return LITERAL.sub("`", ROLE.sub(role, text))

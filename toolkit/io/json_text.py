"""Parsing the JSON files a user gives (userInfo.json, population models, claims): :func:`loads`.

``json.loads`` lets two kinds of input escape as Python's own errors rather than a
``json.JSONDecodeError``: arrays or objects nested deeper than the interpreter's recursion limit
(``RecursionError``) and integers longer than the interpreter's integer-conversion limit
(``ValueError`` telling the reader to call ``sys.set_int_max_str_digits()``). :func:`loads` turns
both into a :class:`JSONLimitError` whose text says what is wrong, for the caller to name the file.
"""

from __future__ import annotations

import json
import sys


class JSONLimitError(ValueError):
    """The text is JSON the toolkit does not read: nested too deeply, or an integer too long."""


def _parse_int(text: str) -> int:
    limit = sys.get_int_max_str_digits()
    digits = len(text.lstrip("-"))
    if limit and digits > limit:
        raise JSONLimitError(f"JSON holds an integer of {digits} digits; accepted: at most {limit} digits")
    return int(text)


def loads(text: str) -> object:
    """``json.loads(text)``; ``json.JSONDecodeError`` for malformed JSON, :class:`JSONLimitError`
    (a ``ValueError``) for nesting deeper than the recursion limit or an over-long integer."""
    try:
        return json.loads(text, parse_int=_parse_int)
    except RecursionError:
        raise JSONLimitError(f"JSON nested too deeply (arrays or objects more than about "
                             f"{sys.getrecursionlimit()} levels deep)") from None


__all__ = ["JSONLimitError", "loads"]

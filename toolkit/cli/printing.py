"""What the subcommands print about files: a path is user input (a file name may hold a newline
or an escape sequence), so every line naming one goes through :func:`one_line`."""

from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with its control characters (a newline or escape in a file name) written as
    backslash escapes: a message stays one line."""
    return "".join(c if c.isprintable() or c == " " else c.encode("unicode_escape").decode("ascii") for c in text)

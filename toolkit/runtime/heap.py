"""The garbage collector's view of a long command: freeze what lives to the end."""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

_PROGRAM = False  # True while synergy runs as the program (``synergy ...``), not as a Python call


@contextlib.contextmanager
def as_program(program: bool) -> Iterator[None]:
    """Mark the enclosed code as the ``synergy`` program itself (``program``) or a Python call."""
    global _PROGRAM
    previous, _PROGRAM = _PROGRAM, program
    try:
        yield
    finally:
        _PROGRAM = previous


def freeze_heap() -> None:
    """``gc.freeze()`` the objects made so far (modules, mostly, which live to the end), so that
    no garbage collection scans them again, in this process or in forked workers: it saves a
    tenth of the figures' time in ``analyze``. Only when synergy runs as the program: in a Python
    session (the tests) the garbage not yet collected would stay for ever."""
    if _PROGRAM:
        gc.freeze()

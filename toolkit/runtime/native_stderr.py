"""What native libraries write on the process's standard error while the toolkit calls them.

urdfdom (through Pinocchio) prints its parse errors itself, ``Error:   ...`` lines on file
descriptor 2, before Pinocchio raises its own one-line exception, or even when it goes on (a
``<visual>`` it cannot parse is dropped with two such lines). :func:`capture` redirects fd 2 to a
temporary file around such a call so that the caller can fold the text into its one-line
:class:`~toolkit.errors.ModelError`, or pass it on (:func:`pass_on`) when it is no error.

The redirection is process-wide (fd 2 is shared by every thread): captures are serialised by a
lock, fd 2 is restored in ``finally`` (an exception or a Ctrl-C inside the call included), and
whatever another thread writes meanwhile is captured too, so a caller passes on what it does not
fold; a process forked meanwhile starts with the real fd 2 and a free lock. Without a usable fd 2
or temporary folder the call runs uncaptured.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass

_LOCK = threading.RLock()
_saved: list[int] = []
"""The real fd 2 (duplicated) of each capture in progress, innermost last."""


def _after_fork_in_child() -> None:
    # A worker forked while another thread was capturing: its lock is free and its fd 2 the real one.
    global _LOCK
    _LOCK = threading.RLock()
    if _saved:
        try:
            os.dup2(_saved[0], 2)
        except OSError:
            pass
        _saved.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


@dataclass
class Captured:
    """The text written on fd 2 during a :func:`capture` (set when the block ends)."""

    text: str = ""

    @property
    def errors(self) -> list[str]:
        """urdfdom's ``Error:`` messages, each on one line, without their ``at line N in file``
        continuation, in order, each once."""
        out: list[str] = []
        for line in self.text.splitlines():
            m = re.match(r"\s*Error:\s*(.*\S)", line)
            if m and m.group(1) not in out:
                out.append(m.group(1))
        return out


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass


@contextlib.contextmanager
def capture() -> Iterator[Captured]:
    """Redirect fd 2 to a temporary file for the block; the yielded :class:`Captured` holds what
    was written once the block ends (normally or by an exception)."""
    captured = Captured()
    with _LOCK:
        _flush()
        try:
            saved = os.dup(2)
        except OSError:  # fd 2 closed: nothing to capture
            saved = None
        sink = None
        if saved is not None:
            try:
                sink = tempfile.TemporaryFile()
            except OSError:  # no writable temporary folder: run uncaptured
                os.close(saved)
                saved = None
        if saved is None or sink is None:
            yield captured
            return
        _saved.append(saved)
        try:
            os.dup2(sink.fileno(), 2)
            try:
                yield captured
            finally:
                _flush()
                os.dup2(saved, 2)
                sink.seek(0)
                captured.text = sink.read().decode("utf-8", "replace")
        finally:
            _saved.remove(saved)
            os.close(saved)
            sink.close()


def pass_on(captured: Captured) -> None:
    """Write the captured text to standard error, where it would have gone."""
    if captured.text:
        try:
            sys.stderr.write(captured.text)
            sys.stderr.flush()
        except (AttributeError, OSError, ValueError):
            pass


def one_line(text: str) -> str:
    """A native library's multi-line message on one line: Pinocchio/coal's ``From file:``,
    ``in function:`` and ``at line:`` lines and urdfdom's ``at line N in file`` dropped,
    ``message:`` and ``Error:`` prefixes removed, the rest joined by ``"; "``."""
    parts: list[str] = []
    for line in text.splitlines():
        line = line.strip()
        if not line or re.match(r"(From file|in function|at line):|at line \d+ in ", line):
            continue
        line = re.sub(r"^(message|Error):\s*", "", line)
        if line not in parts:
            parts.append(line)
    return "; ".join(parts)


__all__ = ["Captured", "capture", "one_line", "pass_on"]

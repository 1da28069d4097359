"""How the program stops on a signal: SIGINT (Ctrl-C), SIGTERM (``kill``, systemd, a cluster's
scheduler) and SIGHUP (a closed terminal) all end a command the same way.

The first of them raises :class:`Stopped` (a ``KeyboardInterrupt``, so every clean-up written for
Ctrl-C runs: pool workers ended, staged outputs removed, the cache saved). A second one, while that
clean-up runs, ends the program at once (:func:`stop_now`): its worker processes are killed, the
staging folders still registered here (:func:`register_staging`, :func:`register_staging_root`)
removed, and it exits with 128 + the signal's number. Folders named by :func:`staging_prefix`
carry the pid of the run that made them, so a later run can tell a stale one (its process gone)
from a concurrent run's (:func:`stale_stagings`)."""

from __future__ import annotations

import contextlib
import glob
import multiprocessing
import os
import re
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
"""The signals that stop a command (SIGHUP does not exist on Windows)."""


class Stopped(KeyboardInterrupt):
    """The program was asked to stop by the signal ``signum``; a ``KeyboardInterrupt`` so that the
    clean-up written for Ctrl-C runs for SIGTERM and SIGHUP too."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def exit_status(signum: int) -> int:
    """128 + ``signum``, what a shell reports for a program ended by that signal (130 SIGINT,
    143 SIGTERM, 129 SIGHUP)."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:  # pragma: no cover
        return f"signal {signum}"


_STAGING: set[Path] = set()
_STAGING_ROOTS: set[tuple[Path, str]] = set()
_state = {"stopping": False, "program": False, "label": "synergy"}


def register_staging(folder: Path) -> None:
    """``folder`` is removed if the program is stopped at once (:func:`stop_now`)."""
    _STAGING.add(Path(folder))


def unregister_staging(folder: Path) -> None:
    _STAGING.discard(Path(folder))


def register_staging_root(folder: Path, prefix: str) -> None:
    """This process's folders ``folder/<prefix><pid>-*`` (:func:`staging_prefix`), made by code that
    does not register them itself, are removed if the program is stopped at once."""
    _STAGING_ROOTS.add((Path(folder), prefix))


def staging_prefix(prefix: str) -> str:
    """``prefix`` followed by this process's pid, for ``tempfile.mkdtemp``: ``.synergy-staging-`` ->
    ``.synergy-staging-1234-`` (then mkdtemp's random letters)."""
    return f"{prefix}{os.getpid()}-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def stale_stagings(folder: Path, prefix: str) -> list[tuple[Path, int]]:
    """The folders ``prefix<pid>-*`` in ``folder`` whose process ``pid`` has ended, with the pid:
    left by a run that was killed (SIGKILL, a power cut) or stopped at once. A folder whose pid is
    alive belongs to a concurrent run (or, rarely, to a reused pid) and is not listed."""
    pattern = re.compile(re.escape(prefix) + r"(\d+)-")
    found = []
    try:
        entries = sorted(folder.iterdir())
    except OSError:
        return []
    for entry in entries:
        m = pattern.match(entry.name)
        if m and entry.is_dir() and not entry.is_symlink() and int(m.group(1)) != os.getpid() \
                and not _alive(int(m.group(1))):
            found.append((entry, int(m.group(1))))
    return found


def _children() -> set[int]:
    """This process's child processes: pool workers, a viewer's server."""
    pids: set[int] = set()
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{os.getpid()}/task").iterdir():
            with contextlib.suppress(OSError):
                pids.update(int(c) for c in (task / "children").read_text().split())
    with contextlib.suppress(Exception):  # not Linux: the multiprocessing children at least
        pids.update(p.pid for p in multiprocessing.active_children() if p.pid is not None)
    return pids


def stop_now(signum: int) -> None:
    """End the program at once: kill its child processes, remove the registered staging
    folders, write one line to stderr and exit with :func:`exit_status`."""
    for pid in _children():
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    for root, prefix in list(_STAGING_ROOTS):
        with contextlib.suppress(OSError):
            _STAGING.update(root.glob(glob.escape(staging_prefix(prefix)) + "*"))
    for folder in list(_STAGING):
        shutil.rmtree(folder, ignore_errors=True)
    line = f"{_state['label']}: {signal_name(signum)} again: stopped at once\n"
    with contextlib.suppress(OSError):
        os.write(2, line.encode("ascii", "backslashreplace"))
    os._exit(exit_status(signum))


def _on_signal(signum, frame) -> None:
    if _state["stopping"]:
        stop_now(signum)
    _state["stopping"] = True
    raise Stopped(signum)


def _on_signal_in_call(signum, frame) -> None:
    # Inside a Python caller (not the program), whose process is not to be ended: later signals
    # are ignored so that the clean-up the first one started runs to the end.
    if _state["stopping"]:
        return
    _state["stopping"] = True
    raise Stopped(signum)


def held_signal(signum: int, caught: list[int]) -> None:
    """A stop signal that arrived while signals are held (``toolkit.runtime.executor.sigint_held``):
    the first is noted in ``caught`` for the end of the block; a second, or one during a stop's
    clean-up, ends the program at once (:func:`stop_now`) if this is the program, else is ignored."""
    if caught or _state["stopping"]:
        if _state["program"]:
            stop_now(signum)
        return
    caught.append(signum)


def is_program() -> bool:
    """Whether :func:`stop_on_signals` runs for the program itself (``synergy``), which exits
    once a stop's clean-up is done."""
    return bool(_state["program"])


@contextlib.contextmanager
def interrupting() -> Iterator[None]:
    """A stop signal interrupts the block at once, even inside a C extension's initialisation (an
    import of a few seconds on a loaded machine): whatever the block then raises (the
    ``ImportError`` of an interrupted initialisation) becomes :class:`Stopped`, and a signal that
    a library swallowed (an optional import guarded by ``except BaseException``) raises it when
    the block ends. For the program only, which exits after the clean-up: a module left half
    initialised is never used again. Elsewhere (another thread, no handler of ours) the block
    runs unguarded."""
    seen: list[int] = []
    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS} if in_main else {}
    if not in_main or not all(callable(h) for h in previous.values()):
        yield
        return

    def noting(signum, frame) -> None:
        seen.append(signum)
        handler = previous[signal.Signals(signum)]
        if callable(handler):  # checked above; ours: raises Stopped, or ends at once
            handler(signum, frame)

    try:
        for s in STOP_SIGNALS:
            signal.signal(s, noting)
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
    except BaseException as exc:
        if seen and not isinstance(exc, Stopped):
            raise Stopped(seen[0]) from exc
        raise
    if seen:
        raise Stopped(seen[0])


def set_label(label: str) -> None:
    """The start of :func:`stop_now`'s line, e.g. ``synergy simulate``."""
    _state["label"] = label


@contextlib.contextmanager
def stop_on_signals(program: bool) -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Stopped` in the block (main thread only; else
    nothing changes). ``program``: this is the program itself, and a second signal ends it at
    once; else (a call from Python) later signals are ignored. The previous handlers come back
    when the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    handler = _on_signal if program else _on_signal_in_call
    _state.update(stopping=False, program=program)
    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        if program and _state["stopping"]:
            # The program is ending on a signal: one more, during the interpreter's exit, still ends
            # it at once with 128 + signum (the default action would report it killed instead).
            for s in STOP_SIGNALS:
                signal.signal(s, lambda signum, frame: stop_now(signum))
        else:
            for s, h in previous.items():
                signal.signal(s, h)
            _state.update(stopping=False, program=False)

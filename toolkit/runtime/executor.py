"""Running independent tasks on a ``concurrent.futures.Executor``: the local process pool by
default, or any executor the caller brings (a Dask ``distributed`` client's
``client.get_executor()``, a Ray or MPI pool, a ``ThreadPoolExecutor``).

:func:`map_tasks` applies a picklable top-level function to items in chunks and returns the
results in item order, so the result never depends on the executor, the number of workers or
the order in which chunks finish. On an interrupt (Ctrl-C, SIGTERM, SIGHUP) or any error it cancels the chunks
not yet started and, for the pool it made itself, terminates the worker processes at once
instead of waiting for their running chunks; the results that did finish have already been
handed to ``on_result``, so a caller can keep them (the analysis cache does).
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from typing import Any, Literal, overload

from toolkit.errors import SynergyInputError
from toolkit.runtime.stop_signals import STOP_SIGNALS, held_signal, interrupting, is_program


def default_workers() -> int:
    """Worker processes of the default local pool: 2, or the number of CPUs if fewer."""
    return min(2, os.cpu_count() or 1)


def forked_workers(workers: int | None = None) -> int:
    """``workers`` (None: :func:`default_workers`) if the local pool forks its processes (Linux up
    to Python 3.13), else 1: for work that is only worth sending to processes that start with this
    one's modules imported (statistics, figures); a spawned process would import them again first
    (seconds)."""
    if multiprocessing.get_start_method() != "fork":
        return 1
    return default_workers() if workers is None else workers


def check_workers(workers, field: str = "workers") -> int:
    """``workers`` as an int >= 1, else ``SynergyInputError`` naming ``field``."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SynergyInputError(f"{field}: expected an integer >= 1, got {workers!r}")
    return workers


def check_executor(executor, field: str = "executor") -> Executor | None:
    """``executor`` if it is None or a ``concurrent.futures.Executor``, else ``SynergyInputError``."""
    if executor is not None and not isinstance(executor, Executor):
        raise SynergyInputError(f"{field}: expected a concurrent.futures.Executor (e.g. a Dask client's "
                                f"get_executor()), got {type(executor).__name__}")
    return executor


_LOCAL_WORKER = False


def in_local_pool() -> bool:
    """Whether this process is a worker of :func:`local_pool` (a process the toolkit made and
    ends, which may tune process-wide settings for its work; a remote or caller's one may not)."""
    return _LOCAL_WORKER


def _init_worker(parent: int) -> None:
    global _LOCAL_WORKER
    _LOCAL_WORKER = True  # in_local_pool()
    # Ctrl-C, and a SIGTERM or SIGHUP sent to the whole process group, reach the workers too; the
    # parent alone handles them (and kills the workers), so no worker prints a KeyboardInterrupt
    # traceback of its own nor dies first, which would fail the pool instead of stopping it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Not the parent's handlers, inherited through the fork. Tied to the parent, a worker cannot be
    # left behind as an orphan, and ignores the group's signals too; else they end it.
    tied = _die_with(parent)
    for s in STOP_SIGNALS:
        if s != signal.SIGINT:
            signal.signal(s, signal.SIG_IGN if tied else signal.SIG_DFL)


def _die_with(parent: int) -> bool:
    """Have the kernel kill this worker when its parent ``parent`` ends (Linux ``PR_SET_PDEATHSIG``),
    even by SIGKILL; whether that could be arranged (``parent`` 0: not the worker's parent process)."""
    if not parent or not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        if ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL)) != 0:  # 1: PR_SET_PDEATHSIG
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != parent:  # the parent ended before the request
        os._exit(1)
    return True


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """SIGINT, and the other signals that stop a command (SIGTERM, SIGHUP:
    :data:`~toolkit.runtime.stop_signals.STOP_SIGNALS`), held back in the main thread for the
    block: while a local pool forks its workers (on its first submit), or a module with C
    extensions is imported. A Ctrl-C handled during a fork runs its KeyboardInterrupt inside
    Python's at-fork callbacks (logging's lock release), which swallow it, and the command would
    run on to the end; during an extension's initialisation it becomes an ImportError
    ("initialization failed", matplotlib's _image); and a set of renames (:mod:`toolkit.io.atomic`)
    is never left half done. The block's handler only notes the first signal, which is handed to
    the previous handler when the block ends, in ordinary code that cleans up; a second one ends
    the program at once (:func:`toolkit.runtime.stop_signals.held_signal`), not after an import
    that a loaded machine makes last seconds."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: held_signal(signum, caught)) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if caught:
            handler = previous[signal.Signals(caught[0])]
            if callable(handler):  # e.g. the handler raising KeyboardInterrupt
                handler(caught[0], None)
            elif handler == signal.SIG_DFL:  # what the signal would have done: end the process
                signal.raise_signal(caught[0])


def import_guard() -> contextlib.AbstractContextManager[None]:
    """What guards an import of modules with C extensions against a stop signal: in the program
    (``synergy``), which exits after the clean-up, the signal interrupts the import at once
    (:func:`~toolkit.runtime.stop_signals.interrupting`); in a Python caller, whose process goes on
    with those modules, it waits for the import's end (:func:`sigint_held`)."""
    return interrupting() if is_program() else sigint_held()


def local_pool(workers: int) -> ProcessPoolExecutor:
    """The default local process pool: ``workers`` processes that leave Ctrl-C (and SIGTERM,
    SIGHUP) to the parent, and end with it."""
    # A forkserver's workers are its children, not this process's: they cannot be tied to it.
    parent = os.getpid() if multiprocessing.get_start_method() != "forkserver" else 0
    return ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(parent,))


def terminate(pool: ProcessPoolExecutor) -> None:
    """Cancel what a local pool has not started and end its worker processes now."""
    # shutdown() drops these references: take them first.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    results = getattr(pool, "_result_queue", None)
    manager = getattr(pool, "_executor_manager_thread", None)
    for p in processes:
        if p.is_alive():
            p.kill()  # not terminate(): a worker ignores SIGTERM, which is for the parent
    for p in processes:
        p.join(timeout=1.0)
    # A worker ended while sending a result leaves half a message in the result pipe, and the
    # pool's manager thread would wait for the rest for ever (and the interpreter for it at
    # exit). With the workers gone, closing this process's copy of the pipe's write end leaves
    # no writer: the thread reads end-of-file, marks the pool broken, cleans up and exits.
    writer = getattr(results, "_writer", None)
    if writer is not None:
        try:
            writer.close()
        except OSError:  # pragma: no cover
            pass
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(timeout=1.0)


def _apply(fn: Callable, chunk: Sequence) -> list:
    return [fn(x) for x in chunk]


@overload
def map_tasks(fn: Callable, items: Iterable, executor: Executor | None = None, workers: int | None = None,
              chunksize: int | None = None, on_result: Callable[[int, Any], None] | None = None,
              min_parallel: int = 2, keep: Literal[True] = True) -> list: ...


@overload
def map_tasks(fn: Callable, items: Iterable, executor: Executor | None = None, workers: int | None = None,
              chunksize: int | None = None, on_result: Callable[[int, Any], None] | None = None,
              min_parallel: int = 2, *, keep: bool) -> list | None: ...


def map_tasks(fn: Callable, items: Iterable, executor: Executor | None = None, workers: int | None = None,
              chunksize: int | None = None, on_result: Callable[[int, Any], None] | None = None,
              min_parallel: int = 2, keep: bool = True) -> list | None:
    """``[fn(x) for x in items]``, computed on ``executor`` in chunks of ``chunksize`` items.

    ``executor=None``: a local process pool of ``workers`` processes (default
    :func:`default_workers`), made and ended here; with one worker or fewer than
    ``min_parallel`` items the work runs in this process. ``fn`` and the items must be picklable
    for a process or remote executor. ``on_result(index, result)`` is called in this process as
    each result arrives (in completion order). ``keep=False``: the results go to ``on_result``
    only and are dropped after it, and ``None`` is returned (a sweep whose results would not fit
    in memory writes them out as they come). Exceptions raised by ``fn`` propagate, after the
    remaining chunks are cancelled.
    """
    items = list(items)
    check_executor(executor)
    if executor is None:
        n_slots = check_workers(default_workers() if workers is None else workers)
        if n_slots == 1 or len(items) < max(min_parallel, 2):
            here: list = []
            for k, x in enumerate(items):
                r = fn(x)
                if keep:
                    here.append(r)
                if on_result is not None:
                    on_result(k, r)
                del r
            return here if keep else None
    else:
        n_slots = workers if workers is not None else default_workers()
    if chunksize is None:
        chunksize = max(1, len(items) // (n_slots * 8))
    chunksize = check_workers(chunksize, "chunksize")
    starts = range(0, len(items), chunksize)
    local: ProcessPoolExecutor | None = None  # the pool made (and ended) here
    pool: Executor
    if executor is None:
        pool = local = local_pool(min(n_slots, len(starts)))
    else:
        pool = executor
    out: list | None = [None] * len(items) if keep else None
    futures = {}
    try:
        task = functools.partial(_apply, fn)
        with sigint_held() if local is not None else contextlib.nullcontext():
            for s in starts:
                futures[pool.submit(task, items[s:s + chunksize])] = s
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=futures.__getitem__):
                s = futures[fut]
                for k, r in enumerate(fut.result()):
                    if out is not None:
                        out[s + k] = r
                    if on_result is not None:
                        on_result(s + k, r)
                if out is None:  # the future holds the chunk's results: let it go
                    del futures[fut]
    except BaseException as exc:
        if local is not None:
            terminate(local)  # cancels the rest itself (cancelling here would race its manager thread)
        elif not isinstance(exc, Exception) or not any(f.done() and f.exception() is exc for f in futures):
            # Interrupted (or failed here): the tasks not yet started are not needed. A task that
            # failed on the executor is left alone: its siblings fail the same way, and a Dask
            # executor logs an error for each future cancelled under it as its failure arrives.
            for fut in futures:
                fut.cancel()
        raise
    if local is not None:
        local.shutdown(wait=True)
    return out

"""How the toolkit runs: process pools and Dask clients, signal handling, native stderr, the heap.

Owns :mod:`~toolkit.runtime.executor` (``map_tasks``, ``sigint_held``), :mod:`~toolkit.runtime.stop_signals`
(SIGINT, SIGTERM and SIGHUP end a command alike; a second signal at once; pid-named staging
folders), :mod:`~toolkit.runtime.native_stderr` (C++ libraries' stderr folded into one error line)
and :mod:`~toolkit.runtime.heap`.

May import: :mod:`toolkit.errors` only; every stage above may use it.
"""

"""Timing shared by the benchmarks: the best of a few runs, which is the least disturbed by the
other work on a loaded 2-core machine."""

from __future__ import annotations

import time


def best_time(fn, number: int, repeat: int = 5) -> float:
    """Best time per call of ``fn`` over ``repeat`` runs of ``number`` calls, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best

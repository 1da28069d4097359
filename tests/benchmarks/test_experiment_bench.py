"""Benchmark: the full simulated protocol, 15 subjects x 4 modalities x 4 targets x 30 iterations
(7,200 reaches), on 2 processes. Target: <= 20 s, i.e. <= 2.8 ms wall time per reach, or
<= 5.6 ms of one process's time per reach. The CPU time the worker processes used is printed
too: on a machine shared with other work it says what two free cores would take."""

from __future__ import annotations

import resource
import time

import numpy as np

from planners.experiment import run_experiment
from planners.subjects import sample_subjects
from tests.benchmarks.timing import jacobian_call_us, python_reference


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def test_full_protocol_time():
    subjects = sample_subjects(15, np.random.default_rng(0))
    cpu0 = _children_cpu()
    start = time.perf_counter()
    trials = run_experiment(subjects, "all", "all", 30, seed=0, processes=2)
    elapsed = time.perf_counter() - start
    cpu = _children_cpu() - cpu0  # the pool's workers, reaped when it closed
    n = len(trials)
    assert n == 15 * 4 * 4 * 30
    print(f"\nfull protocol ({n} reaches, 2 processes): {elapsed:.1f} s   (target <= 20 s) "
          f"{'ok' if elapsed <= 20 else 'MISSED'}")
    print(f"per reach (wall, 2 processes): {elapsed / n * 1e3:.2f} ms   (target <= 2.8 ms)")
    ref = jacobian_call_us()
    print(f"CPU time of the 2 workers: {cpu:.1f} s, i.e. {cpu / 2:.1f} s on 2 free cores   (target <= 20 s) "
          f"{'ok' if cpu / 2 <= 20 else 'MISSED'}; {cpu / n * 1e6 / ref:.0f} computeFrameJacobian calls "
          f"({ref:.2f} us) of CPU per reach")
    py_ref = python_reference()
    print(f"  {elapsed / py_ref:.1f} x and {cpu / py_ref:.1f} x (CPU) a pure-Python reference workload of "
          f"{py_ref:.2f} s (the reaches are mostly interpreted Python)")


def test_single_reach_time():
    subjects = sample_subjects(1, np.random.default_rng(1))
    run_experiment(subjects, "far", "ts", 1, seed=0)  # warm-up (imports, model build)
    for modality in ("AB", "TS", "JS", "EP"):
        start = time.process_time()
        trials = run_experiment(subjects, "all", modality, 10, seed=1)
        elapsed = (time.process_time() - start) / len(trials)
        print(
            f"\n{modality} reach incl. trial conversion, 1 process (CPU time): {elapsed * 1e3:.2f} ms"
            "   (target <= 5.6 ms)"
        )

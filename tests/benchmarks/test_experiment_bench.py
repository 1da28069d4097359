"""Benchmark: the full simulated protocol, 15 subjects x 4 modalities x 4 targets x 30 iterations
(7,200 reaches), on 2 processes. Target: <= 60 s, i.e. <= 8.3 ms wall time per reach, or
<= 16.7 ms of one process's time per reach."""

from __future__ import annotations

import time

import numpy as np

from planners.experiment import run_experiment, sample_subjects


def test_full_protocol_time():
    subjects = sample_subjects(15, np.random.default_rng(0))
    start = time.perf_counter()
    trials = run_experiment(subjects, "all", "all", 30, seed=0, processes=2)
    elapsed = time.perf_counter() - start
    n = len(trials)
    assert n == 15 * 4 * 4 * 30
    print(f"\nfull protocol ({n} reaches, 2 processes): {elapsed:.1f} s   (target <= 60 s)")
    print(f"per reach (wall, 2 processes): {elapsed / n * 1e3:.2f} ms   (target <= 8.3 ms)")
    print(f"per reach (process time, 2 x wall / n): {2 * elapsed / n * 1e3:.2f} ms   (target <= 16.7 ms)")


def test_single_reach_time():
    subjects = sample_subjects(1, np.random.default_rng(1))
    run_experiment(subjects, "far", "ts", 1, seed=0)  # warm-up (imports, model build)
    for modality in ("AB", "TS", "JS", "EP"):
        start = time.perf_counter()
        trials = run_experiment(subjects, "all", modality, 10, seed=1)
        elapsed = (time.perf_counter() - start) / len(trials)
        print(
            f"\n{modality} reach incl. trial conversion, 1 process: {elapsed * 1e3:.2f} ms"
            "   (target <= 16.7 ms)"
        )

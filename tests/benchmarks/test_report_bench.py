"""``synergy analyze`` and ``synergy report`` on a synthetic data set the size of the published one
(7,680 logs, ``synthetic_dataset.py``), as a user runs them: a fresh process each, 2 workers.

Targets on 2 cores: ``analyze`` cold <= 8 s (issue 13); ``report`` cold <= 20 s and rerun from its
cache <= 5 s (issue 24: its figures are 300-dpi PNG, PDF and SVG files). The machine the
benchmarks run on is shared, so each line also gives the CPU time of the command (its own and its
workers'), the load average, and the ratio of the wall time to a fixed numpy reference workload
timed in the same run (``reference``), so runs on a loaded machine can be compared.

Set ``SYNERGY_BENCH_DATA=/some/folder`` to keep the generated data set between runs (it takes a
few minutes to write).
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.benchmarks.synthetic_dataset import write_dataset
from tests.benchmarks.timing import python_reference

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    given = os.environ.get("SYNERGY_BENCH_DATA")
    root = Path(given) if given else tmp_path_factory.mktemp("bench") / "synthetic"
    if not (root / "Raw").is_dir():
        write_dataset(root)
    return root


def reference() -> float:
    """Wall time of a fixed single-threaded numpy workload (FFTs and sorts, about 1 s on an idle core;
    no BLAS, whose threads make a loaded machine look slower than it is)."""
    rng = np.random.default_rng(0)
    data = rng.normal(size=1 << 16)
    start = time.perf_counter()
    for _ in range(1200):
        np.fft.rfft(data)
        np.sort(data)
        np.cumsum(data)
    return time.perf_counter() - start


def run(*args: str) -> tuple[float, float]:
    """(wall, CPU seconds of the process and its workers) of ``python -m toolkit.cli ARGS``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "toolkit.cli", *args], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def line(label: str, wall: float, cpu: float, ref: float, target: float) -> str:
    verdict = "ok" if wall <= target else "MISSED"
    return (f"{label:<34} {wall:6.1f} s wall (target <= {target:g} s) {verdict:<6}  CPU {cpu:6.1f} s  "
            f"{wall / ref:5.1f} x reference  load {os.getloadavg()[0]:.1f}")


def test_analyze_and_report_speed(dataset, tmp_path):
    n = len(list(dataset.glob("Raw/*/Data/*/Motion/session_*/i_*.csv")))
    ref = reference()
    analyzed = run("analyze", str(dataset), "-o", str(tmp_path / "analyze"), "--no-cache")
    cold = run("report", str(dataset), "-o", str(tmp_path / "report"))
    cached = run("report", str(dataset), "-o", str(tmp_path / "report"), "--force")
    shutil.rmtree(tmp_path / "report" / ".cache" / "figures")
    tables_cached = run("report", str(dataset), "-o", str(tmp_path / "report"), "--force")
    print()
    print(f"{n} logs; reference workload {ref:.2f} s")
    print(line("synergy analyze, cold", *analyzed, ref, 8))
    print(line("synergy report, cold", *cold, ref, 20))
    print(line("synergy report, from its cache", *cached, ref, 5))
    print(line("  (trial cache only, figures drawn)", *tables_cached, ref, 20))


def test_analyze_speed(dataset, tmp_path):
    """``synergy analyze`` cold alone (``-k analyze_speed``): the reference is timed before and after
    and averaged, as the load of a shared machine changes within a minute. The reference takes
    about 1 s on an idle core, so ``x reference`` is about the idle wall time in seconds."""
    n = len(list(dataset.glob("Raw/*/*/*/Motion/session_*/i_*.csv")))
    before, py_before = reference(), python_reference()
    wall, cpu = run("analyze", str(dataset), "-o", str(tmp_path / "analyze"), "--no-cache")
    ref, py_ref = (before + reference()) / 2, (py_before + python_reference()) / 2
    print()
    print(f"{n} logs; reference workload {before:.2f} s before, {ref:.2f} s mean; pure-Python reference "
          f"{py_ref:.2f} s mean")
    print(line("synergy analyze, cold", wall, cpu, ref, 8))
    print(f"{'':<34} {wall / py_ref:.1f} x the pure-Python reference")
    print(f"{'':<34} CPU per log {1e3 * cpu / n:.2f} ms ({cpu / ref:.1f} x reference)")

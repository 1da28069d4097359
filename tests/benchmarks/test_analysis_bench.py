"""Analysis throughput on a tree the size of the published data set, and the cache speed-up.

Published layout: 16 subjects x 4 modalities x 3 sessions x 40 trials = 7,680 logs. The tree is
built from the 160 real S1 logs of ../shared (hard links, or copies where links fail), each
subject/session getting every S1 file of its modality; one trial per subject, modality and
session (2.5 %) is a copy with hand x perturbed by 2 mm noise, so that the data are not all
identical. Run with ``make bench``.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from tests.conftest import require_shared
from toolkit.analysis.dataset import analyze
from toolkit.analysis.stats import glm_tests

SUBJECTS, SESSIONS, TRIALS = 16, 3, 40


def shared_root() -> Path:
    return require_shared("data", "vrproep")


def build_tree(root: Path) -> int:
    rng = np.random.default_rng(0)
    src = shared_root() / "Raw" / "S1"
    n = 0
    for s in range(1, SUBJECTS + 1):
        subject = root / "Raw" / f"S{s}"
        subject.mkdir(parents=True)
        shutil.copy(src / "userInfo.json", subject / "userInfo.json")
        for folder in ("Able", "EMG", "Jac", "Lin"):
            files = sorted((src / "Data" / folder / "Motion" / "session_3").glob("i_*.csv"))
            for session in range(1, SESSIONS + 1):
                out = subject / "Data" / folder / "Motion" / f"session_{session}"
                out.mkdir(parents=True)
                for i, f in enumerate(files[:TRIALS], start=1):
                    dst = out / f"i_{i}.csv"
                    if i == (s + session) % TRIALS + 1:  # one perturbed copy per block
                        lines = f.read_text().splitlines()
                        header = lines[0].split(",")
                        k = header.index("xHand")
                        rows = []
                        for line in lines[1:]:
                            cells = line.split(",")
                            cells[k] = repr(float(cells[k]) + rng.normal(0, 0.002))
                            rows.append(",".join(cells))
                        dst.write_text("\n".join([lines[0], *rows]) + "\n")
                    else:
                        try:
                            os.link(f, dst)
                        except OSError:
                            shutil.copyfile(f, dst)
                    n += 1
    return n


def test_analysis_throughput_and_cache_speedup(tmp_path):
    root = tmp_path / "published"
    n = build_tree(root)
    cache = tmp_path / "cache"

    t0 = time.perf_counter()
    first = analyze(root, cache_dir=cache, workers=2)
    t_first = time.perf_counter() - t0
    assert len(first.trials) == n

    t0 = time.perf_counter()
    second = analyze(root, cache_dir=cache, workers=2)
    t_cached = time.perf_counter() - t0
    assert second.cache_hits == n

    t0 = time.perf_counter()
    stats = glm_tests(first.trials, first.summary)
    t_stats = time.perf_counter() - t0

    rate = n / t_first
    speedup = t_first / t_cached
    print()
    print(f"analysis, {n} trials, 2 processes, no cache: {rate:7.0f} trials/s   (target >= 200 trials/s)"
          f"  [{t_first:.2f} s] {'ok' if rate >= 200 else 'MISSED'}")
    print(f"cached re-run speed-up:                      {speedup:7.1f} x         (target >= 10 x)"
          f"  [{t_cached:.2f} s] {'ok' if speedup >= 10 else 'MISSED'}")
    print(f"statistics, {len(stats)} rows (16 subjects):       {t_stats:7.2f} s         (no target)")

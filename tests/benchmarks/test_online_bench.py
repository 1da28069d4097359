"""``synergy online`` latency on loopback (run by ``make bench``): input push to output pull at
90 Hz and 1 kHz, beside a bare pylsl push-to-pull and the interface step's own cost, all measured
in one run inside a loopback-only network namespace (tests/benchmarks/online_latency.py).
``SYNERGY_BENCH_ONLINE_S`` sets the seconds per rate (default 5; the issue's figure is 60)."""

from __future__ import annotations

import os

from tests.lsl_netns import run_module


def test_online_latency_at_90_hz_and_1_khz():
    seconds = float(os.environ.get("SYNERGY_BENCH_ONLINE_S", "5"))
    r = run_module("tests.benchmarks.online_latency", repr(seconds), timeout=120 + 4 * seconds, echo=True)
    for key in ("90Hz", "1000Hz"):
        assert r[key]["online_rc"] == 0 and r[key]["stepped"] > 0, r[key]  # figures, not targets, beyond that

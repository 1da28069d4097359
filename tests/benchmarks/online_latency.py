"""Latency of ``synergy online`` on loopback, run by test_online_bench.py inside a loopback-only
network namespace (``python -m tests.benchmarks.online_latency SECONDS``).

At 90 Hz and at 1 kHz, for ``SECONDS`` each: sensors (the TS log's rows, over and over, the
button pressed once) pushed with ``pylsl.local_clock()`` as timestamp, ``synergy online`` in its
own process, and a reader of its output stream in a thread here: latency = the reader's clock at
the pull minus the output sample's timestamp (the input's). Beside it, in the same run, a bare
pylsl outlet -> inlet push-to-pull at the same rate with the same reader, and the interface
step's own cost. Prints a line per figure and one JSON object last.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import numpy as np

from tests.online_scenarios import ENV, LOG, USER, Output, synergy
from toolkit.streams import layout, lsl


def _latency(output: Output) -> tuple[list[float], int]:
    """Push-to-pull latencies (s) of the samples not held, and how many were held (of the samples
    read so far: the reader thread goes on appending)."""
    samples = output.samples[:]
    held = [len(x) > 6 and x[4] == 1.0 for x in samples]
    return [x[-1] - x[-2] for x, h in zip(samples, held, strict=True) if not h], sum(held)


def _paced(pylsl, push, rate: float, seconds: float) -> int:
    clock, period = pylsl.local_clock, 1.0 / rate
    n = int(seconds * rate)
    start = clock() + 0.05
    for k in range(n):
        delay = start + k * period - clock()
        if delay > 0:
            time.sleep(delay)
        push(k, clock())
    return n


def bare(pylsl, rate: float, seconds: float) -> tuple[list[float], int]:
    info = pylsl.StreamInfo("bench-bare", "Mocap", 35, rate, pylsl.cf_double64, f"bench-bare-{rate:g}")
    outlets = [pylsl.StreamOutlet(info)]
    reader = Output(pylsl, "bench-bare")
    row = [0.1] * 35
    n = _paced(pylsl, lambda k, now: outlets[0].push_sample(row, now), rate, seconds)
    time.sleep(0.5)
    outlets.clear()
    reader.thread.join(5.0)
    return _latency(reader)[0], n


def online(pylsl, rate: float, seconds: float) -> tuple[list[float], int, int, str]:
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.vrproep import read_trial

    cols = layout.columns(read_trial(LOG, subject=read_subject(USER)))
    cols[layout.BUTTON][:] = 0.0
    cols[layout.BUTTON][5] = 1.0  # on from sample 5, for good
    plan = layout.streams("TS")
    outlets, rows = [], []
    for suffix, kind, channels in plan:
        info = pylsl.StreamInfo(f"B-{suffix}", kind, len(channels), rate, pylsl.cf_double64, f"bench-{suffix}")
        lsl.describe(info, channels, [layout.unit(c) for c in channels])
        outlets.append(pylsl.StreamOutlet(info))
        rows.append([list(r) for r in zip(*(cols[c].tolist() for c in channels), strict=True)])
    t = cols["t"]
    m = len(t)
    proc = subprocess.Popen(synergy("online", "--interface", "ts", "--user", USER, "--in", "B", "--out", "bench-out"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    end = time.monotonic() + 30
    while not all(o.have_consumers() for o in outlets) and time.monotonic() < end:
        time.sleep(0.01)
    reader = Output(pylsl, "bench-out")
    time.sleep(0.2)

    def push(k: int, now: float) -> None:
        j = k % m
        for outlet, block in zip(outlets, rows, strict=True):
            outlet.push_sample(block[j], now)

    n = _paced(pylsl, push, rate, seconds)
    end = time.monotonic() + 60  # let a loop that fell behind catch up before the inputs close
    while len(_latency(reader)[0]) < n and time.monotonic() < end:
        time.sleep(0.05)
    while outlets:
        outlets.pop()
    _, err = proc.communicate(timeout=60)
    reader.thread.join(5.0)
    latency, held = _latency(reader)
    return latency, n, held, err + f"\n(exit status {proc.returncode})"


def step_us() -> float:
    from tests.benchmarks.timing import min_time
    from toolkit.arm.prosthesis import VRPROEP_ELBOW
    from toolkit.recordings.subject_files import read_subject
    from toolkit.synergy.interfaces import Measurement, TaskSpaceSynergy

    iface = TaskSpaceSynergy(read_subject(USER), VRPROEP_ELBOW, 1 / 90)
    iface.reset(1.2, enabled=True, alpha=-0.6)
    m = Measurement(q_s=-0.9, qd_s=0.2, q_e=1.2)

    def call() -> None:
        iface.step(m)
        iface.reference = 1.2

    return min_time(call) * 1e6


def _quantiles(latency: list[float]) -> tuple[float, float]:
    """Median and 99th percentile, us."""
    return float(np.median(latency)) * 1e6, float(np.percentile(latency, 99)) * 1e6


def main(seconds: float) -> dict:
    pylsl = lsl.load("machine")
    out: dict = {"seconds": seconds, "step_us": step_us()}
    print(f"interface step (TS) own cost: {out['step_us']:.2f} us")
    for rate in (90.0, 1000.0):
        b, nb = bare(pylsl, rate, seconds)
        o, no, held, err = online(pylsl, rate, seconds)
        cpu = re.search(r"\((\d+) us of CPU each; pull to push (\d+) us median, (\d+) us p99\)", err)
        bq, oq = _quantiles(b), _quantiles(o)
        key = f"{rate:g}Hz"
        out[key] = {"bare_us": bq, "online_us": oq, "pushed": no, "stepped": len(o), "held": held,
                    "bare_pushed": nb, "bare_pulled": len(b),
                    "online_rc": int(re.findall(r"exit status (-?\d+)", err)[-1]),
                    "loop_cpu_us": float(cpu.group(1)) if cpu else None,
                    "pull_to_push_us": (float(cpu.group(2)), float(cpu.group(3))) if cpu else None}
        print(f"{key}, {seconds:g} s: online push-to-pull median {oq[0]:.0f} us, p99 {oq[1]:.0f} us "
              f"(goal p99 <= 1000 us) {'ok' if oq[1] <= 1000 else 'MISSED'}; {no} pushed, {len(o)} stepped")
        print(f"  bare pylsl push-to-pull median {bq[0]:.0f} us, p99 {bq[1]:.0f} us ({nb} pushed, {len(b)} pulled); "
              f"online / bare: {oq[0] / bq[0]:.1f}x median, {oq[1] / bq[1]:.1f}x p99")
        print(f"  online loop: CPU per sample {out[key]['loop_cpu_us']} us (liblsl's threads included), pull to "
              f"push median/p99 {out[key]['pull_to_push_us']} us; the step itself "
              f"{out['step_us']:.2f} us = {out['step_us'] / oq[0] * 100:.2f}% of the online median")
        missed = no - len(o)
        print(f"  samples not stepped: {missed} of {no} (goal 0) {'ok' if missed == 0 else 'MISSED'}"
              + "".join(f"\n    online said: {line}" for line in err.splitlines() if "held" in line))
    return out


if __name__ == "__main__":
    print(json.dumps(main(float(sys.argv[1]))))

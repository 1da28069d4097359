"""Run a script in a network namespace with loopback only (``unshare -n``, then ``ip link set lo
up``), so that the LSL streams it opens cannot send a packet off the machine. Skips where
``unshare`` is not allowed, but fails under CI, where the LSL tests must run."""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT


@functools.cache
def _why_not() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip is not installed"
    probe = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True)
    return None if probe.returncode == 0 else f"unshare -n is not allowed here: {probe.stderr.strip()}"


def run_module(module: str, *args: str, timeout: float = 240.0, echo: bool = False) -> dict:
    """``python -m module ARGS`` in a loopback-only namespace; the JSON of its last stdout line
    (with ``echo``, its other stdout lines are printed)."""
    why = _why_not()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"LSL tests must run under CI: {why}")
        pytest.skip(why)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", sys.executable, "-m", module, *args]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    if echo:
        print("\n".join(lines[:-1]))
    return json.loads(lines[-1])

"""Run a script in a network namespace with loopback only (``unshare -n``, then ``ip link set lo
up``), so that the LSL streams it opens cannot send a packet off the machine. Skips where
``unshare`` is not allowed, but fails under CI, where the LSL tests must run.

:class:`Scenarios` runs many such scripts at once, each in a namespace of its own: LSL streams of
one cannot see another's, so scenarios that use the same stream names run side by side. Most of a
scenario's time is waiting (liblsl's discovery, samples paced in real time), not CPU.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.conftest import ROOT


@functools.cache
def _why_not() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip is not installed"
    probe = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True)
    return None if probe.returncode == 0 else f"unshare -n is not allowed here: {probe.stderr.strip()}"


def require_netns() -> None:
    """Skip (fail under CI) where a loopback-only namespace cannot be made."""
    why = _why_not()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"LSL tests must run under CI: {why}")
        pytest.skip(why)


def _run(module: str, args: tuple[str, ...], timeout: float) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", sys.executable, "-m", module, *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout)


def _result(done: subprocess.CompletedProcess) -> tuple[dict, list[str]]:
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    return json.loads(lines[-1]), lines[:-1]


def run_module(module: str, *args: str, timeout: float = 240.0, echo: bool = False) -> dict:
    """``python -m module ARGS`` in a loopback-only namespace; the JSON of its last stdout line
    (with ``echo``, its other stdout lines are printed)."""
    require_netns()
    result, lines = _result(_run(module, args, timeout))
    if echo:
        print("\n".join(lines))
    return result


class Scenarios:
    """``python -m module NAME DIR ARGS`` for each scenario started, up to ``jobs`` at once, each
    in its own loopback-only namespace with its own folder ``DIR`` (under ``base``)."""

    def __init__(self, module: str, base: Path, jobs: int = 4, timeout: float = 240.0) -> None:
        self.module, self.base, self.timeout = module, base, timeout
        self._pool = ThreadPoolExecutor(max_workers=jobs)
        self._runs: dict[str, tuple[Path, Future]] = {}

    def start(self, key: str, name: str, *args: str) -> None:
        """Queue scenario ``name`` with ``args`` as ``key`` (once: a key started again is kept)."""
        if key in self._runs:
            return
        folder = self.base / key
        folder.mkdir(parents=True)
        future = self._pool.submit(_run, self.module, (name, str(folder), *args), self.timeout)
        self._runs[key] = (folder, future)

    def folder(self, key: str) -> Path:
        return self._runs[key][0]

    def result(self, key: str) -> dict:
        """The JSON scenario ``key`` printed last (waits for it)."""
        return _result(self._runs[key][1].result())[0]

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

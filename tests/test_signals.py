"""SIGTERM and SIGHUP end every long command as Ctrl-C does: each command, started in its own
process group and stopped mid-work, exits with 128 + the signal's number and one line, leaves no
process of its group behind (pool workers, a viewer's server) and no staging or partial folder,
and its output is absent or complete; a second signal ends it at once, as cleanly; a staging
folder left by a killed run is removed by the next run, which says so, and a live run's is not."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tests.conftest import DATA, ROOT
from tests.test_interrupt import _tree
from toolkit.cli import main

LEFTOVERS = (".synergy-staging-", ".partial-", ".old-")
SETTLED = 2.0
"""Seconds after the signal by which the command and every process of its group must be gone."""


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """400 trials (symlinks to two logs): enough for the analysis' pool (>= 64) and a run that
    lasts seconds."""
    return _tree(tmp_path_factory.mktemp("signals") / "data", 200)


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "toolkit.cli", *argv], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT)))


def _group(pgid: int) -> list[psutil.Process]:
    """The live (not zombie) processes of the process group ``pgid``."""
    found = []
    for p in psutil.process_iter():
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                found.append(p)
        except (ProcessLookupError, psutil.Error):
            pass
    return found


def _wait_for(proc: subprocess.Popen, ready, what: str, deadline: float = 120.0) -> None:
    start = time.monotonic()
    while not ready():
        assert proc.poll() is None, f"finished before {what}: {proc.communicate()}"
        assert time.monotonic() - start < deadline, f"never {what}"
        time.sleep(0.02)


def _workers(proc: subprocess.Popen, n: int = 2):
    return lambda: len(psutil.Process(proc.pid).children()) >= n


def _leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if p.name.startswith(LEFTOVERS) or ".partial-" in p.name]


def _stop(proc: subprocess.Popen, signum: int = signal.SIGTERM, group: bool = False, times: int = 1) -> str:
    """Send ``signum`` (to the main process, or its whole group) ``times``; assert it exits within
    :data:`SETTLED` seconds with 128 + signum, with no process of its group left; its stderr."""
    pgid = os.getpgid(proc.pid)
    sent = time.monotonic()
    for _ in range(times):
        if group:
            os.killpg(pgid, signum)
        else:
            proc.send_signal(signum)
        time.sleep(0.05)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(pgid, signal.SIGKILL)
    elapsed = time.monotonic() - sent
    assert proc.returncode == 128 + signum, err
    assert elapsed < SETTLED, elapsed
    while _group(pgid) and time.monotonic() - sent < SETTLED:
        time.sleep(0.05)
    survivors = _group(pgid)
    for p in survivors:
        p.kill()
    assert not survivors, [p.cmdline() for p in survivors]
    assert "Traceback" not in err, err
    return err


def _one_line(err: str, command: str, signum: int) -> None:
    name = signal.Signals(signum).name
    assert err.strip().splitlines()[-1] == f"synergy {command}: stopped by {name}", err
    assert err.count(f"stopped by {name}") == 1


def test_sigterm_stops_analyze_and_its_workers(tree, tmp_path):
    out = tmp_path / "out"
    proc = _start(["analyze", str(tree), "-o", str(out)])
    _wait_for(proc, _workers(proc), "started its pool")
    _one_line(_stop(proc), "analyze", signal.SIGTERM)
    assert not out.exists() or sorted(p.name for p in out.iterdir()) == [".cache"]  # no output, no staging


def test_sigterm_stops_counterfactual_and_its_workers(tree, tmp_path):
    out = tmp_path / "cf"
    proc = _start(["counterfactual", str(tree), "--synergy", "planar", "-o", str(out)])
    _wait_for(proc, _workers(proc), "started its pool")
    _one_line(_stop(proc), "counterfactual", signal.SIGTERM)
    assert not out.exists() or sorted(p.name for p in out.iterdir()) in ([], [".cache"])


@pytest.mark.parametrize("group", [False, True], ids=["SIGTERM to the main process", "SIGHUP to the group"])
def test_report_stopped_mid_work_leaves_no_partial_folder(tree, tmp_path, group):
    out = tmp_path / "rep" / "report"
    proc = _start(["report", str(tree), "-o", str(out)])
    _wait_for(proc, lambda: _workers(proc)() and any(out.parent.glob(".report.partial-*")), "started its pool")
    signum = signal.SIGHUP if group else signal.SIGTERM
    _one_line(_stop(proc, signum, group=group), "report", signum)
    assert not out.parent.exists()  # the folders it made go too


@pytest.mark.parametrize("signum, group, times", [
    (signal.SIGTERM, False, 1), (signal.SIGHUP, True, 1), (signal.SIGTERM, False, 2)],
    ids=["SIGTERM", "SIGHUP to the group", "SIGTERM twice"])
def test_simulate_stopped_while_writing_leaves_no_staging_folder(tmp_path, signum, group, times):
    out = tmp_path / "sim"
    proc = _start(["simulate", "--name", "Ann", "--target", "all", "--modality", "all", "--iterations", "40",
                   "--processes", "2", "-o", str(out)])
    _wait_for(proc, lambda: any(out.glob(".synergy-staging-*/Raw/Ann/Data/*/Motion/session_1/i_*.csv")),
              "wrote a log")
    err = _stop(proc, signum, group=group, times=times)
    if times == 1:
        _one_line(err, "simulate", signum)
    else:  # the second signal ends it at once (one line of its own), unless the clean-up was done by then
        assert err.strip().splitlines() in ([f"synergy simulate: {signal.Signals(signum).name} again: stopped at once"],
                                            [f"synergy simulate: stopped by {signal.Signals(signum).name}"]), err
    assert not out.exists() or list(out.iterdir()) == []


SLOW_CLEAN_UP = """
import subprocess, sys, time
from pathlib import Path
from toolkit.runtime import stop_signals

stage = Path(sys.argv[1])
stage.mkdir()
(stage / "half.csv").write_text("t")
stop_signals.register_staging(stage)
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
stop_signals.set_label("synergy test")
with stop_signals.stop_on_signals(program=True):
    try:
        print(child.pid, flush=True)
        time.sleep(60)
    except KeyboardInterrupt:
        print("cleaning up", flush=True)
        time.sleep(60)  # a clean-up that would take a minute
"""


def test_a_second_signal_during_the_clean_up_ends_at_once_killing_workers_and_removing_staging(tmp_path):
    stage = tmp_path / ".synergy-staging-1-x"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CLEAN_UP, str(stage)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    child = int(proc.stdout.readline())
    proc.send_signal(signal.SIGTERM)
    assert proc.stdout.readline() == "cleaning up\n"
    err = _stop(proc, signal.SIGINT)
    assert err == "synergy test: SIGINT again: stopped at once\n"
    assert not stage.exists()
    assert not psutil.pid_exists(child) or psutil.Process(child).status() == psutil.STATUS_ZOMBIE


def test_sigterm_stops_demo(tmp_path):
    out = tmp_path / "demo"
    proc = _start(["demo", "--iterations", "20", "-o", str(out)])
    _wait_for(proc, lambda: _workers(proc)() and any(out.glob(".synergy-staging-*")), "started its reaches")
    _one_line(_stop(proc), "demo", signal.SIGTERM)
    assert not out.exists() or list(out.iterdir()) == []


def _cpu(proc: subprocess.Popen) -> float:
    times = psutil.Process(proc.pid).cpu_times()
    return times.user + times.system


def test_sigterm_stops_calibrate_and_writes_no_model(tree, tmp_path):
    out = tmp_path / "cal" / "model.json"
    proc = _start(["calibrate", str(tree), "-o", str(out)])
    # Mid-fit: pandas, the last library it imports, is loaded, and the fit has run for 0.3 s of CPU
    # since (one process; the whole fit takes about 2.5 s).
    _wait_for(proc, lambda: "pandas" in Path(f"/proc/{proc.pid}/maps").read_text(), "imported pandas")
    start = _cpu(proc)
    _wait_for(proc, lambda: _cpu(proc) > start + 0.3, "fitted")
    _one_line(_stop(proc), "calibrate", signal.SIGTERM)
    assert not out.parent.exists() or list(out.parent.iterdir()) == []


def test_sigterm_stops_view_and_its_server(tmp_path):
    proc = _start(["view", "--urdf", str(ROOT / "urdf" / "default_subject.urdf"), "--up", "y", "--loop",
                   "--stop-after", "120"])
    line = ""
    deadline = time.monotonic() + 60
    while "live viewer at" not in line and time.monotonic() < deadline and proc.poll() is None:
        line = proc.stdout.readline()
    assert "live viewer at" in line, proc.communicate()
    server = psutil.Process(proc.pid).children()  # the meshcat server, in a session of its own
    assert server
    _one_line(_stop(proc), "view", signal.SIGTERM)
    assert not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in server)


def test_simulate_on_a_dask_cluster_stops_on_sigterm_and_its_tasks_are_cancelled(tmp_path, dask_cluster):
    import distributed

    out = tmp_path / "sim"
    with distributed.Client(dask_cluster) as client:
        proc = _start(["simulate", "--name", "Ann", "--target", "all", "--modality", "all", "--iterations", "30",
                       "--scheduler", dask_cluster.scheduler_address, "-o", str(out)])
        _wait_for(proc, lambda: any(out.glob(".synergy-staging-*/Raw/Ann/Data/*/Motion/session_1/i_*.csv")),
                  "wrote a log")
        _one_line(_stop(proc), "simulate", signal.SIGTERM)
        deadline = time.monotonic() + 10
        while any(client.processing().values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(client.processing().values())  # the run's tasks left the cluster
    assert not out.exists() or list(out.iterdir()) == []


def _ended_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_next_run_removes_a_stale_staging_folder_and_says_so(tmp_path, capsys):
    out = tmp_path / "out"
    dead, live = _ended_pid(), subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = out / f".synergy-staging-{dead}-abc"
        busy = out / f".synergy-staging-{live.pid}-def"  # a concurrent run's
        for folder in (stale, busy):
            (folder / "Raw").mkdir(parents=True)
            (folder / "Raw" / "half.csv").write_text("t\n")
        (out / "trials.csv").write_text("x\n")  # the run stops there, before any work (no --force)
        assert main(["analyze", str(DATA / "vrproep"), "-o", str(out)]) == 2
        err = capsys.readouterr().err.splitlines()
        assert err[0] == f"removed {stale}: a staging folder left by a run that ended (pid {dead})"
        assert "exists; pass --force" in err[1] and len(err) == 2
        assert not stale.exists() and busy.exists()
    finally:
        live.kill()
        live.wait()


def test_the_next_report_removes_a_stale_partial_folder(tmp_path, capsys):
    out = tmp_path / "rep" / "report"
    dead = _ended_pid()
    stale = out.parent / f".report.partial-{dead}-xyz"
    (stale / "figures").mkdir(parents=True)
    out.mkdir()  # the run stops there, before any work (no --force)
    assert main(["report", str(DATA / "vrproep"), "-o", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"removed {stale}: a staging folder left by a run that ended (pid {dead})"
    assert not stale.exists()


def _swallowing_import() -> None:
    """An import that a stop signal reaches mid-way and that swallows it (trimesh's optional
    imports catch BaseException), then runs on."""
    try:
        signal.raise_signal(signal.SIGTERM)
        for _ in range(10_000):  # a handled signal raises here
            pass
    except BaseException:
        pass


def test_in_the_program_a_signal_interrupts_an_import_at_once_even_if_swallowed_or_turned_into_import_error():
    from toolkit.runtime.executor import import_guard
    from toolkit.runtime.stop_signals import Stopped, stop_on_signals

    ran_on = []
    # One signal per stop_on_signals block: a second one in a block would end the program (pytest).
    with stop_on_signals(program=True):
        with pytest.raises(Stopped) as swallowed, import_guard():
            _swallowing_import()
            ran_on.append("the rest of the import")  # the block goes on: the signal was swallowed
    with stop_on_signals(program=True):
        with pytest.raises(Stopped) as failed, import_guard():
            try:
                signal.raise_signal(signal.SIGHUP)
                for _ in range(10_000):
                    pass
            except KeyboardInterrupt:
                raise ImportError("initialization failed") from None  # a C extension's init
    assert swallowed.value.signum == signal.SIGTERM and ran_on == ["the rest of the import"]
    assert failed.value.signum == signal.SIGHUP and isinstance(failed.value.__cause__, ImportError)


def test_in_a_python_caller_a_signal_waits_for_the_import_to_end():
    from toolkit.runtime.executor import import_guard
    from toolkit.runtime.stop_signals import Stopped, stop_on_signals

    done = []
    with stop_on_signals(program=False), pytest.raises(Stopped) as info:
        with import_guard():
            _swallowing_import()  # held: nothing is raised inside, nothing to swallow
            done.append(True)
    assert done == [True] and info.value.signum == signal.SIGTERM

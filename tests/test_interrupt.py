"""Ctrl-C and reruns: `synergy analyze`, `counterfactual`, `report` and `simulate` interrupted in a real subprocess
exit within 2 s with status 130, end their pool workers, publish no output, keep the finished
trials in the analysis cache, and the rerun completes without --force; simulate --force owns
its output tree."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest

from tests.conftest import DATA, ROOT
from toolkit.cli import main
from toolkit.recordings.trial_files import find_trials

TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _ended(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # a zombie has ended; only its exit status is left to collect


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "toolkit.cli", *argv], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _interrupt(proc: subprocess.Popen, n_workers: int, times: int, deadline: float = 60.0,
               settle: float = 1.0, ready=None) -> tuple[float, list]:
    """Wait until the command runs its pool, then ``settle`` seconds or until ``ready(workers)``,
    and send SIGINT ``times``; (seconds to exit, worker pids)."""
    start = time.monotonic()
    workers: list[int] = []
    while len(workers) < n_workers:
        assert proc.poll() is None, f"finished before the interrupt: {proc.communicate()}"
        assert time.monotonic() - start < deadline, "the pool never started"
        workers = _children(proc.pid)
        time.sleep(0.05)
    if ready is None:
        time.sleep(settle)  # let some work finish
    else:
        while not ready(workers):
            assert proc.poll() is None, f"finished before the interrupt: {proc.communicate()}"
            assert time.monotonic() - start < deadline, "the workers never got to work"
            time.sleep(0.02)
    assert proc.poll() is None
    sent = time.monotonic()
    for _ in range(times):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.1)
    proc.wait(timeout=10)
    return time.monotonic() - sent, workers


def _cpu(pids: list[int]) -> float:
    """CPU seconds the processes ``pids`` have used."""
    return sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in pids)


def _worked(seconds: float, library: str):
    """``ready`` for :func:`_interrupt`: once every worker has loaded ``library`` (what its first
    task imports), true when they have used ``seconds`` more CPU between them: a measure of work
    done, whatever the machine's load (a fixed sleep on a loaded machine may see none)."""
    base: list[float] = []

    def ready(workers: list[int]) -> bool:
        if not base:
            if not all(library in Path(f"/proc/{pid}/maps").read_text() for pid in workers):
                return False
            base.append(_cpu(workers))
        return _cpu(workers) >= base[0] + seconds
    return ready


def _tree(root: Path, per_log: int) -> Path:
    """``2 * per_log`` trials: symlinks to two logs (a TS and a JS one); each link is a trial of
    its own for the analysis and the counterfactual."""
    for folder, src in (("Jac", TRIAL), ("Lin", DATA / "vrproep/Raw/S1/Data/Lin/Motion/session_3/i_25.csv")):
        d = root / f"Raw/S1/Data/{folder}/Motion/session_1"
        d.mkdir(parents=True)
        for k in range(1, per_log + 1):
            (d / f"i_{k}.csv").symlink_to(src)
    (root / "Raw/S1/userInfo.json").symlink_to(DATA / "vrproep/Raw/S1/userInfo.json")
    return root


@pytest.fixture
def big_tree(tmp_path: Path) -> Path:
    """400 trials."""
    return _tree(tmp_path / "data", 200)


def test_interrupted_analyze_exits_130_keeps_finished_trials_and_the_rerun_completes(big_tree, tmp_path, capsys):
    out = tmp_path / "out"
    proc = _start(["analyze", str(big_tree), "-o", str(out)])
    elapsed, workers = _interrupt(proc, 2, 1)  # once here, twice for simulate below
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err and err.strip().splitlines() == ["synergy analyze: interrupted"]
    assert all(_ended(pid) for pid in workers)
    assert sorted(p.name for p in out.iterdir()) == [".cache"]  # no output, no staging folder
    assert list((out / ".cache").glob("trial-metrics-*.npz"))

    # The rerun in this process (its libraries are loaded: no second start-up to wait for), tables only.
    assert main(["analyze", str(big_tree), "-o", str(out), "--no-figures"]) == 0, capsys.readouterr().err
    hits = int(re.search(r"400 trials \((\d+) from cache\)", capsys.readouterr().out).group(1))
    assert hits > 0  # all 400 when the Ctrl-C came after the trials, during the statistics
    assert {"trials.csv", "summary.csv", "stats.csv"} <= {p.name for p in out.iterdir()}


@pytest.mark.skipif(multiprocessing.get_start_method() != "fork",
                    reason="statistics and figures run in worker processes only where the pool forks")
def test_analyze_interrupted_in_its_statistics_or_figures_leaves_the_previous_outputs(big_tree, tmp_path):
    # Every trial from the cache: the only worker processes are those of the statistics and figures.
    out = tmp_path / "out"
    assert main(["analyze", str(big_tree), "-o", str(out)]) == 0
    def outputs():  # the files of the set, the paper_tables/ tree included (not the cache)
        return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*")
                if p.is_file() and ".cache" not in p.relative_to(out).parts}

    before = outputs()
    proc = _start(["analyze", str(big_tree), "-o", str(out), "--force"])
    elapsed, workers = _interrupt(proc, 2, 1, settle=0.0)
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err and err.strip().splitlines() == ["synergy analyze: interrupted"]
    assert all(_ended(pid) for pid in workers)
    assert outputs() == before  # nothing half-replaced
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == [".cache", "paper_tables"]  # no staging folder


def test_interrupted_counterfactual_exits_130_keeps_finished_trials_and_the_rerun_completes(tmp_path, capsys):
    # 48 trials of about 0.17 s of CPU each: the Ctrl-C once the workers, pinocchio imported, have
    # used 1.5 s between them lands after a few trials and long before the last.
    tree, out = _tree(tmp_path / "data", 24), tmp_path / "cf"
    argv = ["counterfactual", str(tree), "--synergy", "planar,general", "-o", str(out)]
    proc = _start(argv)
    elapsed, workers = _interrupt(proc, 2, 1, ready=_worked(1.5, "pinocchio"))
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err and err.strip().splitlines() == ["synergy counterfactual: interrupted"]
    assert all(_ended(pid) for pid in workers)
    assert sorted(p.name for p in out.iterdir()) == [".cache"]  # no output, no staging folder
    cached = json.loads(next((out / ".cache").glob("counterfactual-*.json")).read_text())
    assert 0 < len(cached) < 48  # the trials finished before the Ctrl-C, not the rest

    assert main(argv) == 0, capsys.readouterr().err  # the rerun, in this process
    assert {"stretches.csv", "summary.csv"} <= {p.name for p in out.iterdir()}
    rows = pd.read_csv(out / "stretches.csv")
    assert rows.groupby(["modality", "iteration"]).ngroups == 48  # every trial, cached or not


def test_interrupted_report_exits_130_leaves_no_output_and_the_rerun_completes(tmp_path, capsys):
    tree, out = _tree(tmp_path / "data", 40), tmp_path / "rep" / "report"  # 80: the analysis' pool (>= 64)
    proc = _start(["report", str(tree), "-o", str(out)])
    elapsed, workers = _interrupt(proc, 2, 1)
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err and err.rstrip().endswith("synergy report: interrupted")  # after its progress bar
    assert all(_ended(pid) for pid in workers)
    assert not out.parent.exists()  # no report, no staging folder, not even the parent it made

    assert main(["report", str(tree), "-o", str(out)]) == 0, capsys.readouterr().err  # the rerun, in this process
    assert {"report.md", "report.html", "claims.csv"} <= {p.name for p in out.iterdir()}


def test_interrupted_simulate_exits_130_and_publishes_nothing(tmp_path):
    out = tmp_path / "sim"
    argv = ["simulate", "--name", "Ann", "--target", "all", "--modality", "all", "--iterations", "60",
            "--processes", "2", "-o", str(out)]
    proc = _start(argv)
    elapsed, workers = _interrupt(proc, 2, 2)
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert elapsed < 2.0
    assert "Traceback" not in err
    assert all(_ended(pid) for pid in workers)
    assert not out.exists() or list(out.iterdir()) == []
    assert main(["simulate", "--name", "Ann", "--target", "far", "--modality", "ts", "--iterations", "1",
                 "-o", str(out)]) == 0


def test_a_disk_full_while_simulate_writes_is_one_line_and_publishes_nothing(tmp_path, capsys, monkeypatch):
    """The logs are written while the reaches run: a write that fails stops the run with the
    disk's error (exit 2), the workers end and no folder of a partial data set is left."""
    import errno

    import toolkit.cli.simulate as simulate_cli

    real, written = simulate_cli.write_atomic, []

    def fill_up(path, data, force=False):
        if len(written) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        written.append(path)
        return real(path, data, force=force)

    monkeypatch.setattr(simulate_cli, "write_atomic", fill_up)
    out = tmp_path / "sim"
    argv = ["simulate", "--name", "Ann", "--target", "far,close", "--modality", "ab,ts", "--iterations", "2",
            "--processes", "2", "-o", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no space left on the device" in err and "i_" in err, err
    assert "Traceback" not in err and "scheduler" not in err
    assert not out.exists() or list(out.iterdir()) == []


def test_simulate_force_replaces_the_subject_tree_as_a_whole(tmp_path, capsys):
    out = tmp_path / "sim"
    base = ["simulate", "--name", "Ann", "--target", "far", "--iterations", "2", "-o", str(out)]
    assert main([*base, "--modality", "ts,js"]) == 0
    other = ["simulate", "--name", "Bob", "--target", "far", "--modality", "ab", "--iterations", "1", "-o", str(out)]
    assert main(other) == 0
    stray = out / "Raw/Ann/Data/Jac/Motion/session_1/notes.txt"
    stray.write_text("mine")
    assert main([*base, "--modality", "ts"]) == 2  # exists, no --force
    assert "--force" in capsys.readouterr().err
    assert main([*base, "--modality", "ts", "--force"]) == 0
    ann = {(f.modality, f.iteration) for f in find_trials(out) if f.subject == "Ann"}
    assert ann == {("TS", 1), ("TS", 2)}  # the JS trials of the first run are gone
    assert not stray.exists()
    assert [f.modality for f in find_trials(out) if f.subject == "Bob"] == ["AB"]  # another subject's: kept
    assert sorted(p.name for p in out.iterdir()) == ["Raw"]


@pytest.mark.parametrize("recorded", ["a log", "avatarInfo.json"])
def test_simulate_force_does_not_replace_recorded_data(tmp_path, capsys, recorded):
    # A copy of a recorded data set given as -o: --force replaces simulated subjects only.
    out = tmp_path / "copy"
    shutil.copytree(DATA / "vrproep", out)
    subject = out / "Raw/S1"
    if recorded == "avatarInfo.json":  # only the avatar file: the recorded logs moved elsewhere
        shutil.rmtree(subject / "Data")
    else:
        (subject / "avatarInfo.json").unlink()
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    argv = ["simulate", "--user", str(subject / "userInfo.json"), "--target", "far", "--modality", "ts",
            "--iterations", "1", "-o", str(out), "--force"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    named = "avatarInfo.json" if recorded == "avatarInfo.json" else "Motion/session_3/i_"
    assert err.count("\n") == 1 and "simulated data sets only" in err and named in err, err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before


@pytest.mark.parametrize("name", ["../evil", "a/b", "..", ".", "", "x" * 65, "-rf", "a\x00b"])
def test_names_from_the_command_line_cannot_leave_the_output_folder(tmp_path, capsys, name):
    assert main(["simulate", "--name", name, "--target", "far", "--modality", "ts", "--iterations", "1",
                 "-o", str(tmp_path / "o")]) == 2
    assert "argument --name" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "evil").exists()


def test_urdf_name_is_honoured(tmp_path):
    path = tmp_path / "a.urdf"
    assert main(["urdf", "--name", "Ana-2", "-o", str(path)]) == 0
    assert '<robot name="synergy_Ana-2_right">' in path.read_text()
    user = DATA / "vrproep/Raw/S1/userInfo.json"
    assert main(["urdf", "--user", str(user), "--name", "Zed", "-o", str(tmp_path / "b.urdf")]) == 0
    assert '<robot name="synergy_Zed_right">' in (tmp_path / "b.urdf").read_text()


@pytest.mark.parametrize("function", ["int", "while", "_Bool", "1step", "a-b", "step__2", "_step", "jac", "a/b"])
def test_codegen_function_must_be_a_c_identifier_and_not_a_keyword(tmp_path, capsys, function):
    assert main(["codegen", "--function", function, "-o", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "argument --function" in err and repr(function) in err
    assert not (tmp_path / "c").exists()


def test_a_ctrl_c_during_a_late_import_interrupts_after_it(monkeypatch):
    """``importing_meanwhile`` holds SIGINT while it imports: a Ctrl-C inside a C extension's
    initialisation (matplotlib's _image) would otherwise surface as an ImportError, a traceback
    instead of exit 130."""
    import importlib

    from toolkit.cli.analyze import importing_meanwhile

    done = []

    def importing(name):
        signal.raise_signal(signal.SIGINT)  # the Ctrl-C arrives mid-import
        for _ in range(10_000):  # the import goes on: a handled signal would raise here
            pass
        done.append(name)

    monkeypatch.setattr(importlib, "import_module", importing)
    call = importing_meanwhile(["first", "second"], None)
    with pytest.raises(KeyboardInterrupt):
        call(1, 2)
    assert done == ["first"]  # that import completed; the interrupt came before the next

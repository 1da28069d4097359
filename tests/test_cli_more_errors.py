"""More bad input and Ctrl-C at the command line: view's options checked as preview's, a Ctrl-C
during the start-up imports (held, then exit 130 with no output), demo's outputs staged (an
interrupted run leaves none; the set and --force: test_demo.py), calibrate's -o checked before
the fit, empty values (``-o ''``, ``S1,``) refused, and codegen's constants held to documented ranges."""

from __future__ import annotations

import builtins
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import DATA, ROOT, one_error
from toolkit.cli import main

TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()) if root.exists() else []


# --- 1. view's options ------------------------------------------------------------------------

@pytest.mark.parametrize("argv, expected", [
    (["--simulate", "far", "--seed", "-1"], "argument --seed: -1 is negative"),
    (["--simulate", "far", "--port", "80"], "argument --port: 80; accepted: a port number in 1024..65535"),
    (["--simulate", "far", "--port", "70000"], "argument --port: 70000; accepted"),
    (["--trial", "{tmp}/nowhere.csv"], "--trial {tmp}/nowhere.csv: no such file"),
    (["--counterfactual", "{tmp}"], "--counterfactual {tmp}: is a folder, expected a file"),
    (["--urdf", "{tmp}/none.urdf"], "--urdf {tmp}/none.urdf: no such file"),
])
def test_view_checks_its_options_before_any_work(tmp_path, capsys, argv, expected):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(["view", *argv, "--stop-after", "1"]) == 2
    assert expected.format(tmp=tmp_path) in one_error(capsys, "view")
    assert "live viewer" not in capsys.readouterr().out


# --- 2. a Ctrl-C during the start-up imports --------------------------------------------------

def _swallowing(monkeypatch, module: str, where=builtins, attr: str = "__import__") -> list[str]:
    """The first import of ``module`` gets a Ctrl-C mid-import, which a library's guarded optional
    import catches (trimesh wraps them in ``except BaseException``): unless SIGINT is held during the
    import, the interrupt is lost and the command runs on to exit 0."""
    real, fired = getattr(where, attr), []

    def importing(name, *args, **kwargs):
        if name == module and not fired:
            fired.append(name)
            try:
                signal.raise_signal(signal.SIGINT)
                for _ in range(10_000):  # a handled signal raises here, inside the import
                    pass
            except KeyboardInterrupt:
                pass
        return real(name, *args, **kwargs)

    monkeypatch.setattr(where, attr, importing)
    return fired


@pytest.mark.parametrize("module, argv", [
    ("toolkit.viz", ["preview", "--simulate", "far", "-o", "{out}/p.html"]),
    ("planners.experiment", ["preview", "--simulate", "far", "-o", "{out}/p.html"]),
    ("planners.experiment", ["demo", "--iterations", "1", "-o", "{out}"]),
])
def test_a_ctrl_c_during_a_command_s_imports_exits_130_with_no_output(tmp_path, capsys, monkeypatch, module, argv):
    out = tmp_path / "out"
    fired = _swallowing(monkeypatch, module)
    assert main([a.format(out=out) for a in argv]) == 130
    assert fired == [module]
    assert capsys.readouterr().err.strip().endswith("interrupted")
    assert _files(out) == []


def test_a_ctrl_c_while_the_subcommands_are_imported_exits_130(tmp_path, monkeypatch):
    import importlib

    import toolkit.cli

    fired = _swallowing(monkeypatch, "toolkit.cli.urdf", importlib, "import_module")
    assert toolkit.cli.importlib is importlib
    assert main(["urdf", "-o", str(tmp_path / "a.urdf")]) == 130
    assert fired == ["toolkit.cli.urdf"]
    assert _files(tmp_path) == []


# --- 3. demo: staged (the set and --force: test_demo.py) ----------------------------------------

def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def test_an_interrupted_demo_exits_130_and_leaves_none_of_its_files(tmp_path):
    out = tmp_path / "d"
    proc = subprocess.Popen([sys.executable, "-m", "toolkit.cli", "demo", "--iterations", "40", "-o", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    start = time.monotonic()
    while len(_children(proc.pid)) < 2:  # the reaches run in the pool: the URDF was written before, in place
        assert proc.poll() is None, f"finished before the interrupt: {proc.communicate()}"
        assert time.monotonic() - start < 60, "the pool never started"
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "synergy demo: interrupted"
    assert _files(out) == [] and (not out.exists() or list(out.iterdir()) == [])  # no staging folder either


def test_make_demo_passes_force_so_it_runs_twice():
    recipe = (ROOT / "Makefile").read_text().split("\ndemo:", 1)[1].split("\n\n", 1)[0]
    assert "synergy demo -o out --force" in recipe


# --- 4. calibrate's -o, before the fit ---------------------------------------------------------

@pytest.fixture
def no_fit(monkeypatch):
    import importlib

    def fit(*args, **kwargs):
        raise AssertionError("the fit ran before -o was checked")

    # The module (planners.calibrate, the attribute, is its function).
    monkeypatch.setattr(importlib.import_module("planners.calibrate"), "calibrate", fit)


def test_calibrate_checks_its_output_before_the_fit(tmp_path, capsys, no_fit):
    afile, folder = tmp_path / "afile", tmp_path / "cal"
    afile.write_text("x")
    folder.mkdir()
    for argv, expected in (
        (["-o", f"{afile}/x.json"], f"-o {afile}/x.json: {afile} is a file, where a folder is needed"),
        (["-o", str(folder)], f"-o {folder}: is a folder, expected a file name"),
        (["-o", str(folder), "--force"], f"-o {folder}: is a folder, expected a file name"),
    ):
        assert main(["calibrate", str(DATA / "vrproep"), *argv]) == 2
        assert expected in one_error(capsys, "calibrate")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "cal"] and list(folder.iterdir()) == []


def test_calibrate_on_a_read_only_file_system_names_the_output(tmp_path, capsys, monkeypatch, no_fit):
    rofs = tmp_path / "rofs"
    rofs.mkdir()
    real_access, real_statvfs = os.access, os.statvfs

    class ReadOnly:
        f_flag = os.ST_RDONLY

    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == rofs else real_access(p, mode, **kw))
    monkeypatch.setattr(os, "statvfs", lambda p: ReadOnly() if Path(p) == rofs else real_statvfs(p))
    assert main(["calibrate", str(DATA / "vrproep"), "-o", str(rofs / "m.json")]) == 2
    assert one_error(capsys, "calibrate").endswith(
        f"-o {rofs / 'm.json'}: read-only file system (cannot write in {rofs})")


# --- 5. empty values ---------------------------------------------------------------------------

@pytest.mark.parametrize("argv, cmd, expected", [
    (["replay", str(TRIAL), "-o", ""], "replay", "argument -o/--output: '' is empty; accepted: a file or folder path"),
    (["codegen", "-o", ""], "codegen", "argument -o/--output: '' is empty"),
    (["simulate", "--target", "far", "--modality", "ts", "--iterations", "1", "-o", ""], "simulate",
     "argument -o/--output: '' is empty"),
    (["demo", "--iterations", "1", "-o", " "], "demo", "argument -o/--output: ' ' is empty"),
    (["analyze", "", "-o", "x"], "analyze", "argument DATASET_ROOT: '' is empty"),
    (["calibrate", "", "-o", "m.json"], "calibrate", "argument DATASET: '' is empty"),
    (["calibrate", str(DATA / "vrproep"), "-o", ""], "calibrate", "argument -o/--output: '' is empty"),
    (["calibrate", str(DATA / "vrproep"), "--subjects", ",", "-o", "m.json"], "calibrate",
     "argument --subjects: ',': an empty item"),
    (["urdf", "--user", "", "-o", "a.urdf"], "urdf", "argument --from-vrproep/--user/--subject: '' is empty"),
    (["view", "--trial", "", "--stop-after", "1"], "view", "argument --trial: '' is empty"),
    (["simulate", "--target", "far,", "--modality", "ts", "-o", "sim"], "simulate",
     "argument --target: 'far,': an empty item; accepted: one or more values separated by commas"),
    (["simulate", "--target", "far", "--modality", "", "-o", "sim"], "simulate", "argument --modality: '': an empty"),
    (["analyze", str(DATA / "vrproep"), "--subjects", "S1,", "-o", "x"], "analyze",
     "argument --subjects: 'S1,': an empty item"),
    (["analyze", str(DATA / "vrproep"), "--exclude", "", "-o", "x"], "analyze", "argument --exclude: '': an empty"),
    (["analyze", str(DATA / "vrproep"), "--definitions", "scripts,", "-o", "x"], "analyze",
     "definitions: 'scripts,' has an empty item"),
    (["plot", str(DATA / "vrproep"), "--subjects", ",S1", "-o", "x"], "plot", "argument --subjects: ',S1': an empty"),
    (["counterfactual", str(DATA / "vrproep"), "--subjects", "", "-o", "cf"], "counterfactual",
     "argument --subjects: '': an empty item"),
    (["counterfactual", str(TRIAL), "--synergy", "planar,,general", "-o", "cf"], "counterfactual",
     "argument --synergy: 'planar,,general': an empty item"),
    (["verify", "--urdf", "urdf/default_subject.urdf", "--groups", "trunk=a,,b"], "verify",
     "--groups trunk= 'a,,b': an empty item"),
])
def test_empty_values_are_errors_not_all_nor_the_current_folder(tmp_path, capsys, monkeypatch, argv, cmd, expected):
    if cmd == "verify":
        argv[2] = str(ROOT / argv[2])
    monkeypatch.chdir(tmp_path)  # '' was the current folder: the old code wrote here
    assert main(argv) == 2
    assert expected in one_error(capsys, cmd)
    assert list(tmp_path.iterdir()) == []


# --- 6. codegen's constants ----------------------------------------------------------------------

@pytest.mark.parametrize("option, value, expected", [
    ("--rate", "1e308", "argument --rate: 1e308; accepted: a number in 10..10000 Hz"),
    ("--rate", "1e-300", "argument --rate: 1e-300; accepted: a number in 10..10000 Hz"),
    ("--rate", "5", "argument --rate: 5; accepted"),
    ("--rate", "20000", "argument --rate: 20000; accepted"),
    ("--damping", "1e308", "argument --damping: 1e308; accepted: a number in 1e-15..0.01 m^2"),
    ("--damping", "1", "argument --damping: 1; accepted"),
    ("--damping", "1e-20", "argument --damping: 1e-20; accepted"),
    ("--gain", "1e308", "argument --gain: 1e308; accepted: a number in 0..100 1/s"),
    ("--gain", "101", "argument --gain: 101; accepted"),
    ("--gain", "95", "--gain 95: above --rate 90; accepted: a gain (1/s) at most the control rate (Hz)"),
])
def test_codegen_constants_outside_their_documented_ranges_are_refused(tmp_path, capsys, option, value, expected):
    assert main(["codegen", option, value, "-o", str(tmp_path / "c")]) == 2
    assert expected in one_error(capsys, "codegen")
    assert not (tmp_path / "c").exists()


def test_codegen_accepts_the_ends_of_its_ranges(tmp_path):
    out = tmp_path / "c"
    assert main(["codegen", "--rate", "10", "--gain", "10", "--damping", "1e-2", "-o", str(out)]) == 0
    header = (out / "synergy_step.h").read_text()
    assert "gain 10 1/s, damping 0.01 m^2, dt 0.1 s" in header

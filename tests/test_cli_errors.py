"""Bad input at the command line: every case ends with exit status 2 and one line
`synergy <cmd>: error: ...` naming the option or path and the value as given; never a traceback.
A closed stdout pipe ends quietly."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.conftest import DATA, ROOT, one_error
from toolkit.cli import main

USER = DATA / "vrproep/Raw/S1/userInfo.json"
TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    afile = tmp_path / "afile.txt"
    afile.write_text("x")
    adir = tmp_path / "adir"
    adir.mkdir()
    latin = tmp_path / "latin.json"
    latin.write_bytes(USER.read_bytes().replace(b'"S"', b'"J\xf6rg"'))
    root = tmp_path / "latin_set"
    log = root / "Raw/S1/Data/Jac/Motion/session_1/i_1.csv"
    log.parent.mkdir(parents=True)
    log.write_bytes(TRIAL.read_bytes().replace(b"loc,t", b"l\xf6c,t", 1))
    shutil.copy(USER, root / "Raw/S1/userInfo.json")
    broken = tmp_path / "broken_set/Raw/S1/Data/Jac/Motion/session_1"
    broken.mkdir(parents=True)
    (broken / "i_1.csv").symlink_to(tmp_path / "nowhere.csv")
    return {"file": afile, "dir": adir, "latin": latin, "latin_set": root, "latin_log": log,
            "broken_set": tmp_path / "broken_set", "out": tmp_path / "out"}


CASES = [
    # (argv with {placeholders}, command, text the message must contain)
    (["urdf", "--user", "{dir}", "-o", "{out}/a.urdf"], "urdf", "--user {dir}: is a folder"),
    (["urdf", "--user", "{file}/x.json", "-o", "{out}/a.urdf"], "urdf", "{file} is a file, where a folder is needed"),
    (["urdf", "--user", "{latin}", "-o", "{out}/a.urdf"], "urdf", "{latin}: not valid JSON"),
    (["urdf", "-o", "{dir}"], "urdf", "-o {dir}: is a folder, expected a file"),
    (["urdf", "-o", "{file}/a.urdf"], "urdf", "{file} is a file, where a folder is needed"),
    (["codegen", "-o", "{file}"], "codegen", "-o {file}: is a file, expected a folder"),
    (["codegen", "--rate", "0", "-o", "{out}"], "codegen", "argument --rate: 0; accepted: a number in 10..10000 Hz"),
    (["codegen", "--rate", "inf", "-o", "{out}"], "codegen", "argument --rate: inf; accepted"),
    (["codegen", "--rate", "NaN", "-o", "{out}"], "codegen", "argument --rate: NaN; accepted"),
    (["codegen", "--damping=-1e-6", "-o", "{out}"], "codegen", "argument --damping: -1e-6"),
    (["codegen", "--gain", "-2", "-o", "{out}"], "codegen", "argument --gain: -2; accepted: a number in 0..100 1/s"),
    (["simulate", "--seed", "-1", "-o", "{out}"], "simulate", "argument --seed: -1 is negative"),
    (["simulate", "--iterations", "0", "-o", "{out}"], "simulate", "argument --iterations: 0"),
    (["simulate", "--processes", "-2", "-o", "{out}"], "simulate", "argument --processes: -2"),
    (["simulate", "--target", "far", "--modality", "ts", "-o", "{file}"], "simulate", "-o {file}: is a file"),
    (["simulate", "--scheduler", "tcp://127.0.0.1:9", "--target", "far", "--modality", "ts", "--iterations", "1",
      "-o", "{out}"], "simulate", "--scheduler tcp://127.0.0.1:9: cannot connect"),
    (["simulate", "--scheduler", "tls://127.0.0.1:9", "--target", "far", "--modality", "ts", "--iterations", "1",
      "-o", "{out}"], "simulate", "--scheduler tls://127.0.0.1:9: cannot connect"),
    (["simulate", "--scheduler", "garbage", "--target", "far", "--modality", "ts", "--iterations", "1",
      "-o", "{out}"], "simulate", "--scheduler 'garbage': expected an address HOST:PORT"),
    (["simulate", "--scheduler", "tcp://127.0.0.1:70000", "--target", "far", "--modality", "ts", "--iterations", "1",
      "-o", "{out}"], "simulate", "expected an address HOST:PORT"),
    (["demo", "--seed", "-3", "-o", "{out}"], "demo", "argument --seed: -3 is negative"),
    (["demo", "-o", "{file}"], "demo", "-o {file}: is a file, expected a folder"),
    (["preview", "--simulate", "far", "--seed", "-5", "-o", "{out}/p.html"], "preview", "argument --seed: -5"),
    (["preview", "--trial", "{dir}", "-o", "{out}/p.html"], "preview", "--trial {dir}: is a folder"),
    (["preview", "--trial", "{latin_log}", "-o", "{out}/p.html"], "preview", "not a UTF-8 text file"),
    (["replay", str(TRIAL), "--max-lag", "685"], "replay", "--max-lag 685: not shorter than the trial (685 samples"),
    (["replay", str(TRIAL), "--max-lag", "-1"], "replay", "argument --max-lag: -1 is negative"),
    (["replay", "{dir}"], "replay", "TRIAL.csv {dir}: is a folder"),
    (["replay", "{latin_log}"], "replay", "{latin_log}: not a UTF-8 text file"),
    (["replay", str(TRIAL), "--user", "{latin}"], "replay", "{latin}: not valid JSON"),
    (["replay", str(TRIAL), "-o", "{dir}"], "replay", "-o {dir}: is a folder"),
    (["analyze", "{file}", "-o", "{out}"], "analyze", "DATASET_ROOT {file}: is a file, expected a folder"),
    (["analyze", "{latin_set}", "-o", "{file}"], "analyze", "-o {file}: is a file"),
    (["analyze", "{latin_set}", "-o", "{out}"], "analyze", "i_1.csv: not a UTF-8 text file"),
    (["analyze", "{broken_set}", "-o", "{out}"], "analyze", "i_1.csv"),
    (["analyze", "{latin_set}", "--processes", "0", "-o", "{out}"], "analyze", "argument --processes: 0"),
    (["report", "{latin_set}", "--processes", "x", "-o", "{out}"], "report", "argument --processes: 'x' is not"),
    (["counterfactual", "{latin_set}", "--processes", "-1", "-o", "{out}"], "counterfactual",
     "argument --processes: -1"),
    (["plot", "{file}", "-o", "{out}"], "plot", "DATASET_ROOT {file}: is a file"),
    (["plot", str(DATA / "vrproep"), "--last", "0", "-o", "{out}"], "plot", "argument --last: 0"),
    (["plot", str(DATA / "vrproep"), "-o", "{file}"], "plot", "-o {file}: is a file"),
]


@pytest.mark.parametrize("argv, cmd, expected", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_bad_input_is_one_line_naming_the_option_or_path(files, capsys, argv, cmd, expected):
    fill = {k: str(v) for k, v in files.items()}
    assert main([a.format(**fill) for a in argv]) == 2
    line = one_error(capsys, cmd)
    assert expected.format(**fill) in line
    assert not files["out"].exists() or not any(files["out"].rglob("*.*"))  # nothing half-written


def _as_other_user(argv: list[str]) -> subprocess.CompletedProcess:
    pre = []
    if os.geteuid() == 0:  # root reads everything: drop to nobody to meet a permission error
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv")
        pre = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
        # nobody must reach the checkout and its venv (a clone inside a private mktemp folder is not).
        probe = subprocess.run(pre + [sys.executable, "-c", "import toolkit.cli"], cwd=ROOT, capture_output=True,
                               text=True, timeout=60)
        if probe.returncode != 0:
            pytest.skip(f"uid 65534 cannot import the checkout at {ROOT}: {probe.stderr.strip().splitlines()[-1:]}")
    env = dict(os.environ, MPLCONFIGDIR=os.environ.get("TMPDIR", "/tmp"))
    return subprocess.run(pre + [sys.executable, "-m", "toolkit.cli", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env=env)


@pytest.fixture
def shared_tmp():
    """A folder another user can reach and write in (pytest's own are private to this user)."""
    base = Path(tempfile.mkdtemp(prefix="synergy-perm-"))
    base.chmod(0o777)
    yield base
    shutil.rmtree(base, ignore_errors=True)


def test_permission_denied_names_the_path(shared_tmp):
    locked = shared_tmp / "locked.json"
    shutil.copy(USER, locked)
    locked.chmod(0o600 if os.geteuid() == 0 else 0o000)
    ro = shared_tmp / "ro"
    ro.mkdir()
    ro.chmod(0o755 if os.geteuid() == 0 else 0o555)
    out = shared_tmp / "x" / "a.urdf"
    for argv, expected in ((["urdf", "--user", str(locked), "-o", str(out)], f"--user {locked}: permission denied"),
                           (["urdf", "-o", str(ro / "a.urdf")],
                            f"-o {ro / 'a.urdf'}: permission denied (cannot write in {ro})")):
        p = _as_other_user(argv)
        assert p.returncode == 2, p.stderr
        assert p.stderr.strip().splitlines() == [f"synergy urdf: error: {expected}"]
    assert not out.exists() and list(ro.iterdir()) == []


@pytest.mark.parametrize("argv", [["simulate", "--target", "far", "--modality", "ts,js", "--iterations", "2", "-o",
                                   "{out}"], ["urdf", "-o", "{out}/a.urdf"], ["--help"]])
def test_a_closed_stdout_pipe_ends_quietly(tmp_path, argv):
    argv = [a.format(out=tmp_path / "o") for a in argv]
    p = subprocess.Popen([sys.executable, "-m", "toolkit.cli", *argv], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()  # as `| head -0` would
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) in (0, 141)
    assert err == ""

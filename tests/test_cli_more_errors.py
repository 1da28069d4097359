"""More bad input and Ctrl-C at the command line: view's options checked as preview's, a Ctrl-C
during the start-up imports (held, then exit 130 with no output), demo's outputs staged and
published as a set (an earlier run's need --force), calibrate's -o checked before the fit, empty
values (``-o ''``, ``S1,``) refused, and codegen's constants held to documented ranges."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import DATA
from toolkit.cli import main

TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"


def one_error(capsys, cmd: str) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert lines and lines[-1].startswith(f"synergy {cmd}: error: "), err
    assert all(line.startswith(("usage:", " ")) for line in lines[:-1]), err  # argparse: usage, then one line
    return lines[-1]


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

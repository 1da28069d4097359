"""Paths on the command line: an output folder inside an input data set (or holding it) is refused
in one line before any work; any file name the file system allows is printed safely, whatever
the output encoding (non-ASCII, undecodable bytes, control characters); option values that
used to fail after the work are refused first."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import DATA, ROOT, one_error
from toolkit.cli import main
from toolkit.cli.printing import one_line


@pytest.fixture
def dataset(tmp_path) -> Path:
    root = tmp_path / "DS"
    shutil.copytree(DATA / "vrproep", root)
    return root


def _tree(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*"))


@pytest.mark.parametrize("argv, command, option, inside", [
    (["analyze", "{ds}", "-o", "{ds}/Raw/S1/Data"], "analyze", "-o", "data set DATASET_ROOT"),
    (["analyze", "{ds}", "-o", "{ds}"], "analyze", "-o", "data set DATASET_ROOT"),
    (["report", "{ds}", "-o", "{ds}/report"], "report", "-o", "data set DATASET_ROOT"),
    (["counterfactual", "{ds}", "-o", "{ds}/Raw/S1"], "counterfactual", "-o", "TRIAL.csv|DATASET"),
    (["counterfactual", "{ds}/Raw/S1/Data/Jac/Motion/session_3/i_1.csv", "-o", "{ds}/Raw/S1/cf"], "counterfactual",
     "-o", "TRIAL.csv|DATASET"),
    (["calibrate", "{ds}", "-o", "{ds}/Raw/S1/model.json"], "calibrate", "-o", "data set DATASET"),
    (["simulate", "--user", "{ds}/Raw/S1/userInfo.json", "--target", "far", "--modality", "ts", "--iterations", "1",
      "-o", "{ds}/Raw/S1/Data"], "simulate", "-o", "data set of --user"),
    (["plot", "{ds}", "-o", "{ds}/Raw/figures"], "plot", "-o", "data set DATASET_ROOT"),
])
def test_an_output_inside_the_input_data_set_is_refused_before_any_work(dataset, capsys, argv, command, option,
                                                                       inside):
    before = _tree(dataset)
    args = [a.format(ds=dataset) for a in argv]
    assert main(args) == 2
    line = one_error(capsys, command)
    assert f"{option} {args[args.index(option) + 1]}: inside the input {inside}" in line, line
    assert _tree(dataset) == before  # nothing written, no cache, no staging folder


def test_an_output_folder_holding_the_input_is_refused_and_symlinks_are_resolved(dataset, tmp_path, capsys):
    assert main(["analyze", str(dataset), "-o", str(tmp_path)]) == 2
    assert f"-o {tmp_path}: holds the input data set DATASET_ROOT {dataset}" in one_error(capsys, "analyze")
    link = tmp_path / "link"
    link.symlink_to(dataset / "Raw" / "S1", target_is_directory=True)
    assert main(["analyze", str(dataset), "-o", str(link / "out")]) == 2
    assert "inside the input data set" in one_error(capsys, "analyze")
    claims = tmp_path / "mine" / "claims.json"
    claims.parent.mkdir()
    claims.write_text("[]")
    assert main(["report", str(dataset), "--claims", str(claims), "-o", str(claims.parent)]) == 2
    assert f"holds the input --claims {claims}" in one_error(capsys, "report")  # --force would replace it


def test_simulate_may_add_a_subject_beside_its_user_s_data(dataset, capsys):
    # -o is the data set itself: a new subject folder beside S1 (the VRProEP layout), not inside it
    assert main(["simulate", "--user", str(dataset / "Raw/S1/userInfo.json"), "--name", "Sim", "--target", "far",
                 "--modality", "ts", "--iterations", "1", "-o", str(dataset)]) == 0
    assert (dataset / "Raw/Sim/userInfo.json").is_file()


def _run(argv: list, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "toolkit.cli", *argv], cwd=ROOT, capture_output=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})


ENCODINGS = [{"PYTHONIOENCODING": "ascii"}, {"LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}]


@pytest.mark.parametrize("env", ENCODINGS, ids=["PYTHONIOENCODING=ascii", "C locale"])
def test_non_ascii_and_undecodable_paths_are_printed_safely(tmp_path, env):
    name = "d\u00e4t\u00e4-\u03b1".encode() + b"\xff"  # UTF-8 letters and a byte no encoding decodes
    out = os.fsencode(tmp_path) + b"/" + name
    done = _run(["urdf", "-o", out + b"/arm.urdf"], env)
    assert done.returncode == 0, done.stderr
    assert os.path.isfile(out + b"/arm.urdf")
    text = done.stdout.decode("ascii")  # nothing but ASCII reaches the stream
    assert "UnicodeEncodeError" not in done.stderr.decode("ascii", "replace")
    assert text.startswith("wrote ") and "\\udcff" in text and text.count("\n") == 1, text


def test_a_written_path_with_control_characters_is_printed_on_one_line(tmp_path):
    out = tmp_path / "arm\n\x1b[31mred.urdf"  # a newline and a terminal escape in the name
    done = _run(["urdf", "-o", os.fsencode(out)], {})
    assert done.returncode == 0, done.stderr
    assert out.is_file()
    text = done.stdout.decode()
    assert text.count("\n") == 1 and "\x1b" not in text, text
    assert text.startswith(f"wrote {tmp_path}/arm\\n\\x1b[31mred.urdf (subject "), text


@pytest.mark.parametrize("env", ENCODINGS, ids=["PYTHONIOENCODING=ascii", "C locale"])
def test_an_error_naming_a_strange_path_is_one_ascii_line(tmp_path, env):
    missing = os.fsencode(tmp_path) + "/n\u00e4\nme\x1b[31m".encode() + b"\xfe"
    done = _run(["analyze", missing, "-o", os.fsencode(tmp_path / "out")], env)
    assert done.returncode == 2
    err = done.stderr.decode("ascii")
    assert err.count("\n") == 1 and err.startswith("synergy analyze: error: DATASET_ROOT "), err
    assert "\\n" in err and "\\x1b" in err and "no such folder" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [
    ["simulate", "--user", "a\0b", "--target", "far", "--modality", "ts", "-o", "out"],
    ["replay", "{trial}", "-o", "a\0b.csv"],
    ["analyze", "data\0set", "-o", "out"],
], ids=["simulate --user", "replay -o", "analyze DATASET_ROOT"])
def test_a_path_with_a_nul_byte_is_a_usage_error(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    trial = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
    assert main([a.replace("{trial}", str(trial)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "holds a NUL byte; accepted: a file or folder path" in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_one_line_escapes_control_characters_only():
    assert one_line("a b\tc\nd\x1b\u00e4\udcff") == "a b\\tc\\nd\\x1b\u00e4\\udcff"


@pytest.mark.parametrize("argv, expected", [
    (["view", "--simulate", "far", "--speed", "nan"], "argument --speed: nan; accepted: a number in 0.01..100"),
    (["view", "--simulate", "far", "--speed", "0"], "argument --speed: 0; accepted"),
    (["view", "--simulate", "far", "--stop-after", "-1"],
     "argument --stop-after: -1; accepted: a number of seconds > 0"),
    (["view", "--simulate", "far", "--stop-after", "inf"], "argument --stop-after: inf; accepted"),
    (["preview", "--urdf", "x.urdf", "--duration", "0.1", "-o", "p.html"], "argument --duration: 0.1; accepted: "
     "a number in 0.5..600 s"),
])
def test_numbers_out_of_range_are_usage_errors(capsys, argv, expected):
    assert main(argv) == 2
    assert expected in one_error(capsys, argv[0])


def test_view_refuses_a_busy_port_before_building_the_scene(capsys, monkeypatch):
    import toolkit.cli.view as view_cli

    monkeypatch.setattr(view_cli, "_scene", lambda args: pytest.fail("the scene was built"))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        if port < 1024:  # pragma: no cover
            pytest.skip("the system gave a privileged port")
        assert main(["view", "--simulate", "far", "--port", str(port), "--stop-after", "1"]) == 2
    assert f"--port {port}: cannot listen on 127.0.0.1" in one_error(capsys, "view")


def test_plot_refuses_existing_figures_before_reading_the_logs(dataset, tmp_path, capsys, monkeypatch):
    from toolkit.viz import plots

    monkeypatch.setattr(plots, "last_trials", lambda *a, **k: pytest.fail("the logs were read"))
    out = tmp_path / "fig"
    out.mkdir()
    existing = out / plots.FIGURE_FILES["paths"].format(target="far")
    existing.write_bytes(b"png")
    assert main(["plot", str(dataset), "-o", str(out)]) == 2
    assert f"{existing}: exists; pass --force" in one_error(capsys, "plot")

"""A data set scan that hides nothing: unread folders and files are listed, duplicate iterations
refused naming both files, broken links / other modalities' logs / time not in seconds / empty
files are clear errors (or, with skip_bad, listed skips). Small fixture trees in tmp_path."""

from __future__ import annotations

import shutil

import pytest
from conftest import DATA

from toolkit.analysis.dataset import analyze
from toolkit.cli import main
from toolkit.errors import LogFormatError
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial

S1 = DATA / "vrproep" / "Raw" / "S1"


@pytest.fixture
def tree(tmp_path):
    """The copied S1 subject (six logs, userInfo, avatarInfo) under tmp_path/set/Raw/S1."""
    root = tmp_path / "set"
    shutil.copytree(S1, root / "Raw" / "S1")
    return root


def _session(root, folder="Jac", session=3):
    return root / "Raw" / "S1" / "Data" / folder / "Motion" / f"session_{session}"


def test_clean_tree_ignores_nothing(tree):
    files = find_trials(tree)
    assert len(files) == 6 and files.ignored == []


def test_every_unread_folder_and_file_is_listed_with_a_reason(tree):
    backup = _session(tree).parent / "session_2_backup"
    backup.mkdir()
    (backup / "i_1.csv").write_text("")  # as in the published set: one of its files is empty
    shutil.copy(_session(tree) / "i_1.csv", backup / "i_2.csv")
    stray = [tree / "Raw" / "notes.txt", tree / "Raw" / "S1" / "README.md", _session(tree) / ".DS_Store",
             _session(tree) / "i_1.csv.bak", _session(tree) / "i_x.csv", _session(tree).parent / "summary.csv",
             tree / "Raw" / "S1" / "Data" / "Jac" / "Notes.txt", tree / "Raw" / "S1" / "Data" / "readme.txt"]
    for p in stray:
        p.write_text("x")
    extra_dirs = [tree / "Raw" / "S1" / "Old", _session(tree) / "plots", tree / "Raw" / "S1" / "Data" / "Jac" / "Video"]
    for d in extra_dirs:
        d.mkdir()
    files = find_trials(tree)
    ignored = dict(files.ignored)
    assert set(ignored) == {backup, *stray, *extra_dirs}
    assert all(reason for reason in ignored.values())
    assert "session_<k>" in ignored[backup]
    assert len(files) == 6 and all(backup not in f.path.parents for f in files)


def test_ignored_entries_reach_the_analysis_result_and_the_cli_stderr(tree, tmp_path, capsys):
    backup = _session(tree).parent / "session_2_backup"
    backup.mkdir()
    (backup / "i_1.csv").write_text("")
    result = analyze(tree)
    assert [p for p, _ in result.ignored] == [backup]
    assert main(["analyze", str(tree), "-o", str(tmp_path / "out"), "--no-cache", "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert f"ignored {backup}" in err


@pytest.mark.parametrize("name", ["i_01.csv", "i_001.csv"])
def test_two_logs_of_one_iteration_are_refused_naming_both(tree, name):
    shutil.copy(_session(tree) / "i_1.csv", _session(tree) / name)
    with pytest.raises(LogFormatError) as err:
        find_trials(tree)
    message = str(err.value)
    assert str(_session(tree) / "i_1.csv") in message and str(_session(tree) / name) in message
    assert "iteration 1" in message


def test_the_same_iteration_in_data_and_jacobian_is_refused(tree):
    dest = tree / "Raw" / "S1" / "Jacobian" / "Jac" / "Motion" / "session_3"
    dest.mkdir(parents=True)
    shutil.copy(_session(tree) / "i_30.csv", dest / "i_30.csv")
    with pytest.raises(LogFormatError, match="two logs"):
        find_trials(tree)


def _break(tree, kind):
    """Make one bad log of ``kind``; return its path and a fragment of the expected message."""
    jac = _session(tree)
    if kind == "broken-link":
        path = jac / "i_5.csv"
        path.symlink_to(jac / "i_missing.csv")
        return path, "broken symbolic link"
    if kind == "empty":
        path = jac / "i_5.csv"
        path.write_text("")
        return path, "empty file"
    if kind == "emg-in-jac":
        path = jac / "i_5.csv"
        shutil.copy(_session(tree, "EMG") / "i_20.csv", path)
        return path, "modality EP"
    if kind == "able-in-jac":
        path = jac / "i_5.csv"
        shutil.copy(_session(tree, "Able") / "i_19.csv", path)
        return path, "modality AB"
    if kind == "jac-in-able":
        path = _session(tree, "Able") / "i_5.csv"
        shutil.copy(jac / "i_1.csv", path)
        return path, "EMG, Jac or Lin"
    if kind == "time-in-ms":
        path = jac / "i_5.csv"
        lines = (jac / "i_1.csv").read_text().splitlines()
        rows = [line.split(",") for line in lines[1:]]
        for r in rows:
            r[1] = repr(float(r[1]) * 1000.0)
        path.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
        return path, "is the time column in seconds"
    raise AssertionError(kind)


KINDS = ["broken-link", "empty", "emg-in-jac", "able-in-jac", "jac-in-able", "time-in-ms"]


@pytest.mark.parametrize("kind", KINDS)
def test_bad_log_is_a_log_format_error_naming_the_file(tree, kind):
    path, fragment = _break(tree, kind)
    assert path in [f.path for f in find_trials(tree)]  # found, not silently passed over
    with pytest.raises(LogFormatError, match=fragment) as err:
        read_trial(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("kind", KINDS)
def test_analysis_stops_on_a_bad_log_or_lists_it_as_skipped(tree, kind):
    path, fragment = _break(tree, kind)
    with pytest.raises(LogFormatError, match=fragment):
        analyze(tree)
    result = analyze(tree, skip_bad=True)
    assert [p for p, _ in result.skipped] == [path] and fragment in result.skipped[0][1]
    assert len(result.trials) == 6


def test_cli_analyze_reports_a_broken_link_in_one_line(tree, tmp_path, capsys):
    path, _ = _break(tree, "broken-link")
    assert main(["analyze", str(tree), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.split("\n") if "error" in line]
    assert len(errors) == 1 and str(path) in errors[0] and "Traceback" not in err
    assert main(["analyze", str(tree), "-o", str(tmp_path / "out2"), "--skip-bad", "--no-figures"]) == 0
    assert f"skipped {path}" in capsys.readouterr().err


@pytest.mark.parametrize("scale", [1.0 / 60.0, 60.0])
def test_time_spacing_far_from_the_platform_step_is_refused(tree, scale):
    jac = _session(tree)
    lines = (jac / "i_1.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for r in rows:
        r[1] = repr(float(r[1]) * scale)
    (jac / "i_5.csv").write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    with pytest.raises(LogFormatError, match="1/90 s"):
        read_trial(jac / "i_5.csv")


def test_a_log_that_is_a_directory_is_listed_not_read(tree):
    (_session(tree) / "i_7.csv").mkdir()
    files = find_trials(tree)
    assert (_session(tree) / "i_7.csv") in dict(files.ignored)
    with pytest.raises(LogFormatError, match="directory"):
        read_trial(_session(tree) / "i_7.csv")

"""Bad selections and bad logs end in one line naming the option or the file, the value and what is
accepted (exit 2), never a traceback, and nothing named is dropped: too-short logs in every command
that reads them, cells Python's float() takes but the log parsers refuse, a data set whose every log
is bad under --skip-bad, and the trial selection of `synergy counterfactual`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from tests.conftest import DATA, one_error
from toolkit.cli import main
from toolkit.errors import LogFormatError
from toolkit.recordings.reconstruct import min_samples, reconstruct
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial, read_trials

RAW = DATA / "vrproep/Raw/S1"
USER = RAW / "userInfo.json"
TS_LOG = RAW / "Data/Jac/Motion/session_3/i_1.csv"  # loc 3: target high
JS_LOG = RAW / "Data/Lin/Motion/session_3/i_2.csv"
AB_LOG = RAW / "Data/Able/Motion/session_3/i_19.csv"


def put(root: Path, subject: str, folder: str, session: int, name: str, text: str) -> Path:
    """A log ``text`` at ``root/Raw/<subject>/Data/<folder>/Motion/session_<session>/<name>``, with the
    subject's userInfo.json (S1's)."""
    log = root / "Raw" / subject / "Data" / folder / "Motion" / f"session_{session}" / name
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text(text)
    if not (root / "Raw" / subject / "userInfo.json").exists():
        shutil.copy(USER, root / "Raw" / subject / "userInfo.json")
    return log


def rows(src: Path, n: int) -> str:
    """The header and the first ``n`` data rows of the log ``src``."""
    return "".join(src.read_text().splitlines(keepends=True)[: n + 1])


# --- 1, 2: logs too short to reconstruct or to draw ----------------------------------------------

@pytest.mark.parametrize("n", [1, 3])
def test_counterfactual_names_a_too_short_log(tmp_path, capsys, n):
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", rows(TS_LOG, n))
    assert main(["counterfactual", str(tmp_path / "set"), "-o", str(tmp_path / "cf"), "--no-cache"]) == 2
    line = one_error(capsys, "counterfactual", also=("skipped ",))
    assert f"{log}: the log is too short: {n} sample(s)" in line and "needs at least 4" in line, line


def test_counterfactual_skip_bad_lists_a_too_short_log(tmp_path, capsys):
    root = tmp_path / "set"
    put(root, "S1", "Jac", 3, "i_1.csv", TS_LOG.read_text())
    short = put(root, "S1", "Jac", 3, "i_2.csv", rows(TS_LOG, 3))
    out = tmp_path / "cf"
    assert main(["counterfactual", str(root), "-o", str(out), "--no-cache", "--skip-bad", "--synergy", "planar"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"skipped {short}: {short}: the log is too short: 3 sample(s)" in err, err
    assert set(pd.read_csv(out / "stretches.csv")["iteration"]) == {1}


def test_counterfactual_skip_bad_says_when_every_log_was_bad(tmp_path, capsys):
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", rows(TS_LOG, 3))
    assert main(["counterfactual", str(tmp_path / "set"), "-o", str(tmp_path / "cf"), "--skip-bad"]) == 2
    err = capsys.readouterr().err
    assert f"skipped {log}: {log}: the log is too short" in err
    assert err.splitlines()[-1].endswith("every selected trial log was bad (1 skipped, listed above); nothing to "
                                         "replay"), err


@pytest.mark.parametrize("n", [1, 3])
def test_view_counterfactual_names_a_too_short_log(tmp_path, capsys, n):
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", rows(TS_LOG, n))
    assert main(["view", "--counterfactual", str(log), "--stop-after", "0.1"]) == 2
    line = one_error(capsys, "view", also=("skipped ",))
    assert f"{log}: the log is too short: {n} sample(s); reconstructing a TS trial needs at least 4" in line, line


@pytest.mark.parametrize(("src", "folder", "lag", "n", "ok"), [
    (TS_LOG, "Jac", 2, 3, False), (TS_LOG, "Jac", 2, 4, True), (TS_LOG, "Jac", 0, 1, False),
    (TS_LOG, "Jac", 0, 2, True), (AB_LOG, "Able", 2, 2, False), (AB_LOG, "Able", 2, 3, True),
])
def test_reconstruct_needs_exactly_its_minimum(tmp_path, src, folder, lag, n, ok):
    log = put(tmp_path / "set", "S1", folder, 3, src.name, rows(src, n))
    trial, subject = read_trial(log), read_subject(USER)
    assert (n >= min_samples(trial.modality, lag)) == ok
    if ok:
        assert reconstruct(trial, subject, hand_lag=lag).q.shape[0] == n
    else:
        with pytest.raises(LogFormatError, match=rf"the log is too short: {n} sample\(s\)") as exc:
            reconstruct(trial, subject, hand_lag=lag)
        assert str(exc.value).startswith(f"{log}: ")


def test_plot_names_a_one_row_log(tmp_path, capsys):
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", rows(TS_LOG, 1))
    assert main(["plot", str(tmp_path / "set"), "--target", "high", "-o", str(tmp_path / "fig")]) == 2
    line = one_error(capsys, "plot", also=("skipped ",))
    assert line.endswith(f"{log}: the log is too short: 1 sample(s); a figure needs at least 2"), line


# --- 3: cells float() takes and the parsers refuse ------------------------------------------------

def _with_cell(text: str, line: int, col: int, cell: str) -> str:
    lines = text.split("\n")
    cells = lines[line - 1].split(",")
    cells[col] = cell
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines)


@pytest.mark.parametrize("cell", ["1_0", "0.1_5", "\u0661", "\uff11.5"])
def test_every_reader_names_the_cell_float_takes_but_the_parser_refuses(tmp_path, capsys, cell):
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", _with_cell(TS_LOG.read_text(), 6, 3, cell))
    want = f"{log}: line 6, column bDotUA: {cell!r} is not a number"
    with pytest.raises(LogFormatError) as exc:
        read_trial(log)
    assert str(exc.value) == want
    assert str(read_trials([log])[0]) == want
    assert main(["plot", str(tmp_path / "set"), "--target", "high", "-o", str(tmp_path / "fig")]) == 2
    assert one_error(capsys, "plot", also=("skipped ",)).endswith(want)


def test_diagnosis_counts_lines_as_the_parser_does(tmp_path):
    # A form feed in a cell is a space to the parser, not a line break: the bad cell is on line 6.
    text = _with_cell(TS_LOG.read_text(), 3, 4, "0.5\f")
    log = put(tmp_path / "set", "S1", "Jac", 3, "i_1.csv", _with_cell(text, 6, 3, "1_0"))
    with pytest.raises(LogFormatError) as exc:
        read_trial(log)
    assert str(exc.value) == f"{log}: line 6, column bDotUA: '1_0' is not a number"


# --- 4: --skip-bad when every log is bad ----------------------------------------------------------

@pytest.mark.parametrize("cmd", ["analyze", "report"])
def test_every_log_bad_names_the_first_and_why(tmp_path, capsys, cmd):
    root = tmp_path / "set"
    first = put(root, "S1", "Jac", 3, "i_1.csv", TS_LOG.read_text())
    put(root, "S1", "Lin", 3, "i_2.csv", JS_LOG.read_text())
    info = json.loads(USER.read_text(encoding="utf-8-sig"))
    del info["forearmLength"]
    (root / "Raw/S1/userInfo.json").write_text(json.dumps(info))
    assert main([cmd, str(root), "-o", str(tmp_path / "out"), "--skip-bad", "--no-cache"]) == 2
    line = one_error(capsys, cmd)
    assert f"every trial log was bad (2 skipped); nothing to analyse; the first skipped: {first}: " in line, line
    assert line.endswith(f"{root / 'Raw/S1/userInfo.json'}: missing field(s) forearmLength"), line


def test_every_log_unreadable_names_the_first_once(tmp_path, capsys):
    root = tmp_path / "set"
    first = put(root, "S1", "Jac", 3, "i_1.csv", rows(TS_LOG, 1))
    put(root, "S1", "Lin", 3, "i_2.csv", "")
    assert main(["analyze", str(root), "-o", str(tmp_path / "out"), "--skip-bad", "--no-cache"]) == 2
    line = one_error(capsys, "analyze", also=("skipped ",))
    assert line.endswith(f"{root}: every trial log was bad (2 skipped); nothing to analyse; the first skipped: "
                         f"{first}: the log is too short: 1 sample(s); a reach needs at least 3"), line


# --- 5: the selection of synergy counterfactual ---------------------------------------------------

@pytest.fixture
def two_subjects(tmp_path) -> Path:
    """S1: TS in sessions 1 and 3, JS in session 3; S2: TS in session 3."""
    root = tmp_path / "set"
    put(root, "S1", "Jac", 1, "i_1.csv", TS_LOG.read_text())
    put(root, "S1", "Jac", 3, "i_1.csv", TS_LOG.read_text())
    put(root, "S1", "Lin", 3, "i_2.csv", JS_LOG.read_text())
    put(root, "S2", "Jac", 3, "i_1.csv", TS_LOG.read_text())
    return root


@pytest.mark.parametrize(("options", "message"), [
    (["--subjects", "S1,S9"], "subjects: subject(s) S9 not in the data set; found S1, S2"),
    (["--sessions", "3,99"], "--sessions: no session 99 among the EP, TS, JS trial logs in the data set; "
                             "found session(s) 1, 3"),
    (["--sessions=-1"], "--sessions: no session -1 among the EP, TS, JS trial logs in the data set; "
                        "found session(s) 1, 3"),
    (["--subjects", "S2", "--sessions", "1"], "--sessions: no session 1 among the EP, TS, JS trial logs of "
                                              "subject(s) S2; found session(s) 3"),
    (["--subjects", "S1,S2", "--sessions", "1"], "--subjects: S2 has no EP, TS, JS trial logs in session(s) 1; "
                                                 "found them for S1"),
    (["--modalities", "TS,EP"], "--modalities: no EP trial logs in the data set; found TS, JS"),
    (["--subjects", "S2", "--modalities", "JS"], "--modalities: no JS trial logs of subject(s) S2; found TS"),
    (["--modalities", "TS,AB"], "--modalities: 'TS,AB'; accepted: TS, JS, EP"),
])
def test_counterfactual_selection_drops_nothing(two_subjects, tmp_path, capsys, options, message):
    assert main(["counterfactual", str(two_subjects), "-o", str(tmp_path / "cf"), *options]) == 2
    line = one_error(capsys, "counterfactual", also=("skipped ",))
    assert line.startswith(f"synergy counterfactual: error: {message}"), line
    assert not (tmp_path / "cf/stretches.csv").exists()


def test_counterfactual_selection_applies_every_option(two_subjects, tmp_path, capsys):
    out = tmp_path / "cf"
    assert main(["counterfactual", str(two_subjects), "-o", str(out), "--subjects", "S1", "--sessions", "1",
                 "--modalities", "ts", "--synergy", "planar"]) == 0
    table = pd.read_csv(out / "stretches.csv")
    assert set(zip(table["subject"], table["session"], table["modality"], strict=True)) == {("S1", 1, "TS")}


@pytest.mark.parametrize(("options", "named"), [
    (["--subjects", "S2"], "--subjects: selects"), (["--modalities", "JS"], "--modalities: selects"),
    (["--sessions", "3"], "--sessions: selects"),
    (["--subjects", "S1", "--sessions", "3"], "--subjects, --sessions: select"),
])
def test_counterfactual_refuses_a_selection_with_one_trial_file(tmp_path, capsys, options, named):
    assert main(["counterfactual", str(TS_LOG), "-o", str(tmp_path / "cf"), *options]) == 2
    line = one_error(capsys, "counterfactual", also=("skipped ",))
    assert line.startswith(f"synergy counterfactual: error: {named} trial logs in a data set folder; {TS_LOG} is a "
                           "single trial file"), line
    assert not (tmp_path / "cf").exists()

"""``read_trials``, the batch reader of the analysis: every value and every error equal to
``read_trial``'s, file by file, on clean logs, on logs edited cell by cell, and on the shared data."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import toolkit.recordings.vrproep as vrproep
from tests.conftest import require_shared
from toolkit.errors import LogFormatError
from toolkit.recordings.trial import Tracker, Trial
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import iter_trials, read_trial, read_trials

S1 = Path(__file__).resolve().parent / "data" / "vrproep" / "Raw" / "S1"
LOGS = sorted(S1.glob("Data/*/Motion/session_*/i_*.csv"))


def _same_array(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return (a.dtype == b.dtype and a.shape == b.shape and a.strides == b.strides
            and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes())


def _same(a, b) -> bool:
    """Bit-equal trials (every array with its dtype, shape and layout), or errors with the same text."""
    if isinstance(a, LogFormatError) or isinstance(b, LogFormatError):
        return type(a) is type(b) and str(a) == str(b)
    assert isinstance(a, Trial) and isinstance(b, Trial)
    for f in dataclasses.fields(Trial):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "trackers":
            if x.keys() != y.keys() or not all(
                    _same_array(getattr(x[k], g.name), getattr(y[k], g.name))
                    for k in x for g in dataclasses.fields(Tracker)):
                return False
        elif f.name == "extra":
            if x.keys() != y.keys() or not all(_same_array(x[k], y[k]) for k in x):
                return False
        elif isinstance(x, np.ndarray) or x is None:
            if not _same_array(x, y):
                return False
        elif x != y:
            return False
    return True


def _alone(path) -> Trial | LogFormatError:
    try:
        return read_trial(path)
    except LogFormatError as exc:
        return exc


def _copy_logs(root: Path) -> list[Path]:
    shutil.copytree(S1, root / "Raw" / "S1")
    return sorted((root / "Raw" / "S1").glob("Data/*/Motion/session_*/i_*.csv"))


def test_clean_logs_are_parsed_in_one_batch_and_equal_read_trial(monkeypatch):
    expected = [read_trial(p) for p in LOGS]
    calls = []
    real = vrproep.read_trial
    monkeypatch.setattr(vrproep, "read_trial", lambda *a, **k: calls.append(a) or real(*a, **k))
    got = read_trials([str(p) for p in LOGS])
    assert calls == []  # no log left the batch
    assert len(got) == len(LOGS) and all(_same(a, b) for a, b in zip(got, expected, strict=True))


def test_values_with_17_significant_digits_are_read_correctly_rounded(tmp_path):
    """The batch's float conversion is correctly rounded, as loadtxt's (a pandas whose C reader
    is not would fail here: its older converter is off by an ulp on long mantissas)."""
    path = _copy_logs(tmp_path)[0]
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    k = header.index("xHand")
    rng = np.random.default_rng(3)
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        cells[k] = repr(float(cells[k]) + float(rng.normal(0, 1e-3)))
        rows.append(",".join(cells))
    path.write_text("\n".join([lines[0], *rows]) + "\n")
    (got,) = read_trials([path])
    assert isinstance(got, Trial)
    np.testing.assert_array_equal(got.hand[:, 0], [float(r.split(",")[k]) for r in rows])
    assert _same(got, read_trial(path))


def test_one_bad_log_in_a_batch_leaves_the_others_read(tmp_path):
    paths = _copy_logs(tmp_path)
    jac = [p for p in paths if "/Jac/" in str(p)]
    lines = jac[0].read_text().splitlines()
    cells = lines[4].split(",")
    cells[3] = "NaN"
    jac[0].write_text("\n".join([*lines[:4], ",".join(cells), *lines[5:]]) + "\n")
    got = read_trials(paths)
    assert isinstance(got[paths.index(jac[0])], LogFormatError)
    assert "line 5, column bDotUA: 'NaN' is not finite" in str(got[paths.index(jac[0])])
    assert all(_same(a, _alone(p)) for a, p in zip(got, paths, strict=True))
    assert sum(isinstance(a, Trial) for a in got) == len(paths) - 1


def test_errors_of_missing_and_foreign_files_are_read_trials(tmp_path):
    paths = _copy_logs(tmp_path)
    missing = paths[0].with_name("i_99.csv")
    folder = paths[0].with_name("i_98.csv")
    folder.mkdir()
    outside = tmp_path / "loose.csv"
    shutil.copy(paths[0], outside)
    batch = [missing, paths[1], folder, outside, 42]
    got = read_trials(batch)
    for result, path in zip(got, batch, strict=True):
        assert _same(result, _alone(path))
    assert isinstance(got[1], Trial)


# Edits of one cell, row or line ending of the second of three logs with the same header: the
# batch must give read_trial's values or error for each of the three.
_TOKENS = ["0", "-0", "1e5", "1E+05", "2.5e-16", ".5", "5.", "+1.25", " 1.0", "1.0 ", "\t2", "1e", "e5", "--1",
           "1-2", ".", "-", "", "NaN", "nan", "inf", "-inf", "1e999", "0x10", "1_000", "True", "False", "true",
           "TRUE", "1", "0", '"1.0"', "1,0", "#", "é", "١", "0.1000000000000000055511151231257827",
           "123456789012345678901234567890.5",
           # pandas 3.1 rounds these inexactly (about 1 in 5 such values): the batch must leave them
           " +1.245910947253065e-17", " +12961363369276.945", "+1.5922500991447771e-18"]


def _edit_cell(lines: list[str], row: int, col: int, token: str) -> list[str]:
    cells = lines[row].split(",")
    cells[col % len(cells)] = token
    return [*lines[:row], ",".join(cells), *lines[row + 1:]]


_EDITS = st.one_of(
    st.tuples(st.just("cell"), st.integers(1, 40), st.integers(0, 60), st.sampled_from(_TOKENS)),
    st.tuples(st.just("cell"), st.integers(1, 40), st.integers(0, 60),
              st.text(alphabet="0123456789.+-eE", min_size=1, max_size=8)),
    st.tuples(st.just("enable"), st.integers(1, 40), st.sampled_from(["true", "TRUE", "1", "0", "", " True", "T"])),
    st.tuples(st.just("blank"), st.integers(1, 40)),
    st.tuples(st.just("short"), st.integers(1, 40)),
    st.tuples(st.just("long"), st.integers(1, 40)),
    st.tuples(st.just("crlf")),
    st.tuples(st.just("lone_cr"), st.integers(0, 40)),  # 0: in the header line
    st.tuples(st.just("bom")),
    st.tuples(st.just("no_final_newline")),
    st.tuples(st.just("header_only")),
)


def _apply(text: str, edit) -> str:
    lines = text.splitlines()
    kind = edit[0]
    if kind == "cell":
        lines = _edit_cell(lines, edit[1], edit[2], edit[3])
    elif kind == "enable":
        lines = _edit_cell(lines, edit[1], lines[0].split(",").index("enable"), edit[2])
    elif kind == "blank":
        lines.insert(edit[1], "")
    elif kind == "short":
        lines[edit[1]] = lines[edit[1]].rsplit(",", 1)[0]
    elif kind == "long":
        lines[edit[1]] += ",1"
    elif kind == "crlf":
        return "\r\n".join(lines) + "\r\n"
    elif kind == "lone_cr":
        lines[edit[1]] = lines[edit[1]] + "\r" + lines[edit[1]]
    elif kind == "bom":
        return "\ufeff" + "\n".join(lines) + "\n"
    elif kind == "no_final_newline":
        return "\n".join(lines)
    elif kind == "header_only":
        return lines[0] + "\n"
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def jac_texts() -> list[str]:
    return [p.read_text() for p in LOGS if "/Jac/" in str(p)]


def _check_edit(root: Path, jac_texts: list[str], edit) -> None:
    folder = root / "Raw" / "S1" / "Data" / "Jac" / "Motion" / "session_1"
    folder.mkdir(parents=True)
    shutil.copy(S1 / "userInfo.json", root / "Raw" / "S1" / "userInfo.json")
    paths = [folder / f"i_{k}.csv" for k in (1, 2, 3)]
    texts = [jac_texts[0], _apply(jac_texts[1 % len(jac_texts)], edit), jac_texts[0]]
    for path, text in zip(paths, texts, strict=True):
        path.write_bytes(text.encode())
    got = read_trials(paths)
    for result, path in zip(got, paths, strict=True):
        assert _same(result, _alone(path)), (edit, result)
    assert isinstance(got[0], Trial) and isinstance(got[2], Trial)


@pytest.mark.parametrize("token", _TOKENS)
def test_a_cell_edited_to_each_token_reads_as_read_trial_reads_it(tmp_path, jac_texts, token):
    for col in (0, 17, 33):  # loc, a tracker channel, a hand coordinate
        _check_edit(tmp_path / str(col), jac_texts, ("cell", 7, col, token))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edit=_EDITS)
def test_an_edited_log_reads_as_read_trial_reads_it(tmp_path_factory, jac_texts, edit):
    _check_edit(tmp_path_factory.mktemp("batch"), jac_texts, edit)


def _batch_as_read_trial_reads_it(batch: list[Path]) -> list[tuple[Path, str | None]]:
    """``(path, what differs or None)`` for each log of ``batch`` read by ``read_trials`` and by ``read_trial``."""
    out = []
    for result, path in zip(read_trials(batch), batch, strict=True):
        if not isinstance(result, Trial):
            out.append((path, repr(result)))
        else:
            out.append((path, None if _same(result, read_trial(path)) else "differs from read_trial"))
    return out


def test_every_shared_log_reads_as_read_trial_reads_it():
    from toolkit.runtime.executor import map_tasks

    files = find_trials(require_shared("data", "vrproep"))
    paths = [f.path for f in files]
    batches = [paths[start:start + 60] for start in range(0, len(paths), 60)]  # the analysis' batch size
    checked = [row for rows in map_tasks(_batch_as_read_trial_reads_it, batches, chunksize=1) for row in rows]
    assert [path for path, _ in checked] == paths
    for path, problem in checked:  # on the toolkit's local pool; each batch compared where it was read
        assert problem is None, (path, problem)


def _nan_in_one_log(root: Path) -> Path:
    path = next(p for p in _copy_logs(root) if "/Jac/" in str(p))
    lines = path.read_text().splitlines()
    cells = lines[9].split(",")
    cells[5] = "nan"
    path.write_text("\n".join([*lines[:9], ",".join(cells), *lines[10:]]) + "\n")
    return path


def test_plot_loader_stops_at_a_bad_log_naming_it(tmp_path):
    from toolkit.viz.plots import last_trials

    path = _nan_in_one_log(tmp_path)
    with pytest.raises(LogFormatError, match=f"{path}: line 10, column aUA: 'nan' is not finite"):
        last_trials(tmp_path, read_trial(LOGS[0]).target)


def test_calibration_stops_at_a_bad_log_naming_it(tmp_path):
    from planners.calibrate import calibrate

    path = _nan_in_one_log(tmp_path)
    with pytest.raises(LogFormatError, match=f"{path}: line 10, column aUA: 'nan' is not finite"):
        calibrate(tmp_path)


def test_a_batch_over_its_byte_budget_is_parsed_in_parts_with_the_same_results(monkeypatch):
    import pandas as pd

    expected = [read_trial(p) for p in LOGS]
    calls = []
    real = pd.read_csv
    monkeypatch.setattr(pd, "read_csv", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(vrproep, "BATCH_BYTES", 1)  # every log its own call
    got = read_trials(LOGS)
    assert len(calls) == len(LOGS)
    assert all(_same(a, b) for a, b in zip(got, expected, strict=True))


def test_a_single_path_instead_of_a_list_is_refused_naming_it():
    with pytest.raises(LogFormatError, match="expected a list of log paths, got the single path"):
        read_trials(str(LOGS[0]))
    with pytest.raises(LogFormatError, match="expected a list of log paths, got the single path"):
        next(iter_trials(str(LOGS[0])))
    assert _same(read_trials(p for p in LOGS[:2])[1], read_trial(LOGS[1]))  # any iterable

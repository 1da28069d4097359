"""VRProEP log layer: values against an independent csv-module read, layouts, round trip, bad input."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import require_shared
from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError, OutputExistsError
from toolkit.protocol import MODALITIES, MODALITY_FOLDERS, TARGETS
from toolkit.recordings.log_format import COLUMNS
from toolkit.recordings.log_writer import write_trial
from toolkit.recordings.subject_files import find_avatar_info, find_user_info, read_subject, write_subject
from toolkit.recordings.trial_files import TrialFile, find_trials, parse_trial_path, trial_path
from toolkit.recordings.vrproep import read_trial

DATA = Path(__file__).resolve().parent / "data" / "vrproep"
S1 = DATA / "Raw" / "S1"

FILES = {
    "TS": ["Jac/Motion/session_3/i_1.csv", "Jac/Motion/session_3/i_30.csv"],
    "JS": ["Lin/Motion/session_3/i_2.csv", "Lin/Motion/session_3/i_25.csv"],
    "EP": ["EMG/Motion/session_3/i_20.csv"],
    "AB": ["Able/Motion/session_3/i_19.csv"],
}
CASES = [(m, S1 / "Data" / rel) for m, rels in FILES.items() for rel in rels]
JAC = S1 / "Data" / FILES["TS"][0]


def _csv_read(path: Path) -> dict[str, list[str]]:
    """Independent reader: column name -> list of cell strings."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    return {name: [row[k] for row in body] for k, name in enumerate(header)}


def _floats(cells: list[str]) -> np.ndarray:
    return np.array([float(c) for c in cells])


def _shared_root() -> Path:
    return require_shared("data", "vrproep")


def _trial_dir(root: Path, folder: str = "Jac", subject: str = "S1", session: int = 1) -> Path:
    d = root / "Raw" / subject / "Data" / folder / "Motion" / f"session_{session}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _broken(tmp_path: Path, text: str, folder: str = "Jac") -> Path:
    path = _trial_dir(tmp_path, folder) / "i_1.csv"
    path.write_text(text)
    return path


def _jac_lines() -> list[str]:
    return JAC.read_text().splitlines(keepends=True)


# --- layouts -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("modality", "path"), CASES)
def test_column_constants_equal_the_recorded_headers(modality, path):
    assert tuple(path.read_text().splitlines()[0].split(",")) == COLUMNS[modality]


@pytest.mark.realdata
def test_every_shared_log_has_the_header_of_its_modality():
    for f in find_trials(_shared_root()):
        with open(f.path) as fh:
            assert tuple(fh.readline().rstrip("\n").split(",")) == COLUMNS[f.modality], f.path


# --- values ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(("modality", "path"), CASES)
def test_read_trial_values_equal_an_independent_csv_read(modality, path):
    cells = _csv_read(path)
    trial = read_trial(path)
    n = len(cells["t"])
    assert trial.n == n
    assert trial.modality == modality
    assert (trial.subject, trial.session, trial.iteration) == ("S1", 3, int(path.stem[2:]))
    assert trial.source == path
    assert trial.target == TARGETS[int(cells["loc"][0])]
    np.testing.assert_array_equal(trial.t, _floats(cells["t"]))
    np.testing.assert_array_equal(trial.hand[:, 2], _floats(cells["zHand"]))
    expected_b = [math.radians(float(c)) for c in cells["bHand"]]
    np.testing.assert_allclose(trial.hand_orientation[:, 1], expected_b, rtol=1e-15, atol=0)
    ua, sh, ub = trial.trackers["upper_arm"], trial.trackers["acromion"], trial.trackers["c7"]
    np.testing.assert_array_equal(ua.angular_velocity[:, 0], _floats(cells["aDotUA"]))
    np.testing.assert_array_equal(ua.angles[:, 2], _floats(cells["gUA"]))
    np.testing.assert_array_equal(sh.angles[:, 1], _floats(cells["bSH"]))
    np.testing.assert_array_equal(ub.position[:, 1], _floats(cells["yUB"]))
    np.testing.assert_array_equal(trial.c7, ub.position)
    if modality == "AB":
        assert set(trial.trackers) == {"upper_arm", "forearm", "acromion", "c7"}
        np.testing.assert_array_equal(trial.trackers["forearm"].position[:, 0], _floats(cells["xE"]))
        assert trial.elbow_angle is None and trial.enable is None and trial.emg is None
    else:
        assert set(trial.trackers) == {"upper_arm", "acromion", "c7"}
        np.testing.assert_array_equal(trial.elbow_angle, _floats(cells["qE"]))
        np.testing.assert_array_equal(trial.elbow_velocity, _floats(cells["qDotE"]))
        assert trial.enable.dtype == bool
        assert trial.enable.tolist() == [c == "True" for c in cells["enable"]]
    if modality == "EP":
        np.testing.assert_array_equal(trial.emg[:, 1], _floats(cells["emgB"]))
    else:
        assert trial.emg is None
    assert trial.extra == {}


def test_enable_flag_toggles_in_the_copied_jac_trial():
    # i_30 was picked because its interface is switched on and off: both values must survive parsing.
    trial = read_trial(S1 / "Data" / FILES["TS"][1])
    assert trial.enable.any() and not trial.enable.all()


def test_unknown_extra_column_is_kept_in_extra(tmp_path):
    lines = _jac_lines()
    text = lines[0].rstrip("\n") + ",foo\n" + "".join(
        line.rstrip("\n") + f",{k}.5\n" for k, line in enumerate(lines[1:])
    )
    trial = read_trial(_broken(tmp_path, text))
    np.testing.assert_array_equal(trial.extra["foo"], np.arange(len(lines) - 1) + 0.5)
    np.testing.assert_array_equal(trial.elbow_angle, read_trial(JAC).elbow_angle)


def test_columns_are_found_by_name_not_position(tmp_path):
    cells = _csv_read(JAC)
    names = list(reversed(list(cells)))
    text = ",".join(names) + "\n" + "".join(
        ",".join(cells[name][k] for name in names) + "\n" for k in range(len(cells["t"]))
    )
    shuffled, original = read_trial(_broken(tmp_path, text)), read_trial(JAC)
    np.testing.assert_array_equal(shuffled.t, original.t)
    np.testing.assert_array_equal(shuffled.hand_orientation, original.hand_orientation)
    np.testing.assert_array_equal(shuffled.trackers["acromion"].angles, original.trackers["acromion"].angles)
    np.testing.assert_array_equal(shuffled.enable, original.enable)


def test_windows_line_endings_and_byte_order_mark_read_the_same(tmp_path):
    path = _trial_dir(tmp_path) / "i_1.csv"
    path.write_bytes(b"\xef\xbb\xbf" + JAC.read_bytes().replace(b"\n", b"\r\n"))
    crlf, original = read_trial(path), read_trial(JAC)
    np.testing.assert_array_equal(crlf.t, original.t)
    np.testing.assert_array_equal(crlf.hand_orientation, original.hand_orientation)
    np.testing.assert_array_equal(crlf.enable, original.enable)


def test_s16_layout_is_read_and_found(tmp_path):
    d = tmp_path / "Raw" / "S16" / "Jacobian" / "Jac" / "Motion" / "session_1"
    d.mkdir(parents=True)
    shutil.copy(JAC, d / "i_1.csv")
    (tmp_path / "Raw" / "S16" / "avatarInfo_Transradial.json").write_text("{}")
    trial = read_trial(d / "i_1.csv")
    assert (trial.subject, trial.modality, trial.session, trial.iteration) == ("S16", "TS", 1, 1)
    np.testing.assert_array_equal(trial.hand, read_trial(JAC).hand)
    assert find_trials(tmp_path) == [TrialFile(d / "i_1.csv", "S16", "TS", 1, 1)]
    assert [p.name for p in find_avatar_info(tmp_path / "Raw" / "S16")] == ["avatarInfo_Transradial.json"]


def test_file_outside_the_layout_needs_a_modality(tmp_path):
    path = tmp_path / "loose.csv"
    shutil.copy(JAC, path)
    with pytest.raises(LogFormatError, match="loose.csv"):
        read_trial(path)
    trial = read_trial(path, modality="TS")
    assert (trial.modality, trial.subject, trial.session, trial.iteration) == ("TS", "", 0, 0)


def test_modality_disagreeing_with_the_folder_is_refused():
    with pytest.raises(LogFormatError, match="i_1.csv"):
        read_trial(JAC, modality="JS")


# --- subjects --------------------------------------------------------------------------------------


def test_read_subject_is_subject_from_vrproep():
    path = find_user_info(S1)
    info = json.loads(path.read_text())
    subject = read_subject(path)
    assert subject == Subject.from_vrproep(path)
    assert subject.upper_arm_length == info["upperArmLength"]
    assert subject.l_l == pytest.approx(info["forearmLength"] + info["handLength"] / 2)
    assert find_avatar_info(S1) == [S1 / "avatarInfo.json"]


def test_write_subject_reads_back_equal(tmp_path):
    subject = Subject(1.7, 0.3, 0.25, 0.18, side="left", name="P3")
    path = write_subject(subject, tmp_path / "userInfo.json")
    assert read_subject(path) == Subject(1.7, 0.3, 0.25, 0.18, side="left", name="P3")
    with pytest.raises(OutputExistsError):
        write_subject(subject, path)


def test_find_user_info_missing_names_the_file(tmp_path):
    with pytest.raises(LogFormatError, match="userInfo.json"):
        find_user_info(tmp_path)


# --- finding trials --------------------------------------------------------------------------------


def test_find_trials_sorts_numerically_not_lexically(tmp_path):
    for subject, session, iteration in [("S10", 1, 1), ("S2", 2, 10), ("S2", 2, 2), ("S2", 1, 3)]:
        for folder in ("Lin", "Able"):
            shutil.copy(JAC, _trial_dir(tmp_path, folder, subject, session) / f"i_{iteration}.csv")
    keys = [(f.subject, f.modality, f.session, f.iteration) for f in find_trials(tmp_path)]
    assert keys == [
        ("S2", "AB", 1, 3), ("S2", "AB", 2, 2), ("S2", "AB", 2, 10),
        ("S2", "JS", 1, 3), ("S2", "JS", 2, 2), ("S2", "JS", 2, 10),
        ("S10", "AB", 1, 1), ("S10", "JS", 1, 1),
    ]


def test_find_trials_over_the_copied_data():
    found = find_trials(DATA)
    assert [(f.modality, f.iteration) for f in found] == [
        ("AB", 19), ("EP", 20), ("TS", 1), ("TS", 30), ("JS", 2), ("JS", 25)
    ]
    assert all(f.path.is_file() and f.subject == "S1" and f.session == 3 for f in found)


@pytest.mark.realdata
def test_find_trials_over_the_shared_data_finds_every_log_and_targets_are_balanced():
    root = _shared_root()
    walk = os.walk(root / "Raw")
    on_disk = sorted(Path(d) / n for d, _, names in walk for n in names if n.endswith(".csv"))
    found = find_trials(root)
    assert sorted(f.path for f in found) == on_disk
    # Each found log's fields come from its path (subject, modality folder, session, iteration).
    for f in found:
        parts = f.path.relative_to(root / "Raw").parts
        assert f.subject == parts[0] and f.path.parent.name == f"session_{f.session}"
        assert f.path.name == f"i_{f.iteration}.csv"
    # Every complete set holds 10 trials per target per modality, as the README says.
    sets: dict[tuple, list] = {}
    for f in found:
        sets.setdefault((f.subject, f.modality, f.session), []).append(f)
    assert sets
    for key, files in sets.items():
        if len(files) != 40:  # the published set has an incomplete set; balance is asserted on full ones
            continue
        targets = [read_trial(f.path).target for f in files]
        assert {t: targets.count(t) for t in TARGETS} == dict.fromkeys(TARGETS, 10), key


def test_find_trials_root_missing(tmp_path):
    with pytest.raises(LogFormatError, match="nowhere"):
        find_trials(tmp_path / "nowhere")


def test_find_trials_without_raw_folder(tmp_path):
    with pytest.raises(LogFormatError, match=str(tmp_path)):
        find_trials(tmp_path)


def test_find_trials_no_trials(tmp_path):
    (tmp_path / "Raw" / "S1" / "Data").mkdir(parents=True)
    with pytest.raises(LogFormatError, match="no trial logs"):
        find_trials(tmp_path)


def test_find_trials_unknown_modality_folder_names_it(tmp_path):
    shutil.copy(JAC, _trial_dir(tmp_path, "Jacc") / "i_1.csv")
    with pytest.raises(LogFormatError, match="Jacc"):
        find_trials(tmp_path)


# --- writing ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("modality", "path"), CASES)
def test_round_trip_reproduces_every_array(tmp_path, modality, path):
    original = read_trial(path)
    out = trial_path(tmp_path, "S1", modality, 3, original.iteration)
    write_trial(original, out)
    again = read_trial(out)
    assert (again.modality, again.target, again.subject, again.session, again.iteration) == (
        original.modality, original.target, original.subject, original.session, original.iteration)
    for name in ("t", "hand", "elbow_angle", "elbow_velocity", "emg", "enable"):
        a, b = getattr(original, name), getattr(again, name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_array_equal(b, a, err_msg=name)
    # degrees -> radians -> degrees -> radians: equal to float64 rounding.
    np.testing.assert_allclose(again.hand_orientation, original.hand_orientation, rtol=4e-16, atol=0)
    assert set(again.trackers) == set(original.trackers)
    for key, tracker in original.trackers.items():
        for field in ("position", "angles", "angular_velocity"):
            np.testing.assert_array_equal(getattr(again.trackers[key], field), getattr(tracker, field))
    # Independent check of the written text: same header, same numbers and flags cell by cell.
    written, source = _csv_read(out), _csv_read(path)
    assert list(written) == list(source)
    for name in source:
        if name == "enable":
            assert written[name] == source[name]
        elif name in ("aHand", "bHand", "gHand"):
            np.testing.assert_allclose(_floats(written[name]), _floats(source[name]), rtol=1e-15)
        else:
            np.testing.assert_array_equal(_floats(written[name]), _floats(source[name]), err_msg=name)


def test_write_trial_refuses_to_clobber_without_force(tmp_path):
    trial = read_trial(JAC)
    out = write_trial(trial, tmp_path / "i_1.csv")
    before = out.read_bytes()
    with pytest.raises(OutputExistsError):
        write_trial(trial, out)
    assert out.read_bytes() == before
    write_trial(trial, out, force=True)
    assert out.read_bytes() == before


def test_write_trial_missing_field_names_it(tmp_path):
    trial = read_trial(JAC)
    broken = type(trial)(**{**trial.__dict__, "elbow_angle": None})
    with pytest.raises(LogFormatError, match="elbow_angle"):
        write_trial(broken, tmp_path / "i_1.csv")
    assert not (tmp_path / "i_1.csv").exists()


def test_write_trial_non_finite_value_is_refused(tmp_path):
    trial = read_trial(JAC)
    t = trial.t.copy()
    t[3] = np.nan
    with pytest.raises(LogFormatError, match="t"):
        write_trial(type(trial)(**{**trial.__dict__, "t": t}), tmp_path / "i_1.csv")


def test_write_trial_refuses_time_that_does_not_increase(tmp_path):
    trial = read_trial(JAC)
    with pytest.raises(LogFormatError, match="increasing"):
        write_trial(type(trial)(**{**trial.__dict__, "t": trial.t[::-1].copy()}), tmp_path / "i_1.csv")


def test_simulated_experiment_tree_is_found_and_read(tmp_path):
    subject = Subject.from_height(1.8, name="sim")
    write_subject(subject, tmp_path / "Raw" / "sim" / "userInfo.json")
    sources = {m: read_trial(S1 / "Data" / FILES[m][0]) for m in MODALITIES}
    for k, (modality, trial) in enumerate(sources.items(), start=1):
        write_trial(trial, trial_path(tmp_path, subject, modality, 1, k))
    found = find_trials(tmp_path)
    assert [(f.subject, f.modality, f.iteration) for f in found] == [
        ("sim", m, k) for k, m in enumerate(MODALITIES, start=1)]
    assert read_subject(find_user_info(tmp_path / "Raw" / "sim")) == subject
    np.testing.assert_array_equal(read_trial(found[2].path).elbow_angle, sources["TS"].elbow_angle)


@settings(max_examples=50, deadline=None)
@given(
    subject=st.from_regex(r"[A-Za-z][A-Za-z0-9_-]{0,8}", fullmatch=True),
    modality=st.sampled_from(MODALITIES),
    session=st.integers(1, 99),
    iteration=st.integers(1, 999),
)
def test_parse_trial_path_inverts_trial_path(subject, modality, session, iteration):
    path = trial_path("/data", subject, modality, session, iteration)
    assert path.parts[-4] == MODALITY_FOLDERS[modality]
    assert parse_trial_path(path) == TrialFile(path, subject, modality, session, iteration)


@pytest.mark.parametrize(
    ("args", "word"),
    [(("S1", "XX", 1, 1), "modality"), (("S1", "TS", 0, 1), "session"), (("S1", "TS", 1, 1.5), "iteration"),
     (("a/b", "TS", 1, 1), "subject")],
)
def test_trial_path_bad_arguments_name_the_field(args, word):
    with pytest.raises(LogFormatError, match=word):
        trial_path("/data", *args)


# --- bad input -------------------------------------------------------------------------------------


def _expect(path: Path, *words: str, **kwargs) -> None:
    with pytest.raises(LogFormatError) as info:
        read_trial(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (word, message)


def test_file_not_found(tmp_path):
    _expect(_trial_dir(tmp_path) / "i_9.csv", "not found")


def test_empty_file(tmp_path):
    _expect(_broken(tmp_path, ""), "empty")


def test_header_only(tmp_path):
    _expect(_broken(tmp_path, _jac_lines()[0]), "no data rows")


def test_missing_columns_are_named(tmp_path):
    cells = _csv_read(JAC)
    keep = [n for n in cells if n not in ("qE", "enable")]
    text = ",".join(keep) + "\n" + "".join(",".join(cells[n][k] for n in keep) + "\n" for k in range(5))
    _expect(_broken(tmp_path, text), "qE", "enable")


def test_emg_columns_required_for_emg_folder(tmp_path):
    _expect(_broken(tmp_path, "".join(_jac_lines()), folder="EMG"), "emgA", "emgB")


def test_duplicate_header_column(tmp_path):
    lines = _jac_lines()
    text = lines[0].replace("xHand", "yHand") + "".join(lines[1:])
    _expect(_broken(tmp_path, text), "yHand")


def test_nan_cell_names_line_and_column(tmp_path):
    lines = _jac_lines()
    cells = lines[5].split(",")
    cells[COLUMNS["TS"].index("zUB")] = "NaN"
    lines[5] = ",".join(cells)
    _expect(_broken(tmp_path, "".join(lines)), "line 6", "zUB")


def test_non_numeric_cell_names_line_and_column(tmp_path):
    lines = _jac_lines()
    cells = lines[10].split(",")
    cells[COLUMNS["TS"].index("qDotE")] = "abc"
    lines[10] = ",".join(cells)
    _expect(_broken(tmp_path, "".join(lines)), "line 11", "qDotE", "abc")


def test_bad_enable_value(tmp_path):
    lines = _jac_lines()
    lines[3] = lines[3].rsplit(",", 1)[0] + ",yes\n"
    _expect(_broken(tmp_path, "".join(lines)), "line 4", "enable", "yes")


def test_truncated_last_row_names_the_line(tmp_path):
    lines = _jac_lines()
    lines[-1] = lines[-1][: len(lines[-1]) // 2]
    _expect(_broken(tmp_path, "".join(lines)), f"line {len(lines)}", "fields")


def test_non_increasing_time(tmp_path):
    lines = _jac_lines()
    lines[7], lines[8] = lines[8], lines[7]
    _expect(_broken(tmp_path, "".join(lines)), "column t", "line 9")


def test_target_changing_within_a_trial(tmp_path):
    lines = _jac_lines()
    lines[20] = "1" + lines[20][1:]
    _expect(_broken(tmp_path, "".join(lines)), "loc", "line 21")


def test_target_index_out_of_range(tmp_path):
    lines = _jac_lines()
    text = "".join([lines[0]] + ["7" + line[1:] for line in lines[1:]])
    _expect(_broken(tmp_path, text), "loc", "7")


def test_unknown_modality_folder(tmp_path):
    _expect(_broken(tmp_path, "".join(_jac_lines()), folder="Jacobian2"), "Jacobian2")


def test_binary_file(tmp_path):
    path = _trial_dir(tmp_path) / "i_1.csv"
    path.write_bytes(b"\xff\xfe\x00\x81" * 100)
    _expect(path, "UTF-8")

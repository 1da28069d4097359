"""``synergy stream`` and ``synergy online`` on Lab Streaming Layer.

Every scenario that opens an LSL stream runs in a network namespace with loopback only
(``unshare -n``, then ``ip link set lo up``; tests/online_scenarios.py), so no packet can leave the
machine; this process never loads pylsl. The scenarios the selected tests need start together when
the first of them runs, each in a namespace of its own, side by side (tests/lsl_netns.py); a test
waits for its own. Without ``unshare`` rights the tests skip, except under CI, where they must run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT
from tests.lsl_netns import Scenarios, require_netns
from toolkit.cli import main

S1 = ROOT / "tests/data/vrproep/Raw/S1"
LOG = S1 / "Data/Jac/Motion/session_3/i_1.csv"
USER = S1 / "userInfo.json"
EP_LOG, JS_LOG = S1 / "Data/EMG/Motion/session_3/i_20.csv", S1 / "Data/Lin/Motion/session_3/i_25.csv"
VMAX_STEP = 3.0 / 90.0  # the VRProEP elbow's velocity limit (rad/s) times one step

SCENARIOS = {
    "view": ("view",), "markers": ("markers",), "sigterm": ("sigterm",), "dataset": ("dataset",),
    "replay": ("replay",), "replay-ep": ("replay", "ep", str(EP_LOG)), "replay-js": ("replay", "js", str(JS_LOG)),
    "general-user": ("general", "user"), "general-urdf": ("general", "urdf"),
    "stall": ("stall",), "nan": ("nan",), "backwards": ("backwards",), "jump": ("jump",), "nan_hand": ("nan_hand",),
    "no_button": ("no_button",), "missing_channel": ("missing_channel",), "duplicate": ("duplicate",),
    "bad_marker": ("bad_marker",),
}
"""Scenario key -> ``tests.online_scenarios`` name and arguments; the longest first."""


def uses(*keys: str, param: str | None = None):
    """Mark a test with the scenarios it reads (``param``: the one its parameter of that name names)."""
    def mark(test):
        test.scenarios = (keys, param)
        return test
    return mark


def _wanted(item) -> list[str]:
    keys, param = getattr(item.function, "scenarios", ((), None))
    return [*keys, *([item.callspec.params[param]] if param else [])]


@pytest.fixture(scope="module")
def lsl(request, tmp_path_factory):
    """The scenarios of the selected tests of this module, started at once."""
    require_netns()
    runs = Scenarios("tests.online_scenarios", tmp_path_factory.mktemp("lsl"), jobs=6)
    wanted = {k for item in request.session.items if item.module is request.module for k in _wanted(item)}
    for key in (k for k in SCENARIOS if k in wanted):
        runs.start(key, *SCENARIOS[key])
    yield runs
    runs.close()


def _no_traceback(result: dict) -> str:
    assert "Traceback" not in result["err"], result["err"]
    return result["err"]


def _replayed(tmp_path: Path, log: Path = LOG) -> str:
    out = tmp_path / f"replay-{log.parent.parent.parent.name}-{log.stem}.csv"
    if not out.exists():
        assert main(["replay", str(log), "--user", str(USER), "-o", str(out)]) == 0
    return out.read_text()


def _column(csv_rows: list[str], k: int) -> np.ndarray:
    """Column ``k`` of ``t,qE,ref,enabled`` rows as floats (an empty ref as NaN)."""
    return np.array([float(v) if (v := row.split(",")[k]) not in ("", "True", "False") else
                     (np.nan if v == "" else float(v == "True")) for row in csv_rows])


@uses("replay")
def test_stream_into_online_gives_the_replay_reference_and_a_session_that_analyses_alike(lsl, tmp_path):
    from toolkit.analysis.dataset import trial_metrics
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r, folder = lsl.result("replay"), lsl.folder("replay")
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    _no_traceback(r["online"])
    replayed = _replayed(tmp_path)
    assert (folder / "ref.csv").read_text() == replayed  # sample for sample, to the last bit
    assert replayed.count(",True\n") > 100  # the log has enabled stretches (6 toggles)

    logs = find_trials(folder / "session")
    assert [(f.subject, f.modality, f.session, f.iteration) for f in logs] == [("S1", "TS", 1, 1)]
    original = read_trial(LOG, subject=read_subject(USER))
    written = read_trial(logs[0].path)
    for name in ("t", "hand", "elbow_angle", "elbow_velocity", "enable"):
        assert np.array_equal(getattr(written, name), getattr(original, name)), name
    assert trial_metrics(written)[0] == trial_metrics(original)[0]
    assert not list((folder / "session").glob(".synergy-staging-*"))


@pytest.mark.parametrize("key, log", [("replay-ep", EP_LOG), ("replay-js", JS_LOG)])
@uses(param="key")
def test_ep_and_js_online_give_their_replay_reference(lsl, tmp_path, key, log):
    # Both logs start enabled: the press on the first sample switches the interface on where the
    # replay starts it on. EP's filters start empty online, in steady state in the replay; this
    # log's sEMG starts at rest, inside the dead-band, so both command no motion there.
    r = lsl.result(key)
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert (lsl.folder(key) / "ref.csv").read_text() == _replayed(tmp_path, log)


@uses("view")
def test_view_shows_the_run_in_the_live_viewer(lsl, tmp_path):
    r = lsl.result("view")
    _no_traceback(r["online"])
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert "live viewer at http://127.0.0.1:" in r["online"]["out"]
    ref = (lsl.folder("view") / "ref.csv").read_text()
    assert ref == _replayed(tmp_path), r["online"]["err"][-3000:]  # the viewer changes nothing


@uses("dataset")
def test_a_data_set_streams_trial_after_trial_into_one_log_each(lsl):
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r = lsl.result("dataset")
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    sources = [f.path for f in find_trials(ROOT / "tests/data/vrproep") if f.modality == "TS"]
    written = find_trials(lsl.folder("dataset") / "session")
    assert [f.iteration for f in written] == [1, 2] and len(sources) == 2
    subject = read_subject(USER)
    for source, log in zip(sources, written, strict=True):
        a, b = read_trial(source, subject=subject), read_trial(log.path)
        assert np.array_equal(a.t, b.t) and np.array_equal(a.elbow_angle, b.elbow_angle)
        assert np.array_equal(a.enable, b.enable) and a.target == b.target


@uses("markers")
def test_marked_trials_become_one_log_each_that_analyses_and_replays_as_the_originals(lsl):
    # Four TS logs (tests/online_scenarios.py: marked_dataset): one ends with the interface on
    # (the stream switches it off between the trials, outside both), one starts with it on.
    from toolkit.analysis.trial_metrics import trial_metrics
    from toolkit.recordings.replay import replay
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r, folder = lsl.result("markers"), lsl.folder("markers")
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert "marker stream" not in _no_traceback(r["online"])  # no marker was out of place
    subject = read_subject(USER)
    sources = [read_trial(f.path, subject=subject) for f in find_trials(folder / "data")]
    logs = find_trials(folder / "session")
    assert [(f.session, f.iteration) for f in logs] == [(1, k) for k in range(1, 5)]
    assert [s.n for s in sources] == [685, 250, 435, 294]  # i_1, its first 250 rows, the rest, i_30
    assert sources[1].enable[-1] and sources[2].enable[1]  # i_2 ends with the interface on, i_3 starts on
    rows = (folder / "ref.csv").read_text().splitlines()[1:]
    assert len(rows) == sum(s.n for s in sources) + 2  # and the two rows that switch i_2's interface off
    at = 0
    for source, log in zip(sources, logs, strict=True):
        written = read_trial(log.path)
        assert written.target == source.target and written.n == source.n
        for name in ("t", "hand", "elbow_angle", "elbow_velocity"):
            assert np.array_equal(getattr(written, name), getattr(source, name)), name
        # The logged flag lags the interface: a log that starts on says so from its second row.
        assert np.array_equal(written.enable[1:], source.enable[1:]) and not written.enable[0]
        ours, theirs = trial_metrics(written)[0], trial_metrics(source)[0]
        assert ours.keys() == theirs.keys()
        for name, value in theirs.items():
            assert ours[name] == pytest.approx(value, rel=1e-12, abs=1e-12, nan_ok=True), name
        ref, on = _column(rows[at:at + source.n], 2), _column(rows[at:at + source.n], 3) == 1.0
        replayed = replay(source, subject, "ts")
        assert np.array_equal(ref[np.isfinite(replayed)], replayed[np.isfinite(replayed)])  # sample for sample
        # Online is on where the replay is not only over the first stretch of a log that starts on:
        # the replay leaves that stretch out (TS: its line was frozen before the log began).
        state = np.append(source.enable[1:], source.enable[-1])  # the interface's own: enable advanced
        first_off = int(np.argmin(state)) if state[0] else 0
        assert not np.any(on[first_off:] & ~np.isfinite(replayed[first_off:]))
        assert np.any(on & ~np.isfinite(replayed)) == bool(state[0])
        at += source.n + (2 if state[-1] else 0)


@pytest.mark.parametrize("key", ["general-user", "general-urdf"])
@uses(param="key")
def test_general_online_equals_its_counterfactual_offline_sample_for_sample(lsl, key):
    from toolkit.recordings.counterfactual import counterfactual
    from toolkit.recordings.reconstruct import reconstruct
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.vrproep import read_trial

    r = lsl.result(key)
    _no_traceback(r["online"])
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert "interface general" in r["online"]["err"]
    subject = read_subject(USER)
    trial = read_trial(LOG, subject=subject)
    cf = counterfactual(reconstruct(trial, subject), ["general"])
    expected = np.full(trial.n, np.nan)
    for i, (a, b) in enumerate(cf.stretches):
        expected[a:b] = -cf.paths[(i, "general")].q_p[:, 0]  # the log's sign
    assert len(cf.stretches) == 3
    rows = (lsl.folder(key) / "ref.csv").read_text().splitlines()[1:]
    ref = _column(rows, 2)
    assert np.array_equal(np.isfinite(ref), np.isfinite(expected))
    assert np.array_equal(ref[np.isfinite(ref)], expected[np.isfinite(expected)])
    assert np.ptp(ref[np.isfinite(ref)]) > 0.2  # it moved (rad)


def _steps(samples: list) -> np.ndarray:
    """|change of the reference| between output samples while enabled (a switch-on starts it
    from the measured elbow)."""
    ref = np.array([s[0] for s in samples])
    on = np.array([s[1] == 1.0 for s in samples])
    return np.abs(np.diff(ref))[on[1:] & on[:-1]]


def _held_is_held(samples: list) -> int:
    """Every held output sample repeats the reference before it; returns how many were held."""
    held = 0
    for before, now in zip(samples[:-1], samples[1:], strict=True):
        if now[4] == 1.0:
            assert now[0] == before[0], (before, now)
            held += 1
    return held


@pytest.mark.parametrize("name, says", [
    ("stall", ("no sample for 0.2 s; elbow held", "samples again after")),
    ("nan", ("gUA not finite; not integrated, elbow held",)),
    ("backwards", ("is not after the last one", "not integrated, elbow held")),
    ("jump", ("timestamps jumped 5.0", "not integrated, elbow held")),
])
@uses(param="name")
def test_a_faulty_input_holds_the_elbow_and_says_so(lsl, name, says):
    r = lsl.result(name)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    for text in says:
        assert text in err, err
    samples = r["output"]
    assert _held_is_held(samples) >= 1, err
    assert _steps(samples).max() <= VMAX_STEP + 1e-12, err  # never a jump
    finite = [s[0] for s in samples]
    assert all(math.isfinite(x) for x in finite)
    # Stepped samples go on from where the fault left them: the run still switches on and off.
    assert {s[1] for s in samples} == {0.0, 1.0}, err


@uses("nan_hand")
def test_a_sample_the_log_cannot_hold_is_stepped_but_left_out_of_the_session(lsl, tmp_path):
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r = lsl.result("nan_hand")
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    assert "xHand not finite; stepped, but left out of the session log" in err
    assert (lsl.folder("nan_hand") / "ref.csv").read_text() == _replayed(tmp_path)  # the hand is not an input
    (log,) = find_trials(lsl.folder("nan_hand") / "session")
    written = read_trial(log.path)
    assert written.n == 684 and np.isfinite(written.hand).all()


@uses("stall")
def test_the_stall_changes_nothing_but_time(lsl, tmp_path):
    r = lsl.result("stall")
    assert r["online"]["rc"] == 0
    assert (lsl.folder("stall") / "ref.csv").read_text() == _replayed(tmp_path), r["online"]["err"]


@uses("no_button")
def test_without_a_button_stream_the_interface_stays_off(lsl):
    r = lsl.result("no_button")
    err = _no_traceback(r["online"])
    assert "no input stream has a 'button' channel: the interface stays off and the elbow held" in err
    samples = r["output"]
    assert samples and {s[1] for s in samples} == {0.0}
    assert len({s[0] for s in samples}) == 1


@uses("missing_channel")
def test_a_missing_channel_or_marker_stream_is_named(lsl):
    r = lsl.result("missing_channel")
    last = {key: _no_traceback(run).strip().splitlines()[-1] for key, run in r.items()}
    assert {run["rc"] for run in r.values()} == {2}, r
    assert last["ts"].startswith("synergy online: error: --in T: no channel labelled qE")
    assert last["general"].startswith("synergy online: error: --in T: no channel labelled shoulder_rotation")
    assert last["markers"].startswith("synergy online: error: --markers M: no marker stream of that name or type")


@uses("bad_marker")
def test_an_unknown_marker_ends_the_run_with_one_error_and_no_session(lsl):
    r = lsl.result("bad_marker")
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 2, err
    assert err.strip().splitlines()[-1].startswith(
        "synergy online: error: marker stream 'T-markers': marker 'trial_begin' at ")
    assert "is not one of trial_start [close|mid|far|high|0..3], trial_end" in err
    assert not (lsl.folder("bad_marker") / "session").exists()
    assert r["output"] and all(math.isfinite(s[0]) for s in r["output"])


@uses("duplicate")
def test_two_outlets_of_one_name_are_refused(lsl):
    r = lsl.result("duplicate")
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 2
    assert "error: two LSL streams are named 'T-motion'" in err.strip().splitlines()[-1]
    assert r["stream"]["rc"] == 2
    assert "error: --name T: stream 'T-motion'" in r["stream"]["err"] and "already published" in r["stream"]["err"]


@uses("sigterm")
def test_sigterm_ends_online_and_writes_the_session_whole(lsl, tmp_path):
    from toolkit.recordings.trial_files import find_trials

    r, folder = lsl.result("sigterm"), lsl.folder("sigterm")
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    assert "interrupted:" in err
    logs = find_trials(folder / "session")
    assert len(logs) == 1
    rows = (folder / "ref.csv").read_text().splitlines()
    assert 90 < len(rows) - 1 < 685  # a part of the log, every row whole
    assert rows[1:] == _replayed(tmp_path).splitlines()[1:len(rows)]
    assert not list((folder / "session").glob(".synergy-staging-*"))
    assert r["stream"]["rc"] == 130


def test_markers_are_read_as_documented_and_anything_else_is_refused():
    from toolkit.errors import SynergyInputError
    from toolkit.streams.markers import Markers, parse

    assert parse("trial_start", 1.0, "m") == ("trial_start", None)
    assert parse("trial_start far", 1.0, "m") == parse("trial_start 2", 1.0, "m") == parse(12, 1.0, "m") == \
        ("trial_start", 2)
    assert parse(b"trial_end", 1.0, "m") == parse(2, 1.0, "m") == parse(2.0, 1.0, "m") == ("trial_end", None)
    for bad in ("trial_begin", "trial_start 4", "trial_start far 1", "Trial_End", "", 3, 14, 1.5, math.nan, True):
        with pytest.raises(SynergyInputError, match="is not one of trial_start"):
            parse(bad, 7.25, "m")

    said: list[str] = []
    marks = Markers(None, "M", need_target=False, say=said.append)
    for value, stamp in [("trial_end", 0.5), ("trial_start mid", 1.0), ("trial_end", 2.0), ("trial_start", 3.0),
                         ("trial_start close", 4.0), ("trial_start high", 9.0)]:
        marks.add(value, stamp)
    stamps = np.arange(0.0, 6.0, 0.25)  # recorded samples, 4 Hz: the tolerance is 1/8 s
    pieces = marks.pieces(stamps, 0.125)
    assert [(stamps[s][0], stamps[s][-1], target) for s, target in pieces] == \
        [(1.0, 2.0, 1), (3.0, 3.75, None), (4.0, 5.75, 0)]
    assert len(said) == 4 and "with no trial open; ignored" in said[0]
    assert "that trial ends before it" in said[1] and "that trial ends before it" in said[2]
    assert "the trial marked at 9.000 holds no recorded sample" in said[3]
    needs = Markers(None, "M", need_target=True, say=said.append)
    with pytest.raises(SynergyInputError, match="names no target and no stream carries loc"):
        needs.add("trial_start", 1.0)


def test_online_and_stream_refuse_bad_options(capsys, tmp_path):
    assert main(["online", "--interface", "ts", "--user", str(USER), "--in", "T", "--timeout", "0"]) == 2
    assert "error: argument --timeout: 0; accepted: a number of seconds > 0" in capsys.readouterr().err
    ab = ROOT / "tests/data/vrproep/Raw/S1/Data/Able/Motion/session_3/i_19.csv"
    assert main(["stream", str(ab), "--name", "T"]) == 2
    assert "an AB (able-bodied) trial has no elbow interface" in capsys.readouterr().err
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>")
    assert main(["online", "--interface", "general", "--urdf", str(bad), "--in", "T"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"synergy online: error: {bad}"), err
    assert main(["online", "--interface", "ts", "--urdf", str(bad), "--user", str(USER), "--in", "T"]) == 2
    assert "--urdf: the ts interface steps the subject's planar model" in capsys.readouterr().err
    assert main(["online", "--interface", "general", "--in", "T"]) == 2
    assert "--user: the subject's userInfo.json is needed" in capsys.readouterr().err
    assert main(["online", "--interface", "ts", "--user", str(USER), "--in", "T", "--markers", "a b"]) == 2
    assert "--markers: expected a stream name or type without spaces, got 'a b'" in capsys.readouterr().err
    wrist = tmp_path / "wrist.urdf"
    assert main(["urdf", "--user", str(USER), "--wrist", "-o", str(wrist)]) == 0
    capsys.readouterr()
    assert main(["online", "--interface", "general", "--urdf", str(wrist), "--in", "T"]) == 2
    assert "commands one prosthetic joint, the elbow; the model has elbow_flexion, wrist_rotation" in \
        capsys.readouterr().err


def test_this_process_never_loads_pylsl():
    import sys

    assert main(["online", "--help"]) == 0 and main(["stream", "--help"]) == 0
    assert "pylsl" not in sys.modules

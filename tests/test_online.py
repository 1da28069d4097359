"""``synergy stream`` and ``synergy online`` on Lab Streaming Layer.

Every scenario that opens an LSL stream runs in a network namespace with loopback only
(``unshare -n``, then ``ip link set lo up``; tests/online_scenarios.py), so no packet can leave the
machine; this process never loads pylsl. Without ``unshare`` rights the tests skip, except under
CI, where they must run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT
from tests.lsl_netns import run_module
from toolkit.cli import main

LOG = ROOT / "tests/data/vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
USER = ROOT / "tests/data/vrproep/Raw/S1/userInfo.json"
VMAX_STEP = 3.0 / 90.0  # the VRProEP elbow's velocity limit (rad/s) times one step


def scenario(name: str, tmp_path: Path, *args: str) -> dict:
    """Run ``tests.online_scenarios NAME DIR ARGS`` in a loopback-only network namespace; its JSON."""
    return run_module("tests.online_scenarios", name, str(tmp_path), *args)


def _no_traceback(result: dict) -> str:
    assert "Traceback" not in result["err"], result["err"]
    return result["err"]


def _replayed(tmp_path: Path, log: Path = LOG) -> str:
    assert main(["replay", str(log), "--user", str(USER), "-o", str(tmp_path / "replay.csv")]) == 0
    return (tmp_path / "replay.csv").read_text()


def test_stream_into_online_gives_the_replay_reference_and_a_session_that_analyses_alike(tmp_path, capsys):
    from toolkit.analysis.dataset import trial_metrics
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r = scenario("replay", tmp_path)
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    _no_traceback(r["online"])
    replayed = _replayed(tmp_path)
    assert (tmp_path / "ref.csv").read_text() == replayed  # sample for sample, to the last bit
    assert replayed.count(",True\n") > 100  # the log has enabled stretches (6 toggles)

    logs = find_trials(tmp_path / "session")
    assert [(f.subject, f.modality, f.session, f.iteration) for f in logs] == [("S1", "TS", 1, 1)]
    original = read_trial(LOG, subject=read_subject(USER))
    written = read_trial(logs[0].path)
    for name in ("t", "hand", "elbow_angle", "elbow_velocity", "enable"):
        assert np.array_equal(getattr(written, name), getattr(original, name)), name
    assert trial_metrics(written)[0] == trial_metrics(original)[0]
    assert not list((tmp_path / "session").glob(".synergy-staging-*"))


@pytest.mark.parametrize("interface, log", [("ep", "EMG/Motion/session_3/i_20.csv"),
                                            ("js", "Lin/Motion/session_3/i_25.csv")])
def test_ep_and_js_online_give_their_replay_reference(tmp_path, interface, log):
    # Both logs start enabled: the press on the first sample switches the interface on where the
    # replay starts it on. EP's filters start empty online, in steady state in the replay; this
    # log's sEMG starts at rest, inside the dead-band, so both command no motion there.
    path = ROOT / "tests/data/vrproep/Raw/S1/Data" / log
    r = scenario("replay", tmp_path, interface, str(path))
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert (tmp_path / "ref.csv").read_text() == _replayed(tmp_path, path)


def test_view_shows_the_run_in_the_live_viewer(tmp_path):
    r = scenario("view", tmp_path)
    _no_traceback(r["online"])
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    assert "live viewer at http://127.0.0.1:" in r["online"]["out"]
    assert (tmp_path / "ref.csv").read_text() == _replayed(tmp_path)  # the viewer changes nothing


def test_a_data_set_streams_trial_after_trial_into_one_log_each(tmp_path):
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r = scenario("dataset", tmp_path)
    assert r["online"]["rc"] == 0 and r["stream"]["rc"] == 0, r
    sources = [f.path for f in find_trials(ROOT / "tests/data/vrproep") if f.modality == "TS"]
    written = find_trials(tmp_path / "session")
    assert [f.iteration for f in written] == [1, 2] and len(sources) == 2
    subject = read_subject(USER)
    for source, log in zip(sources, written, strict=True):
        a, b = read_trial(source, subject=subject), read_trial(log.path)
        assert np.array_equal(a.t, b.t) and np.array_equal(a.elbow_angle, b.elbow_angle)
        assert np.array_equal(a.enable, b.enable) and a.target == b.target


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
def test_a_faulty_input_holds_the_elbow_and_says_so(tmp_path, name, says):
    r = scenario(name, tmp_path)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    for text in says:
        assert text in err, err
    samples = r["output"]
    assert _held_is_held(samples) >= 1
    assert _steps(samples).max() <= VMAX_STEP + 1e-12  # never a jump
    finite = [s[0] for s in samples]
    assert all(math.isfinite(x) for x in finite)
    # Stepped samples go on from where the fault left them: the run still switches on and off.
    assert {s[1] for s in samples} == {0.0, 1.0}


def test_a_sample_the_log_cannot_hold_is_stepped_but_left_out_of_the_session(tmp_path):
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    r = scenario("nan_hand", tmp_path)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    assert "xHand not finite; stepped, but left out of the session log" in err
    assert (tmp_path / "ref.csv").read_text() == _replayed(tmp_path)  # the interface does not read the hand
    (log,) = find_trials(tmp_path / "session")
    written = read_trial(log.path)
    assert written.n == 684 and np.isfinite(written.hand).all()


def test_the_stall_changes_nothing_but_time(tmp_path):
    r = scenario("stall", tmp_path)
    assert r["online"]["rc"] == 0
    assert (tmp_path / "ref.csv").read_text() == _replayed(tmp_path)


def test_without_a_button_stream_the_interface_stays_off(tmp_path):
    r = scenario("no_button", tmp_path)
    err = _no_traceback(r["online"])
    assert "no input stream has a 'button' channel: the interface stays off and the elbow held" in err
    samples = r["output"]
    assert samples and {s[1] for s in samples} == {0.0}
    assert len({s[0] for s in samples}) == 1


def test_a_missing_channel_is_named(tmp_path):
    r = scenario("missing_channel", tmp_path)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 2
    assert err.strip().splitlines()[-1].startswith("synergy online: error: --in T: no channel labelled qE")


def test_two_outlets_of_one_name_are_refused(tmp_path):
    r = scenario("duplicate", tmp_path)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 2
    assert "error: two LSL streams are named 'T-motion'" in err.strip().splitlines()[-1]
    assert r["stream"]["rc"] == 2
    assert "error: --name T: stream 'T-motion'" in r["stream"]["err"] and "already published" in r["stream"]["err"]


def test_sigterm_ends_online_and_writes_the_session_whole(tmp_path):
    from toolkit.recordings.trial_files import find_trials

    r = scenario("sigterm", tmp_path)
    err = _no_traceback(r["online"])
    assert r["online"]["rc"] == 0, err
    assert "interrupted:" in err
    logs = find_trials(tmp_path / "session")
    assert len(logs) == 1
    rows = (tmp_path / "ref.csv").read_text().splitlines()
    assert 90 < len(rows) - 1 < 685  # a part of the log, every row whole
    assert rows[1:] == _replayed(tmp_path).splitlines()[1:len(rows)]
    assert not list((tmp_path / "session").glob(".synergy-staging-*"))
    assert r["stream"]["rc"] == 130


def test_online_and_stream_refuse_bad_options(capsys):
    assert main(["online", "--interface", "ts", "--user", str(USER), "--in", "T", "--timeout", "0"]) == 2
    assert "error: argument --timeout: 0; accepted: a number of seconds > 0" in capsys.readouterr().err
    ab = ROOT / "tests/data/vrproep/Raw/S1/Data/Able/Motion/session_3/i_19.csv"
    assert main(["stream", str(ab), "--name", "T"]) == 2
    assert "an AB (able-bodied) trial has no elbow interface" in capsys.readouterr().err


def test_this_process_never_loads_pylsl():
    import sys

    assert main(["online", "--help"]) == 0 and main(["stream", "--help"]) == 0
    assert "pylsl" not in sys.modules

"""Replaying recorded VRProEP trials through the toolkit's interfaces reproduces the logged elbow;
deliberately wrong variants do not; malformed inputs raise toolkit errors."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
from conftest import DATA, require_shared

from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.recordings.replay import DT, HINGE_DELAY, agreement, hinge_response, hinge_rms_deg, replay
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial
from toolkit.synergy.interfaces import EMGProportional, JointSpaceSynergy, TaskSpaceSynergy

S1_DATA = DATA / "vrproep" / "Raw" / "S1"
SESSION = "Motion/session_3"


def _s1_trials(folder: str):
    root = require_shared("data", "vrproep")
    files = [f.path for f in find_trials(root) if f.subject == "S1" and f.session == 3
             and f.path.parts[-4] == folder]
    assert len(files) == 40
    return read_subject(root / "Raw" / "S1" / "userInfo.json"), [read_trial(p) for p in files]


@pytest.fixture(scope="module")
def jac():
    return _s1_trials("Jac")


@pytest.fixture(scope="module")
def lin():
    return _s1_trials("Lin")


@pytest.fixture(scope="module")
def emg():
    return _s1_trials("EMG")


class _ScaledTS(TaskSpaceSynergy):
    """TS with its elbow velocity multiplied by ``k`` (wrong sign: -1, doubled gain: 2)."""

    def __init__(self, subject, k):
        self.k = k
        super().__init__(subject, VRPROEP_ELBOW, DT)

    def _velocity(self, m):
        return self.k * super()._velocity(m)


def _pooled(subject, trials, interface):
    return agreement([replay(t, subject, interface) for t in trials], trials)


@pytest.mark.realdata
def test_ts_replay_matches_logged_elbow_within_1_deg_pooled_over_40_trials(jac):
    subject, trials = jac
    a = _pooled(subject, trials, "ts")
    print("TS", a)
    assert a.rms_lag_deg < 1.0
    assert 5 <= a.lag <= 9  # the hinge follows the reference ~75-80 ms later
    assert a.n_lag > 6000  # nearly all enabled samples take part (4 trials start enabled)


@pytest.mark.realdata
def test_js_replay_matches_logged_elbow_within_1_deg_pooled_over_40_trials(lin):
    subject, trials = lin
    a = _pooled(subject, trials, "js")
    print("JS", a)
    assert a.rms_lag_deg < 1.0 and 5 <= a.lag <= 9 and a.n_lag > 6000


@pytest.mark.realdata
def test_ep_replay_agreement_reported(emg):
    subject, trials = emg
    a = _pooled(subject, trials, "ep")
    print("EP", a)
    # Every EP trial starts enabled with filter state carried over from before the log; the
    # steady-state start gets within ~1.1 deg RMS. Bound kept loose, figure reported.
    assert a.rms_lag_deg < 1.5 and a.n_lag > 14000


@pytest.mark.realdata
@pytest.mark.parametrize("k", [-1.0, 2.0], ids=["wrong-sign", "doubled-gain"])
def test_wrong_ts_variants_disagree_by_more_than_10_deg(jac, k):
    subject, trials = jac
    a = _pooled(subject, trials, _ScaledTS(subject, k))
    assert a.rms_lag_deg > 10.0 and a.rms_deg > 10.0


@pytest.mark.realdata
def test_js_applied_to_ts_data_disagrees_by_more_than_10_deg(jac):
    subject, trials = jac
    a = _pooled(subject, trials, "js")
    assert a.rms_lag_deg > 10.0


@pytest.mark.realdata
@pytest.mark.parametrize("theta", [-1.0, 2.0], ids=["wrong-sign", "doubled-gain"])
def test_wrong_js_variants_disagree_by_more_than_10_deg(lin, theta):
    subject, trials = lin
    a = _pooled(subject, trials, JointSpaceSynergy(subject, VRPROEP_ELBOW, DT, theta=theta))
    assert a.rms_lag_deg > 10.0


@pytest.mark.realdata
@pytest.mark.parametrize("gain", [-0.015, 0.03], ids=["wrong-sign", "doubled-gain"])
def test_wrong_ep_variants_disagree_by_more_than_10_deg(emg, gain):
    subject, trials = emg
    a = _pooled(subject, trials, EMGProportional(subject, VRPROEP_ELBOW, DT, gain=gain, quantize=True))
    assert a.rms_lag_deg > 10.0


# --- core tests on the tests/data copies -------------------------------------------------------

def _copy(tmp_path, folder="Jac", name="i_1.csv"):
    dst = tmp_path / "Raw" / "S1" / "Data" / folder / SESSION / name
    dst.parent.mkdir(parents=True)
    shutil.copy(S1_DATA / "Data" / folder / SESSION / name, dst)
    return dst


def test_replay_is_nan_exactly_where_interface_was_off_and_within_limits():
    subject = read_subject(S1_DATA / "userInfo.json")
    for folder, name, iface in (("Jac", "i_1.csv", "ts"), ("Lin", "i_2.csv", "js"), ("Lin", "i_25.csv", "js"),
                                ("EMG", "i_20.csv", "ep")):
        trial = read_trial(S1_DATA / "Data" / folder / SESSION / name)
        r = replay(trial, subject, iface)
        on = np.append(trial.enable[1:], trial.enable[-1])  # logged flag lags one step
        np.testing.assert_array_equal(np.isfinite(r), on)
        assert np.all(r[on] <= 0.0) and np.all(r[on] >= -math.radians(145.0))
        a = agreement(r, trial)
        assert a.rms_lag_deg < 1.5, (name, a)


def test_ts_cannot_replay_a_stretch_enabled_before_the_log():
    subject = read_subject(S1_DATA / "userInfo.json")
    trial = read_trial(S1_DATA / "Data" / "Jac" / SESSION / "i_1.csv")
    en = trial.enable.copy()
    first_on = int(np.argmax(en))
    en[: first_on + 20] = True  # pretend it was switched on before the grasp
    started = dataclasses.replace(trial, enable=en)
    r = replay(started, subject, "ts")
    assert np.all(np.isnan(r[: first_on + 19]))
    r_js = replay(started, subject, "js")  # JS has no frozen state: replayable from qE[0]
    assert np.all(np.isfinite(r_js[: first_on + 19]))
    # The platform's JS in the log's convention: ref = qE + theta * aDotUA * dt with theta = -1.
    assert r_js[0] == pytest.approx(trial.elbow_angle[0] - trial.upper_arm.angular_velocity[0, 0] * DT, abs=1e-12)


def test_replay_accepts_paths_and_surfaces_log_format_errors(tmp_path):
    user = S1_DATA / "userInfo.json"
    src = _copy(tmp_path)
    assert np.isfinite(replay(src, user, "ts")).any()
    lines = src.read_text().splitlines()

    header = lines[0].split(",")
    k = header.index("qE")
    src.write_text("\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != k) for line in lines) + "\n")
    with pytest.raises(LogFormatError, match="qE"):
        replay(src, user, "ts")

    bad = lines.copy()
    cells = bad[5].split(",")
    cells[header.index("gUA")] = "NaN"
    bad[5] = ",".join(cells)
    src.write_text("\n".join(bad) + "\n")
    with pytest.raises(LogFormatError, match=r"line 6.*gUA"):
        replay(src, user, "ts")

    src.write_text("\n".join(lines)[: -40])
    with pytest.raises(LogFormatError, match="truncated|fields"):
        replay(src, user, "ts")

    src.write_text("")
    with pytest.raises(LogFormatError, match="empty"):
        replay(src, user, "ts")


def test_missing_userinfo_field_raises_log_format_error(tmp_path):
    info = json.loads((S1_DATA / "userInfo.json").read_text())
    del info["upperArmLength"]
    user = tmp_path / "userInfo.json"
    user.write_text(json.dumps(info))
    with pytest.raises(LogFormatError, match="upperArmLength"):
        replay(S1_DATA / "Data" / "Jac" / SESSION / "i_1.csv", user, "ts")


def test_replay_rejects_wrong_modality_and_interface():
    subject = read_subject(S1_DATA / "userInfo.json")
    with pytest.raises(LogFormatError, match="prosthetic"):
        replay(S1_DATA / "Data" / "Able" / SESSION / "i_19.csv", subject, "ts")
    with pytest.raises(LogFormatError, match="emg"):
        replay(S1_DATA / "Data" / "Jac" / SESSION / "i_1.csv", subject, "ep")
    with pytest.raises(SynergyInputError, match="interface"):
        replay(S1_DATA / "Data" / "Jac" / SESSION / "i_1.csv", subject, "xyz")


def test_agreement_lag_and_bad_input():
    trial = read_trial(S1_DATA / "Data" / "Lin" / SESSION / "i_2.csv")
    q = trial.elbow_angle
    shifted = np.full(trial.n, np.nan)
    shifted[:-4] = q[4:]  # a "reference" exactly 4 samples ahead of the hinge
    a = agreement(shifted, trial)
    assert a.lag == 4 and a.rms_lag_deg == 0.0 and a.max_lag_deg == 0.0 and a.rms_deg > 0.0
    with pytest.raises(SynergyInputError, match="no enabled"):
        agreement(np.full(trial.n, np.nan), trial)
    with pytest.raises(SynergyInputError, match="shape"):
        agreement(np.zeros(3), trial)
    with pytest.raises(SynergyInputError, match="max_lag"):
        agreement(shifted, trial, max_lag=-1)


def test_cli_replay_prints_agreement_and_refuses_to_clobber(tmp_path, capsys):
    from toolkit.cli import main

    src = _copy(tmp_path, "Lin", "i_2.csv")
    out = tmp_path / "ref.csv"
    assert main(["replay", str(src), "--user", str(S1_DATA / "userInfo.json"), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "interface js" in text and "best lag" in text and "RMS" in text
    rows = out.read_text().splitlines()
    assert rows[0] == "t,qE,ref,enabled" and len(rows) == 182
    ref = np.array([float(r.split(",")[2]) if r.split(",")[2] else np.nan for r in rows[1:]])
    np.testing.assert_allclose(ref, replay(src, S1_DATA / "userInfo.json", "js"), rtol=0, atol=0)
    assert main(["replay", str(src), "--user", str(S1_DATA / "userInfo.json"), "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    shutil.copy(S1_DATA / "userInfo.json", tmp_path / "Raw" / "S1" / "userInfo.json")
    assert main(["replay", str(src), "-o", str(out), "--force", "--interface", "ts"]) == 0  # userInfo found
    assert "interface ts" in capsys.readouterr().out
    assert main(["replay", str(S1_DATA / "Data" / "Able" / SESSION / "i_19.csv")]) == 2


def test_cli_replay_of_a_trial_never_switched_on_says_so(tmp_path, capsys):
    from toolkit.cli import main
    from toolkit.recordings.log_writer import write_trial

    trial = read_trial(S1_DATA / "Data" / "Lin" / SESSION / "i_2.csv")
    off = dataclasses.replace(trial, enable=np.zeros(trial.n, dtype=bool))
    path = write_trial(off, tmp_path / "Raw" / "S1" / "Data" / "Lin" / SESSION / "i_2.csv")
    assert main(["replay", str(path), "--user", str(S1_DATA / "userInfo.json")]) == 0
    assert "nothing to compare" in capsys.readouterr().out
    assert np.isnan(replay(path, S1_DATA / "userInfo.json", "js")).all()


def test_hinge_response_is_a_first_order_lag_restarted_from_the_logged_elbow_at_each_switch_on(jac):
    _, trials = jac
    t = trials[0]
    qE = np.asarray(t.elbow_angle)
    ref = np.full(t.n, np.nan)
    ref[10:40] = -1.0
    ref[60:] = -0.5
    y = hinge_response(ref, t)
    a = math.exp(-DT / HINGE_DELAY)
    k = np.arange(30)
    np.testing.assert_allclose(y[10:40], -1.0 + (qE[10] + 1.0) * a ** k, rtol=0, atol=1e-12)
    assert y[60] == qE[60]  # restarted, not carried over the switched-off stretch
    assert np.all(np.isnan(y[:10])) and np.all(np.isnan(y[40:60]))
    np.testing.assert_allclose(y[60:], -0.5 + (qE[60] + 0.5) * a ** np.arange(t.n - 60), rtol=0, atol=1e-12)


def test_ts_replay_through_the_hinge_lag_is_closer_than_at_the_best_pure_delay(jac):
    subject, trials = jac
    refs = [replay(t, subject, "ts") for t in trials]
    keep = [k for k, r in enumerate(refs) if np.isfinite(r).any()]
    refs, trials = [refs[k] for k in keep], [trials[k] for k in keep]
    through_hinge = hinge_rms_deg(refs, trials)
    assert through_hinge < 0.5 * agreement(refs, trials).rms_lag_deg
    # The lag is the platform's: much shorter or longer ones explain the hinge worse.
    assert through_hinge < hinge_rms_deg(refs, trials, delay=HINGE_DELAY / 3)
    assert through_hinge < hinge_rms_deg(refs, trials, delay=HINGE_DELAY * 3)


@pytest.mark.parametrize("delay", [0.0, -0.1, math.nan, math.inf, "75 ms"])
def test_hinge_response_refuses_a_delay_that_is_not_a_positive_time(jac, delay):
    _, trials = jac
    with pytest.raises(SynergyInputError, match="delay"):
        hinge_response(np.zeros(trials[0].n), trials[0], delay)


def test_hinge_rms_deg_refuses_a_pool_whose_counts_differ_as_agreement_does(jac):
    _, trials = jac
    refs = [np.zeros(t.n) for t in trials[:2]]
    for f in (agreement, hinge_rms_deg):
        with pytest.raises(SynergyInputError, match=f"{f.__name__}: 2 replayed arrays for 1 trials"):
            f(refs, trials[:1])
        with pytest.raises(SynergyInputError, match=f"{f.__name__}: trial must be a Trial"):
            f(refs, ["a", "b"])

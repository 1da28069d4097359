"""Counterfactual replay: general = planar on sagittal motion, limits, bad input, recorded trials."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from tests.conftest import require_shared
from tests.test_reconstruct import simulated_trial
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.io import json_text
from toolkit.recordings.counterfactual import CounterfactualError, counterfactual
from toolkit.recordings.counterfactual_summary import subject_summary
from toolkit.recordings.reconstruct import reconstruct, reconstruction_from_q
from toolkit.recordings.replay import agreement
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.tracker_geometry import tracker_angles
from toolkit.recordings.trial import Tracker, Trial
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial


def sagittal_reconstruction(n: int = 120, on: int = 10, amplitude: float = 0.9):
    """Trunk still, shoulder flexion only: a motion confined to the sagittal plane, interface on
    from sample ``on``."""
    arm = ArmModel.from_subject(DEFAULT_SUBJECT, PAPER_ELBOW)
    t = np.arange(n) / 90.0
    q = np.zeros((n, arm.nq))
    fl = arm.idx_q(["shoulder_flexion"])[0]
    q[:, fl] = 0.3 + amplitude * (1 - np.cos(math.pi * t / t[-1])) / 2
    q[:, arm.idx_q("prosthesis")[0]] = math.radians(100)
    trackers = {}
    for name, frame in (("c7", "c7"), ("acromion", "acromion"), ("upper_arm", "upper_arm")):
        fid = arm.frame_id(frame)
        P, R = np.empty((n, 3)), np.empty((n, 3, 3))
        for k in range(n):
            pin.framesForwardKinematics(arm.model, arm.data, q[k])
            P[k], R[k] = arm.data.oMf[fid].translation, arm.data.oMf[fid].rotation
        trackers[name] = Tracker(P * np.array([-1.0, 1.0, 1.0]), tracker_angles(R), np.zeros((n, 3)))
    enable = np.zeros(n, dtype=bool)
    enable[on + 1:] = True  # logged one sample late
    hand = np.array([arm.hand_position(qk) for qk in q]) * np.array([-1.0, 1.0, 1.0])
    trial = Trial("TS", "far", t, hand, np.zeros((n, 3)), trackers, elbow_angle=-q[:, arm.idx_q("prosthesis")[0]],
                  elbow_velocity=np.zeros(n), enable=enable)
    return reconstruction_from_q(trial, arm, q)


def test_general_equals_planar_on_sagittal_motion():
    rec = sagittal_reconstruction()
    cf = counterfactual(rec, ["planar", "general"], rate_lag=0, hinge_delay=0)
    planar, general = cf.paths[(0, "planar")], cf.paths[(0, "general")]
    assert np.max(np.abs(planar.q_p - general.q_p)) <= 1e-9
    assert np.max(np.abs(general.in_plane)) <= 1e-3  # the hand stays on the line (open loop, Euler)
    assert np.max(np.abs(general.out_of_plane)) <= 1e-12
    assert np.ptp(general.q_p) > 0.2  # the elbow did move


def test_elbow_stays_within_limits_and_time_at_limit_is_counted():
    rec = sagittal_reconstruction(n=200, amplitude=1.6)
    cf = counterfactual(rec, ["general", "planar", "closed"], rate_lag=0, hinge_delay=0)
    e = rec.model.idx_q("elbow_flexion")
    lo, hi = rec.model.lower[e], rec.model.upper[e]
    for (_, name), p in cf.paths.items():
        assert np.all(p.q_p[:, 0] >= lo - 1e-12) and np.all(p.q_p[:, 0] <= hi + 1e-12), name
    assert cf.paths[(0, "general")].metrics()["time_at_limit_s"] > 0  # flexing the shoulder extends the elbow to 5 deg


def test_ab_trial_is_refused():
    trial, q, model = simulated_trial(DEFAULT_SUBJECT, "AB", "far")
    rec = reconstruction_from_q(trial, model, q)
    with pytest.raises(CounterfactualError, match="AB trial has no prosthetic interface"):
        counterfactual(rec, ["general"])


def test_stretch_of_one_sample_is_flagged_and_holds_the_elbow():
    rec = sagittal_reconstruction()
    en = np.zeros(rec.n, dtype=bool)
    en[30] = True  # on for one sample of the interface's own state (29)
    en[60:90] = True  # and a normal stretch after it
    rec = dataclasses.replace(rec, trial=dataclasses.replace(rec.trial, enable=en))
    cf = counterfactual(rec, ["general", "planar"], rate_lag=0, hinge_delay=0)
    rows = {(r["stretch"], r["synergy"]): r for r in cf.rows()}
    for name in ("recorded", "general", "planar"):
        one = rows[(0, name)]
        assert one["flag"] == "one_sample" and one["start"] == 29 and one["stop"] == 30
        assert one["duration_s"] == pytest.approx(1 / 90) and one["travel_m"] == 0.0
        assert rows[(1, name)]["flag"] == ""
    assert cf.paths[(0, "general")].q_p[0, 0] == pytest.approx(rec.q[29, rec.model.idx_q("elbow_flexion")])


def test_unknown_synergy_and_missing_target_are_refused():
    rec = sagittal_reconstruction()
    with pytest.raises(CounterfactualError, match="'jacobian' is not one of"):
        counterfactual(rec, ["jacobian"])
    with pytest.raises(CounterfactualError, match="needs the target"):
        counterfactual(rec, ["target"])


def test_recorded_ts_planar_reproduces_elbow_and_general_deviates_less_in_plane():
    root = require_shared("data", "vrproep")
    files = [f for f in find_trials(root) if f.modality == "TS"][:3]
    refs, trials, rows = [], [], []
    for f in files:
        trial = read_trial(f.path)
        cf = counterfactual(reconstruct(trial, read_subject(f.path.parents[4] / "userInfo.json")),
                            ["planar", "general"])
        ref = np.full(trial.n, np.nan)
        for (_, name), p in cf.paths.items():
            if name == "planar":
                ref[p.start:p.stop] = -p.q_p[:, 0]
        if np.isfinite(ref).any():
            refs.append(ref)
            trials.append(trial)
        rows += cf.rows()
    if not trials:
        pytest.skip("no replayable TS stretch in the first trials")
    a = agreement(refs, trials)
    assert a.rms_lag_deg <= 2.0, str(a)  # S1: 0.8-1.4 deg (replay of the logged inputs: 0.5-1.1)
    s = subject_summary(rows)
    ratio = s[s["synergy"] == "general"]["in_plane_ratio_to_planar"]
    assert np.all(ratio < 1.0)


def test_ts_stretch_on_at_log_start_is_listed_and_js_one_is_replayed():
    rec = sagittal_reconstruction()
    on = dataclasses.replace(rec.trial, enable=np.ones(rec.n, dtype=bool))
    ts = counterfactual(dataclasses.replace(rec, trial=on), ["general"])
    assert ts.stretches == [] and ts.skipped and "frozen before the log" in ts.skipped[0][1]
    js = counterfactual(dataclasses.replace(rec, trial=dataclasses.replace(on, modality="JS")), ["general"])
    assert js.stretches == [(0, rec.n)] and not js.skipped


def test_cli_refuses_an_ab_trial_with_one_line_and_status_2(tmp_path, capsys):
    from tests.conftest import DATA
    from toolkit.cli import main
    trial = DATA / "vrproep/Raw/S1/Data/Able/Motion/session_3/i_19.csv"
    assert main(["counterfactual", str(trial), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "AB trial has no prosthetic interface" in err[0]
    assert not (tmp_path / "out").exists()


def test_cli_writes_stretches_summary_and_figure(tmp_path, capsys):
    from tests.conftest import DATA
    from toolkit.cli import main
    trial = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
    out = tmp_path / "out"
    assert main(["counterfactual", str(trial), "--synergy", "planar,general", "-o", str(out)]) == 0
    import pandas as pd
    rows = pd.read_csv(out / "stretches.csv")
    assert list(rows.columns[:12]) == ["subject", "modality", "target", "session", "iteration", "stretch",
                                       "synergy", "max_in_plane_m", "max_out_of_plane_m", "rms_in_plane_m",
                                       "final_target_distance_m", "hand_residual_median_m"]
    assert set(rows["synergy"]) == {"recorded", "planar", "general"}
    assert (out / "summary.csv").is_file() and (out / "paths_high.png").is_file()
    assert "open loop" in capsys.readouterr().out
    assert main(["counterfactual", str(trial), "-o", str(out)]) == 2  # no clobbering without --force


def test_left_arm_log_gives_the_mirror_of_the_right_arm_result():
    from tests.conftest import DATA
    root = DATA / "vrproep/Raw/S1"
    trial, subject = read_trial(root / "Data/Jac/Motion/session_3/i_1.csv"), read_subject(root / "userInfo.json")
    right = counterfactual(reconstruct(trial, subject), ["planar", "general"])
    left = counterfactual(reconstruct(trial.mirrored(), dataclasses.replace(subject, side="left")),
                          ["planar", "general"])
    assert "left" in left.reconstruction.model.model.name
    for key, p in right.paths.items():
        np.testing.assert_allclose(left.paths[key].q_p, p.q_p, atol=1e-6)
        assert abs(left.paths[key].metrics()["max_in_plane_m"] - p.metrics()["max_in_plane_m"]) <= 1e-6


def test_planar_on_a_model_without_a_subject_is_refused_naming_it(tmp_path):
    """``planar`` needs the subject's segment lengths: a model from a URDF file has none."""
    from toolkit.arm.urdf import write_urdf

    rec = sagittal_reconstruction()
    arm = ArmModel.from_urdf(write_urdf(DEFAULT_SUBJECT, tmp_path / "arm.urdf", PAPER_ELBOW))
    assert arm.subject is None
    bare = reconstruction_from_q(rec.trial, arm, rec.q)
    with pytest.raises(CounterfactualError, match="synergy 'planar': needs a model built from a subject"):
        counterfactual(bare, ["planar"], rate_lag=0, hinge_delay=0)
    general = counterfactual(bare, ["general"], rate_lag=0, hinge_delay=0).paths[(0, "general")]
    assert np.max(np.abs(general.out_of_plane)) <= 1e-12  # the other synergies need no subject


def test_a_cache_file_that_is_not_a_json_object_is_recomputed_and_replaced(tmp_path):
    from tests.conftest import DATA
    from toolkit.recordings.counterfactual_dataset import run_dataset

    root = DATA / "vrproep/Raw/S1"
    files = [(str(root / "Data/Jac/Motion/session_3/i_1.csv"), str(root / "userInfo.json"))]
    first = run_dataset(files, ["planar"], cache_dir=tmp_path, workers=1)
    (cache,) = tmp_path.glob("counterfactual-*.json")
    cache.write_text("[1, 2]")
    assert run_dataset(files, ["planar"], cache_dir=tmp_path, workers=1) == first
    assert isinstance(json_text.loads(cache.read_text()), dict) and first[0]

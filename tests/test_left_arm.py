"""The left arm end to end: left-arm logs in the platform's convention (a right-arm trial mirrored,
``Trial.mirrored``), their replay, joint paths and analysis, the S16 layout, simulated left users."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import DATA, require_shared

from planners.experiment import run_experiment, simulate_reach
from planners.log_frame import motion_to_trial
from planners.reach import START_UPPER_ARM_FLEXION
from toolkit.analysis.dataset import analyze
from toolkit.analysis.trial_metrics import joint_angles, trial_metrics
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.cli import main
from toolkit.errors import LogFormatError
from toolkit.recordings.log_writer import write_trial
from toolkit.recordings.replay import agreement, hinge_rms_deg, replay
from toolkit.recordings.subject_files import find_avatar_info, read_subject, write_subject
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial
from toolkit.viz.skeleton import trial_skeleton

S1_DIR = DATA / "vrproep" / "Raw" / "S1"
S1 = read_subject(S1_DIR / "userInfo.json")
LEFTY = dataclasses.replace(S1, side="left", name="L1")  # able-bodied, left arm throughout
CASE = dataclasses.replace(S1, side="left", name="S16", subject_type=0)  # S16: AB with the right arm
LOGS = {"TS": ["Jac/i_1.csv", "Jac/i_30.csv"], "JS": ["Lin/i_2.csv", "Lin/i_25.csv"], "AB": ["Able/i_19.csv"],
        "EP": ["EMG/i_20.csv"]}


def _log(rel: str):
    folder, name = rel.split("/")
    return read_trial(S1_DIR / "Data" / folder / "Motion" / "session_3" / name)


def _channels(trial) -> dict[str, np.ndarray]:
    out = {"hand": trial.hand, "t": trial.t}
    for name, tk in trial.trackers.items():
        out |= {f"{name}.p": tk.position, f"{name}.a": tk.angles, f"{name}.w": tk.angular_velocity}
    for name in ("elbow_angle", "elbow_velocity", "emg", "enable"):
        if getattr(trial, name) is not None:
            out[name] = getattr(trial, name)
    return out


@pytest.mark.parametrize("rel", [r for rels in LOGS.values() for r in rels])
def test_mirror_is_its_own_inverse_and_keeps_elbow_emg_and_enable(rel):
    right = _log(rel)
    left = right.mirrored()
    assert (right.side, left.side, left.mirrored().side) == ("right", "left", "right")
    back, orig = _channels(left.mirrored()), _channels(right)
    for name, value in orig.items():
        np.testing.assert_allclose(back[name], value, rtol=0, atol=1e-12, err_msg=name)
    d = np.abs(left.mirrored().hand_orientation - right.hand_orientation) % (2 * math.pi)
    assert np.all(np.minimum(d, 2 * math.pi - d) < 1e-9)
    for name in ("elbow_angle", "elbow_velocity", "emg", "enable", "t"):
        if getattr(right, name) is not None:
            assert np.array_equal(getattr(left, name), getattr(right, name))


def test_mirrored_arm_sits_on_the_subjects_left_at_the_same_mid_line():
    right = _log("Jac/i_30.csv")
    left = right.mirrored()
    # +z is the subject's right in the log world: a right arm's acromion logs at larger z than C7.
    assert np.all(right.acromion[:, 2] > right.c7[:, 2]) and np.all(left.acromion[:, 2] < left.c7[:, 2])
    np.testing.assert_allclose(left.acromion[:, 2] - left.c7[0, 2], right.c7[0, 2] - right.acromion[:, 2])
    np.testing.assert_array_equal(left.hand[:, :2], right.hand[:, :2])


@pytest.mark.parametrize(("modality", "rel"), [(m, r) for m in ("TS", "JS") for r in LOGS[m]])
def test_mirrored_left_arm_log_replays_as_well_as_the_right_arm_original(modality, rel):
    right = _log(rel)
    left = right.mirrored()
    a_right = agreement(replay(right, S1, modality.lower()), right)
    a_left = agreement(replay(left, LEFTY, modality.lower()), left)
    assert a_left.rms_lag_deg <= 1.0
    assert a_left.lag == a_right.lag and a_left.n_lag == a_right.n_lag
    assert a_left.rms_lag_deg == pytest.approx(a_right.rms_lag_deg, abs=1e-9)
    # The case study's prosthetic trials are left-arm trials too.
    assert agreement(replay(left, CASE, modality.lower()), left).rms_lag_deg == pytest.approx(a_left.rms_lag_deg)


@pytest.mark.parametrize("rel", LOGS["TS"])
def test_left_arm_ts_log_replayed_without_the_mirror_is_tens_of_degrees_off(rel):
    left = _log(rel).mirrored()
    as_right = dataclasses.replace(left, side="right")
    assert agreement(replay(as_right, S1, "ts"), left).rms_lag_deg > 30.0  # README: about 45 deg


def test_replay_refuses_a_subject_of_the_other_arm():
    left = _log("Jac/i_1.csv").mirrored()
    with pytest.raises(LogFormatError, match="left-arm log.*right arm"):
        replay(left, S1, "ts")


@pytest.mark.realdata
@pytest.mark.parametrize(("folder", "interface"), [("Jac", "ts"), ("Lin", "js")])
def test_every_mirrored_shared_log_of_a_modality_replays_as_its_original_and_within_1_deg_pooled(folder, interface):
    """Per subject, the mirrored logs replay exactly as the originals; pooled over the subjects, the
    replay agrees with the logged hinge within 1 deg, at the best lag and through the hinge's lag.
    Per subject, a pure delay leaves up to 1.8 deg on the fastest reachers (S5, S6, S8 in the shared
    set: a delay cannot round the reference's turns as the hinge does), which the hinge's 75 ms lag
    takes to at most 0.5 deg for TS; JS keeps up to 1.1 deg (S5), from switch-ons whose reference
    the platform carried over from the previous trial, which the logs do not hold."""
    root = require_shared("data", "vrproep")
    files = [f for f in find_trials(root) if f.path.parts[-4] == folder]
    by_subject = {}
    for f in files:
        by_subject.setdefault(f.subject, []).append(f)
    pooled_refs, pooled_trials, per_subject = [], [], {}
    for name, fs in by_subject.items():
        subject = read_subject(root / "Raw" / name / "userInfo.json")
        if subject.side == "left":
            continue
        left_subject = dataclasses.replace(subject, side="left")
        originals = [read_trial(f.path) for f in fs[-40:]]
        trials = [t.mirrored() for t in originals]
        refs = [replay(t, left_subject, interface) for t in trials]
        keep = [k for k, r in enumerate(refs) if np.isfinite(r).any()]
        refs, trials, originals = [refs[k] for k in keep], [trials[k] for k in keep], [originals[k] for k in keep]
        right = [replay(t, subject, interface) for t in originals]
        a_left, a_right = agreement(refs, trials), agreement(right, originals)
        assert (a_left.lag, a_left.n_lag) == (a_right.lag, a_right.n_lag), name
        assert a_left.rms_lag_deg == pytest.approx(a_right.rms_lag_deg, abs=1e-9), name
        per_subject[name] = hinge_rms_deg(refs, trials)
        if interface == "ts":
            assert per_subject[name] <= 1.0, (name, per_subject)
        pooled_refs += refs
        pooled_trials += trials
    assert agreement(pooled_refs, pooled_trials).rms_lag_deg <= 1.0
    assert hinge_rms_deg(pooled_refs, pooled_trials) <= 1.0, per_subject


@pytest.mark.parametrize("rel", [r for rels in LOGS.values() for r in rels])
def test_joint_paths_of_a_mirrored_log_equal_the_originals(rel):
    right = _log(rel)
    left = right.mirrored()
    for a, b in zip(joint_angles(left), joint_angles(right), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    values_l, paths_l = trial_metrics(left)
    values_r, paths_r = trial_metrics(right)
    np.testing.assert_allclose(paths_l.joint, paths_r.joint, atol=1e-12)
    assert values_l["joint_sparc"] == pytest.approx(values_r["joint_sparc"])


@pytest.mark.parametrize("rel", [r for rels in LOGS.values() for r in rels])
def test_hand_path_of_a_mirrored_log_equals_the_original_in_the_right_arm_convention(rel):
    right = _log(rel)
    paths_l, paths_r = trial_metrics(right.mirrored())[1], trial_metrics(right)[1]
    np.testing.assert_allclose(paths_l.hand, paths_r.hand, rtol=0, atol=1e-12)
    # Without the mirroring the lateral component would have the opposite sign.
    raw = trial_metrics(dataclasses.replace(right.mirrored(), side="right"))[1]
    np.testing.assert_allclose(raw.hand[:, 2], -paths_r.hand[:, 2], rtol=0, atol=1e-12)
    assert np.abs(paths_r.hand[:, 2]).max() > 1e-3  # the test can tell the two apart


def test_left_shoulder_angle_is_read_backwards_without_the_arm(rel="Jac/i_1.csv"):
    left = _log(rel).mirrored()
    q_s = joint_angles(left)[0]
    q_s_as_right = joint_angles(dataclasses.replace(left, side="right"))[0]
    # Same physical reach: read as a right arm the shoulder runs the other way.
    assert np.corrcoef(np.diff(q_s), np.diff(q_s_as_right))[0, 1] < -0.99


def _s16_tree(root):
    """S1's copied logs as a case study in S16's layout: AB with the right arm (unchanged),
    prosthetic trials mirrored to the left arm; S1 itself beside it."""
    s16 = root / "Raw" / "S16"
    write_subject(CASE, s16 / "userInfo.json")
    (s16 / "avatarInfo_Transradial.json").write_text("{}")
    write_subject(S1, root / "Raw" / "S1" / "userInfo.json")
    for rels in LOGS.values():
        for rel in rels:
            folder, name = rel.split("/")
            right = _log(rel)
            write_trial(right, root / "Raw" / "S1" / "Data" / folder / "Motion" / "session_3" / name)
            write_trial(right if right.modality == "AB" else right.mirrored(),
                        s16 / "Jacobian" / folder / "Motion" / "session_3" / name)
    return s16


def test_s16_layout_is_found_and_each_log_knows_its_arm(tmp_path):
    s16 = _s16_tree(tmp_path)
    files = find_trials(tmp_path)
    assert files.ignored == []
    assert sorted(f.path for f in files if f.subject == "S16") == sorted(s16.glob("Jacobian/*/Motion/*/*.csv"))
    assert find_avatar_info(s16) == [s16 / "avatarInfo_Transradial.json"]
    for f in files:
        t = read_trial(f.path)
        expected = "left" if f.subject == "S16" and f.modality != "AB" else "right"
        assert t.side == expected, f.path


def test_cli_replays_a_left_arm_log_in_the_s16_layout_within_1_deg(tmp_path, capsys):
    s16 = _s16_tree(tmp_path)
    for rel in LOGS["TS"] + LOGS["JS"]:
        folder, name = rel.split("/")
        assert main(["replay", str(s16 / "Jacobian" / folder / "Motion" / "session_3" / name)]) == 0
        out = capsys.readouterr().out
        assert "left arm" in out
        rms = float(re.search(r"best lag \d+ samples \(\d+ ms\): RMS ([0-9.]+) deg", out).group(1))
        assert rms <= 1.0


def test_case_study_joint_path_difference_equals_the_right_arm_subjects(tmp_path):
    _s16_tree(tmp_path)
    result = analyze(tmp_path)
    s = result.summary.set_index(["subject", "modality", "target"])
    for key in [("JS", "close")]:
        a, b = s.loc[("S16", *key)], s.loc[("S1", *key)]
        assert a["joint_path_difference_rad"] == pytest.approx(b["joint_path_difference_rad"], abs=1e-9)
        # left-arm prosthetic hand paths against right-arm AB ones: mirrored into one convention
        assert a["hand_path_difference"] == pytest.approx(b["hand_path_difference"], abs=1e-9)
        assert a["joint_sparc"] == pytest.approx(b["joint_sparc"])
    assert result.ignored == []


def test_preview_skeleton_of_a_left_arm_log_is_on_the_left():
    right = _log("Jac/i_30.csv")
    sk_r, sk_l = trial_skeleton(right, S1), trial_skeleton(right.mirrored(), LEFTY)
    assert (sk_r.side, sk_l.side) == (1.0, -1.0)
    # Standing frame: z right; the rebuilt elbow is the mirror image about the mid-line.
    z0 = sk_r.points["c7"][0, 2]
    np.testing.assert_allclose(sk_l.points["elbow"][:, 2] - z0, -(sk_r.points["elbow"][:, 2] - z0), atol=1e-9)


@pytest.mark.parametrize(("modality", "target"), [("AB", "close"), ("TS", "close"), ("JS", "mid"), ("EP", "close")])
def test_simulated_left_arm_user_logs_the_mirror_of_the_right_arm_user(modality, target):
    left_subject = dataclasses.replace(DEFAULT_SUBJECT, side="left")
    trials = {}
    for s in (DEFAULT_SUBJECT, left_subject):
        model, motion = simulate_reach(s, modality, target)  # the nominal, noise-free user
        trials[s.side] = motion_to_trial(model, motion)
    right, left = trials["right"], trials["left"]
    assert left.side == "left" and np.all(left.acromion[:, 2] < left.c7[:, 2])
    expected = _channels(right.mirrored(z0=0.0))
    for name, value in _channels(left).items():
        np.testing.assert_allclose(value, expected[name], rtol=0, atol=1e-9, err_msg=name)
    if modality in ("TS", "JS"):
        a_r = agreement(replay(right, DEFAULT_SUBJECT, modality.lower()), right)
        a_l = agreement(replay(left, left_subject, modality.lower()), left)
        assert a_l.rms_lag_deg == pytest.approx(a_r.rms_lag_deg, abs=1e-9) and a_l.lag == a_r.lag
        # The simulated gyro is relative to the trunk, the logged aDotUA absolute: JS replays to ~2 deg.
        assert a_l.rms_lag_deg < (1.0 if modality == "TS" else 3.0)
    q_s = joint_angles(left)[0]
    # The upper arm at Start: START_UPPER_ARM_FLEXION forwards of hanging, on the left too.
    assert q_s[0] == pytest.approx(-math.pi / 2 + START_UPPER_ARM_FLEXION, abs=1e-6)


def test_simulated_case_study_does_ab_with_the_right_arm_and_the_rest_with_the_left(tmp_path):
    case = dataclasses.replace(DEFAULT_SUBJECT, side="left", subject_type=0, name="C1")
    trials = run_experiment([case], "close", "ab,ts", 1, seed=2)
    sides = {t.modality: t.side for t in trials}
    assert sides == {"AB": "right", "TS": "left"}
    for t in trials:
        on_right = t.acromion[0, 2] > t.c7[0, 2]
        assert on_right == (t.side == "right")
        path = write_trial(t, tmp_path / "Raw" / "C1" / "Data" / {"AB": "Able", "TS": "Jac"}[t.modality]
                           / "Motion" / "session_1" / f"i_{t.iteration}.csv")
    write_subject(case, tmp_path / "Raw" / "C1" / "userInfo.json")
    assert {read_trial(f.path).side for f in find_trials(tmp_path)} == {"right", "left"}
    assert path.exists()


def test_case_study_userinfo_builds_a_left_model_with_the_measured_body_mass(tmp_path, capsys):
    import xml.etree.ElementTree as ET

    from toolkit.arm import anthropometry
    from toolkit.arm.model import ArmModel

    info = tmp_path / "Raw" / "S16" / "userInfo.json"
    write_subject(dataclasses.replace(CASE, mass=55.0), info)
    assert main(["urdf", "--user", str(info), "-o", str(tmp_path / "s16.urdf")]) == 0
    assert "left side" in capsys.readouterr().out
    root = ET.fromstring((tmp_path / "s16.urdf").read_text())
    trunk = root.find("link[@name='trunk']/inertial/mass")
    assert float(trunk.get("value")) == pytest.approx(anthropometry.DE_LEVA["male"]["trunk"].mass * 55.0)
    model = ArmModel.from_urdf(tmp_path / "s16.urdf")
    q = model.neutral()
    # The prosthetic (left) shoulder lies on the subject's left: -z in the standing frame.
    assert model.frame_position(q, "shoulder")[2] < 0 < ArmModel.from_subject(S1).frame_position(q, "shoulder")[2]

"""Reconstruction: known joint angles back from simulated logs, residuals on recorded ones, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from planners.experiment import simulate_reach
from planners.log_frame import motion_to_trial
from tests.conftest import require_shared
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import LogFormatError
from toolkit.protocol import SIMULATED
from toolkit.recordings.reconstruct import reconstruct
from toolkit.recordings.reconstruction_model import PELVIS_JOINTS
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.tracker_geometry import TRACKER_FRAMES, tracker_angles, tracker_rotation
from toolkit.recordings.trial import Tracker
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial

MOUNT = {"c7": (0.3, -0.2, 0.1), "acromion": (-0.4, 0.1, 0.2), "upper_arm": (0.5, 1.2, -0.3),
         "forearm": (-0.2, 0.4, 2.0)}
"""Tracker mounting rotations (rotation vectors, rad): arbitrary, the calibration must find them."""


def simulated_trial(subject: Subject, modality: str, target: str, seed: int = 3):
    """A planners' simulated trial whose tracker angles are the log's Unity Euler angles of tracker
    poses (the planners write segment elevations instead), and its known q. The reconstruction holds
    the shoulder girdle at zero (a rigid trunk), so the motion's girdle is set to zero before the log
    is written (the log is then that of the motion with the shoulder fixed to the trunk)."""
    model, motion = simulate_reach(subject, modality, target, seed=seed)
    motion.q[:, model.idx_q("girdle")] = 0.0
    trial = motion_to_trial(model, motion, subject.name, 1)
    trackers = {}
    for name, tr in trial.trackers.items():
        R = np.empty((trial.n, 3, 3))
        fid = model.frame_id(TRACKER_FRAMES[name])
        for k in range(trial.n):
            pin.framesForwardKinematics(model.model, model.data, motion.q[k])
            R[k] = model.data.oMf[fid].rotation @ pin.exp3(np.array(MOUNT[name]))
        trackers[name] = Tracker(tr.position, tracker_angles(R), tr.angular_velocity)
    # Unity Euler angles of tracker poses now: no longer the planners' channels, nor marked as theirs.
    extra = {k: v for k, v in trial.extra.items() if k != SIMULATED}
    return dataclasses.replace(trial, trackers=trackers, extra=extra), motion.q, model


def joint_angles_of(rec, model):
    """The reconstruction's angles of ``model``'s joints; the pelvis translation must be zero (the
    simulated users do not move their hips)."""
    names = rec.model.joint_names
    pelvis = [names.index(j) for j in PELVIS_JOINTS]
    assert np.abs(rec.q[:, pelvis]).max() <= 1e-4
    return rec.q[:, [names.index(j) for j in model.joint_names]]


def test_tracker_angles_invert_tracker_rotation():
    rng = np.random.default_rng(0)
    R = np.array([pin.exp3(rng.normal(size=3)) for _ in range(50)])
    np.testing.assert_allclose(tracker_rotation(tracker_angles(R)), R, atol=1e-12)


@pytest.mark.parametrize("modality", ["TS", "AB"])
def test_known_joint_angles_come_back_from_a_simulated_log(modality):
    trial, q_true, model = simulated_trial(DEFAULT_SUBJECT, modality, "far")
    rec = reconstruct(trial, DEFAULT_SUBJECT, prosthesis=PAPER_ELBOW, hand_lag=0)
    q = joint_angles_of(rec, model)
    err = np.degrees(np.abs(q - q_true))
    assert err.max() <= 0.5, f"joint error {err.max():.3f} deg at {np.unravel_index(err.argmax(), err.shape)}"
    assert rec.hand_residual.max() <= 1e-3
    for name in rec.position_residual:
        assert np.median(rec.position_residual[name]) <= 1e-3


def test_left_arm_model_comes_from_the_subject_side():
    left = dataclasses.replace(DEFAULT_SUBJECT, side="left", name="left")
    trial, q_true, model = simulated_trial(left, "TS", "mid")
    rec = reconstruct(trial, left, prosthesis=PAPER_ELBOW, hand_lag=0)
    assert "left" in rec.model.model.name
    assert np.degrees(np.abs(joint_angles_of(rec, model) - q_true)).max() <= 0.5


def test_log_without_upper_arm_tracker_is_refused_naming_it():
    trial, _, _ = simulated_trial(DEFAULT_SUBJECT, "TS", "far")
    broken = dataclasses.replace(trial, trackers={k: v for k, v in trial.trackers.items() if k != "upper_arm"})
    with pytest.raises(LogFormatError, match="upper_arm tracker"):
        reconstruct(broken, DEFAULT_SUBJECT)


def test_non_finite_tracker_sample_is_refused_naming_it():
    trial, _, _ = simulated_trial(DEFAULT_SUBJECT, "TS", "far")
    pos = trial.trackers["c7"].position.copy()
    pos[17, 1] = math.nan
    bad = dict(trial.trackers, c7=Tracker(pos, trial.trackers["c7"].angles, trial.trackers["c7"].angular_velocity))
    with pytest.raises(LogFormatError, match="c7 tracker position is not finite at sample 17"):
        reconstruct(dataclasses.replace(trial, trackers=bad), DEFAULT_SUBJECT)


def test_recorded_prosthetic_trials_reconstruct_the_logged_hand_within_a_centimetre():
    root = require_shared("data", "vrproep")
    files = [f for f in find_trials(root) if f.modality in ("TS", "EP")][:2]
    for f in files:
        subject = read_subject(f.path.parents[4] / "userInfo.json")
        rec = reconstruct(read_trial(f.path), subject)
        assert np.all(np.isfinite(rec.q))
        # The aim is 1 cm; S1-S3 give 1-4 mm (the platform's hand is rigid with the upper-arm tracker).
        assert np.median(rec.hand_residual) <= 0.01, rec.summary()
        assert rec.worst_tracker()[0] in rec.position_residual


def test_a_simulated_log_is_refused_not_reconstructed(tmp_path):
    # The planners' tracker angles are segment elevations: a reconstruction of them would be
    # silently meaningless (metres off), so the marker column stops it, also after a round trip
    # through the log file.
    from toolkit.recordings.log_writer import write_trial

    model, motion = simulate_reach(DEFAULT_SUBJECT, "TS", "far", seed=3)
    trial = motion_to_trial(model, motion, DEFAULT_SUBJECT.name, 1)
    np.testing.assert_array_equal(trial.extra[SIMULATED], np.ones(trial.n))
    path = tmp_path / "i_1.csv"
    write_trial(trial, path)
    for t in (trial, read_trial(path, modality="TS")):
        with pytest.raises(LogFormatError, match="a simulated log .column 'simulated'.: its tracker angles"):
            reconstruct(t, DEFAULT_SUBJECT, prosthesis=PAPER_ELBOW)

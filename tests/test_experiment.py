"""Simulated experiment: trials in the VRProEP log frame and layout, through reader and metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.experiment import parse_modalities, run_experiment
from planners.log_frame import from_log, motion_to_trial, to_log
from planners.reach import START_UPPER_ARM_FLEXION, able_bodied_reach, geometry
from planners.subjects import sample_subjects
from planners.targets import target_position
from toolkit.analysis import metrics
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.cli import main
from toolkit.errors import PlannerError
from toolkit.recordings.log_writer import write_trial
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.trial_files import find_trials, trial_path
from toolkit.recordings.vrproep import read_trial


@pytest.fixture(scope="module")
def trials():
    return run_experiment([DEFAULT_SUBJECT], ["high", "far"], "all", 2, seed=3)


def test_log_frame_is_the_left_handed_unity_world_facing_minus_x():
    p = np.array([[0.3, 1.2, 0.2]])  # forward, up, right (standing frame)
    assert np.allclose(to_log(p), [[-0.3, 1.2, 0.2]])
    assert np.allclose(from_log(to_log(p)), p)


def test_experiment_covers_the_protocol_in_order(trials):
    assert len(trials) == 4 * 2 * 2
    assert [t.modality for t in trials[::4]] == ["AB", "TS", "JS", "EP"]
    for t in trials:
        assert t.subject == DEFAULT_SUBJECT.name and t.session == 1
        assert np.allclose(np.diff(t.t), 1 / 90) and t.t[0] == 0.0
    numbers = sorted(t.iteration for t in trials if t.modality == "TS")
    assert numbers == [1, 2, 3, 4]


def test_trials_follow_the_platform_conventions(trials):
    # A reach whose elbow hardly needs to move may never switch the interface on, as in the
    # recordings (S1-S9: 60 of 110 JS and 53 of 110 TS Close logs never enable); most do.
    prosthetic = [t for t in trials if t.is_prosthetic]
    assert sum(bool(t.enable.any()) for t in prosthetic) > len(prosthetic) / 2
    for t in trials:
        # Right arm: the acromion at larger log z than C7 (as in S1's logs).
        assert t.acromion[0, 2] > t.c7[0, 2]
        # Upper arm at the start: tilted START_UPPER_ARM_FLEXION forwards of hanging in the
        # sagittal plane, so q_s = gUA + pi/2 = -pi/2 + that tilt.
        assert t.upper_arm.angles[0, 2] + math.pi / 2 == pytest.approx(-math.pi / 2 + START_UPPER_ARM_FLEXION,
                                                                         abs=1e-6)
        if t.is_prosthetic:
            assert t.elbow_angle[0] == pytest.approx(-math.pi / 2)  # qE = -q_e, rest at -90 deg
            assert np.allclose(t.elbow_velocity, np.gradient(t.elbow_angle, 1 / 90))
            assert t.enable.dtype == bool
        else:
            assert t.elbow_angle is None and t.enable is None and "forearm" in t.trackers
        assert (t.emg is not None) == (t.modality == "EP")
    # Sagittal motion (shoulder flexion only, arm hanging at first): aDotUA = -d(gUA)/dt.
    from planners.reach import Motion, minimum_jerk

    kin_ab = ArmModel.from_subject(DEFAULT_SUBJECT, HUMAN_ELBOW)
    t = np.arange(120) / 90
    q = np.zeros((120, kin_ab.nq))
    q[:, geometry(kin_ab).shoulder[-1]] = 1.2 * minimum_jerk(t / t[-1])[0]
    q[:, geometry(kin_ab).elbow] = 1.0
    tr = motion_to_trial(kin_ab, Motion("AB", "high", t, q, np.zeros(3)))
    g = tr.upper_arm.angles[:, 2]
    assert g + math.pi / 2 == pytest.approx(-math.pi / 2 + q[:, geometry(kin_ab).shoulder[-1]], abs=1e-9)
    dg = np.gradient(g, 1 / 90)
    assert np.abs(tr.upper_arm.angular_velocity[1:-1, 0] + dg[1:-1]).max() < 0.05 * np.abs(dg).max()


def test_enable_is_logged_one_step_late():
    kin = ArmModel.from_subject(DEFAULT_SUBJECT)
    from planners.experiment import _SubjectSetup, reach

    setup = _SubjectSetup.build(DEFAULT_SUBJECT, kin.prosthesis, ["TS"], 1 / 90)
    m = reach(setup, "TS", "mid", np.random.default_rng(0))
    tr = motion_to_trial(setup.prosthetic, m)
    assert np.array_equal(tr.enable[1:], m.enable[:-1])
    hand = np.array([setup.prosthetic.hand_position(q) for q in m.q])
    assert np.allclose(from_log(tr.hand), hand)


def test_simulated_trials_round_trip_through_the_vrproep_reader_and_metrics(trials, tmp_path):
    from planners.population import default_model

    user = default_model().user()
    scatter = {m: user.get(m, "terminal_scatter") for m in ("AB", "TS", "JS", "EP")}
    for t in trials:
        path = write_trial(t, trial_path(tmp_path, t.subject, t.modality, t.session, t.iteration))
        r = read_trial(path)
        assert (r.modality, r.target, r.iteration, r.subject) == (
            t.modality,
            t.target,
            t.iteration,
            t.subject,
        )
        assert np.array_equal(r.hand, t.hand) and np.array_equal(r.t, t.t)
        for name, tracker in t.trackers.items():
            assert np.array_equal(r.trackers[name].position, tracker.position)
        goal = to_log(target_position(DEFAULT_SUBJECT, t.target))
        assert metrics.terminal_error(r.hand[-1], goal) == metrics.terminal_error(t.hand[-1], goal)
        # The calibrated users (the default) end within their fitted terminal scatter of the target.
        assert metrics.terminal_error(r.hand[-1], goal) < 0.02 + 3 * scatter[t.modality]
        assert metrics.displacement(r.c7) == pytest.approx(metrics.displacement(t.c7), abs=1e-12)
        sp = metrics.speed(r.hand, r.t)
        assert metrics.sparc(sp, 90.0) == pytest.approx(metrics.sparc(metrics.speed(t.hand, t.t), 90.0))
        if t.is_prosthetic:
            assert np.array_equal(r.enable, t.enable)
    assert len(find_trials(tmp_path)) == len(trials)


def test_same_seed_same_trials_for_one_or_two_processes():
    subjects = sample_subjects(2, np.random.default_rng(1))
    a = run_experiment(subjects, "close", "ts,ab", 1, seed=9, processes=1)
    b = run_experiment(subjects, "close", "ts,ab", 1, seed=9, processes=2)
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.hand, y.hand)


def test_sampled_subjects_lie_in_the_anthropometric_range():
    trials = run_experiment(2, "close", "ab", 1, seed=5)
    assert [t.subject for t in trials] == ["SIM1", "SIM2"]
    subs = sample_subjects(20, np.random.default_rng(0))
    assert len({s.name for s in subs}) == 20
    assert all(1.55 <= s.height <= 1.95 for s in subs)
    assert {s.sex for s in subs} == {"male", "female"}


def test_bad_experiment_input_raises_planner_errors():
    with pytest.raises(PlannerError, match="iterations: expected an integer >= 1, got 0"):
        run_experiment([DEFAULT_SUBJECT], "far", "ts", 0)
    with pytest.raises(PlannerError, match="'xy' is not one of ab, ts, js, ep"):
        run_experiment([DEFAULT_SUBJECT], "far", "xy", 1)
    with pytest.raises(PlannerError, match="'near' is not one of"):
        run_experiment([DEFAULT_SUBJECT], "near", "ts", 1)
    with pytest.raises(PlannerError, match="names must be unique"):
        run_experiment([DEFAULT_SUBJECT, DEFAULT_SUBJECT], "far", "ts", 1)
    with pytest.raises(PlannerError, match="subjects: expected an integer"):
        sample_subjects(0, np.random.default_rng(0))
    assert parse_modalities("all") == ("AB", "TS", "JS", "EP")


def test_cli_simulate_writes_the_vrproep_layout_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "sim"
    rc = main(
        [
            "simulate",
            "--from-height",
            "1.7",
            "--sex",
            "female",
            "--name",
            "SIM",
            "--target",
            "close,high",
            "--modality",
            "ab,ts",
            "--iterations",
            "2",
            "--seed",
            "4",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "terminal error" in text and "TS" in text
    subject = read_subject(out / "Raw" / "SIM" / "userInfo.json")
    assert subject == Subject.from_height(1.7, sex="female", name="SIM")
    files = find_trials(out)
    assert len(files) == 8
    assert {f.path.parent.parent.parent.name for f in files} == {"Able", "Jac"}
    argv = ["simulate", "--from-height", "1.7", "--name", "SIM", "--target", "close", "--modality", "ab",
            "-o", str(out)]
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["simulate", "--target", "moon", "-o", str(tmp_path / "x")]) == 2
    assert "'moon' is not one of" in capsys.readouterr().err
    assert main(["simulate", "--iterations", "0", "-o", str(tmp_path / "x")]) == 2


def test_cli_simulate_streams_the_logs_run_experiment_makes(tmp_path, capsys, monkeypatch):
    """simulate writes each task's logs as it finishes (two processes: in completion order): the
    files are write_trial of run_experiment's trials, the table theirs in the run's order, and
    the progress (a bar on a terminal) counts the trials written."""
    import toolkit.cli.simulate as simulate_cli
    from planners.summary import summary_row, summary_table

    calls = []
    monkeypatch.setattr(simulate_cli, "progress_bar", lambda: lambda done, total: calls.append((done, total)))
    subject = Subject.from_height(1.8, name="Sim")
    argv = ["simulate", "--from-height", "1.8", "--name", "Sim", "--target", "far,close", "--modality", "ts,ab",
            "--iterations", "2", "--seed", "6", "--processes", "2", "-o", str(tmp_path / "cli")]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    trials = run_experiment([subject], "far,close", "ts,ab", 2, seed=6)
    for tr in trials:
        write_trial(tr, trial_path(tmp_path / "api", tr.subject, tr.modality, tr.session, tr.iteration))
        written = trial_path(tmp_path / "cli", tr.subject, tr.modality, tr.session, tr.iteration)
        assert written.read_bytes() == trial_path(tmp_path / "api", tr.subject, tr.modality, tr.session,
                                                  tr.iteration).read_bytes()
    assert len(find_trials(tmp_path / "cli")) == len(trials) == 8
    table = summary_table([summary_row(t, subject) for t in trials])
    assert table in printed
    assert [line.split()[:2] for line in table.splitlines()[1:]] == [
        ["TS", "far"], ["TS", "close"], ["AB", "far"], ["AB", "close"]]
    assert calls == [(k, 8) for k in (2, 4, 6, 8)]  # one task (2 iterations) at a time


def test_tracker_rates_and_hand_orientation_match_pinocchio_log_and_rpy():
    import pinocchio as pin

    from planners.log_frame import _angular_velocity

    kin = ArmModel.from_subject(DEFAULT_SUBJECT, HUMAN_ELBOW)
    m = able_bodied_reach(kin, target_position(DEFAULT_SUBJECT, "mid"), "mid", np.random.default_rng(0))
    rot = kin.placements(m.q, ("elbow", "hand"))
    w = _angular_velocity(rot["elbow"][1], 1 / 90)
    for k in range(1, m.q.shape[0]):
        ref = pin.log3(rot["elbow"][1][k - 1].T @ rot["elbow"][1][k]) * 90
        assert np.allclose(w[k], [-ref[2], ref[0], ref[1]], atol=1e-9)
    tr = motion_to_trial(kin, m)
    for k in range(0, m.q.shape[0], 7):
        rpy = pin.rpy.matrixToRpy(rot["hand"][1][k]) % (2 * math.pi)
        d = np.abs(tr.hand_orientation[k] - rpy)
        assert np.all(np.minimum(d, 2 * math.pi - d) < 1e-9)


def test_analysis_reads_the_simulated_elbow_angle_back_from_the_trackers(trials):
    # AB trials log the elbow only through the forearm tracker; the analysis's q_e = gE - gUA - pi
    # (measured on S1's AB logs) is a sagittal-plane angle, so it must return the simulated elbow
    # exactly for sagittal motion, and the side view of the Start posture on real reaches.
    from planners.reach import Motion, minimum_jerk
    from toolkit.analysis.trial_metrics import joint_angles

    kin = ArmModel.from_subject(DEFAULT_SUBJECT, HUMAN_ELBOW)
    t = np.arange(90) / 90
    q = np.zeros((90, kin.nq))
    q[:, geometry(kin).shoulder[-1]] = 1.1 * minimum_jerk(t / t[-1])[0]
    q[:, geometry(kin).elbow] = 1.6 - 1.2 * minimum_jerk(t / t[-1])[0]
    q_s, q_e = joint_angles(motion_to_trial(kin, Motion("AB", "far", t, q, np.zeros(3))))
    np.testing.assert_allclose(q_e, q[:, geometry(kin).elbow], atol=1e-9)
    np.testing.assert_allclose(q_s, q[:, geometry(kin).shoulder[-1]] - math.pi / 2, atol=1e-9)
    for name in ("high", "far"):
        motion = able_bodied_reach(kin, target_position(DEFAULT_SUBJECT, name), name)
        q_e = joint_angles(motion_to_trial(kin, motion))[1]
        # The Start posture is not sagittal (upper arm tilted out, forearm turned in to the
        # mid-line): the analysis reads the sagittal projection of the elbow angle, the angle between
        # the upper arm's and the forearm's directions seen from the side, less than the joint's 90 deg
        # (S1-S3's recorded AB grasps read 70-84 deg, medians).
        sh, el, hd = (kin.frame_position(motion.q[0], f) for f in ("shoulder", "elbow", "hand"))
        side_view = math.atan2((hd - el)[0], -(hd - el)[1]) - math.atan2((el - sh)[0], -(el - sh)[1])
        assert q_e[0] == pytest.approx(side_view, abs=1e-9)
        assert motion.q[0, geometry(kin).elbow] == pytest.approx(math.pi / 2)
        assert 65.0 < math.degrees(q_e[0]) < 90.0
    for tr in trials:
        if tr.is_prosthetic:
            np.testing.assert_allclose(joint_angles(tr)[1], -tr.elbow_angle)

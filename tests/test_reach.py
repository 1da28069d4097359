"""Able-bodied reach: minimum-jerk straight paths through differential IK on the ArmModel."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.reach import (
    START_UPPER_ARM_ABDUCTION,
    START_UPPER_ARM_FLEXION,
    able_bodied_reach,
    dls_step,
    minimum_jerk,
    start_posture,
)
from planners.targets import TARGET_NAMES, target_position
from tests.conftest import require_shared
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import PlannerError
from toolkit.recordings.reconstruct import reconstruct
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial


@pytest.fixture(scope="module")
def model():
    return ArmModel.from_subject(DEFAULT_SUBJECT, HUMAN_ELBOW)


def test_minimum_jerk_boundary_values_and_derivative_match_finite_differences():
    tau = np.linspace(0.0, 1.0, 2001)
    s, ds = minimum_jerk(tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    assert ds[0] == 0.0 and ds[-1] == pytest.approx(0.0)
    assert np.allclose(np.gradient(s, tau)[1:-1], ds[1:-1], atol=1e-5)
    assert np.all(np.diff(s) >= 0)


def test_start_posture_tilts_the_upper_arm_as_recorded_elbow_at_right_angle_and_hand_on_the_midline(model):
    q = start_posture(model)
    sh, el, hd = (model.frame_position(q, f) for f in ("shoulder", "elbow", "hand"))
    upper, fore = el - sh, hd - el
    tilt = np.array([np.tan(START_UPPER_ARM_FLEXION), -1.0, np.tan(START_UPPER_ARM_ABDUCTION)])
    assert np.allclose(upper / np.linalg.norm(upper), tilt / np.linalg.norm(tilt), atol=1e-12)
    assert abs(upper @ fore) < 1e-12
    assert fore[0] > 0  # forearm forward
    assert abs(hd[2]) < 1e-9  # hand on the mid-line, as the table's Start


@settings(max_examples=8, deadline=None)
@given(height=st.floats(1.45, 2.1), sex=st.sampled_from(["male", "female"]), side=st.sampled_from(["right", "left"]))
def test_start_posture_keeps_the_prosthetic_forearm_and_hand_clear_of_the_body(height, sex, side):
    arm = ArmModel.from_subject(Subject.from_height(height, sex=sex, side=side))
    c = arm.clearance(start_posture(arm))
    assert c.distance > 0.003, c  # the forearm beside the trunk's rounded front, not in it
    assert c.hand_distance > 0.03


def test_default_subject_starts_clear_of_the_trunk():
    arm = ArmModel.from_subject(DEFAULT_SUBJECT)
    assert arm.clearance(start_posture(arm)).distance > 0.01


def _grasp(path) -> tuple[float, float, float]:
    """The reconstructed first sample of one log: trunk-frame upper-arm flexion and abduction, clearance."""
    trial = read_trial(path)
    subject = read_subject(path.parents[4] / "userInfo.json")
    rec = reconstruct(trial, subject)
    arm, q = rec.model, rec.q[0]
    pin.framesForwardKinematics(arm.model, arm.data, q)
    trunk = arm.data.oMf[arm.model.getFrameId("trunk")].rotation
    u = trunk.T @ (arm.frame_position(q, "elbow") - arm.frame_position(q, "shoulder"))
    lateral = -u[2] if trial.side == "left" else u[2]
    return np.arctan2(u[0], -u[1]), np.arctan2(lateral, -u[1]), arm.clearance(q).distance


def _grasp_sample(per_group: int = 3):
    """:func:`_grasp` of up to ``per_group`` recorded trials per subject and modality, evenly
    spread over each group (reconstructed on the toolkit's local pool: a hundred solves)."""
    from toolkit.runtime.executor import map_tasks

    root = require_shared("data", "vrproep")
    groups: dict = {}
    for f in find_trials(root):
        groups.setdefault((f.subject, f.modality), []).append(f)
    paths = [files[k].path for files in groups.values()
             for k in np.unique(np.linspace(0, len(files) - 1, per_group).round().astype(int))]
    return np.array(map_tasks(_grasp, paths, chunksize=4))


def test_start_tilt_lies_within_the_quartiles_of_the_recorded_grasps_and_those_clear_the_trunk():
    a = _grasp_sample()
    for column, value in ((0, START_UPPER_ARM_FLEXION), (1, START_UPPER_ARM_ABDUCTION)):
        lo, hi = np.percentile(a[:, column], [25, 75])
        assert lo <= value <= hi, (np.degrees([lo, value, hi]), column)
    # Recorded forearms were beside the belly, not in it: the model's trunk must agree on the
    # recorded postures (a box of 0.14 h depth had half of S1-S3's grasps inside it).
    assert np.median(a[:, 2]) > 0.01


@pytest.mark.parametrize("name", TARGET_NAMES)
def test_ab_reaches_every_target_on_a_near_straight_path_within_limits(model, name):
    target = target_position(DEFAULT_SUBJECT, name)
    for rng in (None, np.random.default_rng(3)):
        m = able_bodied_reach(model, target, name, rng)
        hand = np.array([model.hand_position(q) for q in m.q])  # Pinocchio, independent of the planner
        assert np.linalg.norm(hand[-1] - target) < (0.003 if rng is None else 0.02)
        assert all(model.within_limits(q, tol=1e-9) for q in m.q)
        d = (hand[-1] - hand[0]) / np.linalg.norm(hand[-1] - hand[0])
        rel = hand - hand[0]
        off_line = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
        assert off_line.max() < (0.005 if rng is None else 0.05)
        assert np.allclose(np.diff(m.t), 1 / 90)


def test_trunk_joins_only_when_the_arm_cannot_reach(model):
    def c7_travel(name):
        m = able_bodied_reach(model, target_position(DEFAULT_SUBJECT, name), name)
        return np.linalg.norm(model.frame_position(m.q[-1], "c7") - model.frame_position(m.q[0], "c7"))

    assert c7_travel("close") < 0.005 and c7_travel("high") < 0.02
    assert c7_travel("far") > 0.1


def test_far_is_beyond_the_straight_arm_from_the_standing_shoulder():
    for s in (DEFAULT_SUBJECT, Subject.from_height(1.55, sex="female"), Subject.from_height(1.95)):
        m = ArmModel.from_subject(s)
        q = m.neutral()
        shoulder = m.frame_position(q, "shoulder")
        arm = s.l_u + s.l_l  # upper bound of the reach (elbow straight)
        assert np.linalg.norm(target_position(s, "far") - shoulder) > arm + 0.15


def test_unreachable_target_raises_planner_error(model):
    with pytest.raises(PlannerError, match="beyond the arm's reach"):
        able_bodied_reach(model, [2.5, 1.0, 0.0], "wall")
    with pytest.raises(PlannerError, match="3 finite"):
        able_bodied_reach(model, [np.nan, 1.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_dls_step_never_leaves_joint_limits(seed):
    model = ArmModel.from_subject()
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.lower, model.upper)
    model.update(q)
    v = rng.normal(0, 5.0, 3)
    qd = dls_step(model, q, model.jacobian("hand")[:3], v, np.ones(model.nq))
    nxt = q + qd / 90
    assert np.all(nxt >= model.lower - 1e-12) and np.all(nxt <= model.upper + 1e-12)
    assert np.all(np.abs(qd) <= model.velocity_limit + 1e-12)


def test_dls_step_keeps_tighter_limits_given_by_the_caller():
    model = ArmModel.from_subject()
    rng = np.random.default_rng(12)
    e = int(model.idx_q("prosthesis")[0])
    lower, upper = model.lower.copy(), model.upper.copy()
    lower[e], upper[e] = 1.0, 1.1
    for _ in range(30):
        q = np.clip(model.random_q(rng), lower, upper)
        model.update(q)
        qd = dls_step(model, q, model.jacobian("hand")[:3], rng.normal(0, 5.0, 3), np.ones(model.nq),
                      lower=lower, upper=upper)
        assert lower[e] - 1e-12 <= q[e] + qd[e] / 90 <= upper[e] + 1e-12


def test_batched_placements_equal_pinocchio_frame_placements():
    model = ArmModel.from_subject(Subject.from_height(1.62, sex="female", side="left"))
    q = np.random.default_rng(2).uniform(model.lower, model.upper, (25, model.nq))
    placed = model.placements(q, ("shoulder", "elbow", "hand", "c7", "acromion"))
    for f, (pos, rot) in placed.items():
        for k in range(q.shape[0]):
            ref = model.frame_placement(q[k], f)
            assert np.allclose(pos[k], ref.translation, atol=1e-12)
            assert np.allclose(rot[k], ref.rotation, atol=1e-12)


def test_one_pass_jacobian_is_the_arm_models_world_hand_jacobian_and_matches_finite_differences():
    model = ArmModel.from_subject()
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = model.random_q(rng)
        model.update(q)
        jac = model.jacobian("hand")[:3]
        assert np.allclose(jac, model.frame_jacobian(q, "hand", "world")[:3], atol=1e-12)
        fd = np.empty_like(jac)
        for i in range(model.nq):
            dq = np.zeros(model.nq)
            dq[i] = 1e-6
            fd[:, i] = (model.hand_position(q + dq) - model.hand_position(q - dq)) / 2e-6
        assert np.allclose(jac, fd, atol=1e-8)

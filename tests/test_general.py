"""General task-space synergy (frame Jacobians) against the paper's closed form, brute-force least
squares, finite-difference kinematics and simulated reaches."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from toolkit.arm.human_description import human_description_arm
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW, Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.errors import FrameError, ModelError, SynergyInputError
from toolkit.synergy.bounded_qp import box_least_squares
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.planar import elbow_velocity_scalar

FAST = Prosthesis(elbow_velocity_limit=100.0)  # planar checks: keep the velocity bound inactive
ARM = ArmModel.from_subject(DEFAULT_SUBJECT, FAST)
ARM_WRIST = ArmModel.from_subject(DEFAULT_SUBJECT, Prosthesis(wrist=True))
U_SFLEX = 5  # index of shoulder_flexion among the user joints (trunk, shoulder): the qd_u layout
I_SH = ARM.idx_q("shoulder")  # q indices of the shoulder joints (rotation, abduction, flexion)
I_SFLEX, I_ELBOW = int(I_SH[2]), int(ARM.idx_q("prosthesis")[0])
I_USER = ARM.idx_q([*ARM.groups["trunk"], *ARM.groups["shoulder"]])  # q indices of the user joints
I_WRIST = int(ARM_WRIST.idx_q("wrist_rotation")[0])


def full(*values: float) -> np.ndarray:
    """q of the toolkit model from trunk (3), shoulder (3) and prosthesis angles: the girdle at zero."""
    return np.insert(np.asarray(values, dtype=float), 3, [0.0, 0.0])


def closed_form_qd_e(q_s, q_e, qd_s, l_u, l_l):
    """The paper's planar synergy (method.md section 3) from toolkit.synergy.planar, no limit."""
    out = elbow_velocity_scalar(float(q_s), float(q_e), float(qd_s), l_u, l_l, qd_max=1e6)
    assert not out.limited
    return out.qd_e


def planar_angles(arm: ArmModel, q):
    """Shoulder angle q_s of the upper arm from x_D about z_D, from frame positions only ({R} origin
    = shoulder centre on the toolkit model), plus the {D} axes."""
    r_se = arm.position_in_reference(q, "elbow")
    x_d = arm.position_in_reference(q, "hand")
    x_d = x_d / np.linalg.norm(x_d)
    z_d = np.cross(r_se, x_d)
    z_d /= np.linalg.norm(z_d)
    y_d = np.cross(z_d, x_d)
    q_s = np.arctan2(r_se @ y_d, r_se @ x_d)
    return q_s, x_d, y_d, z_d


def fd_jacobian(arm: ArmModel, q, cols, frame="hand", h=1e-6):
    """Central finite differences of the hand position in {R}: independent of Pinocchio's Jacobian."""
    out = np.zeros((3, len(cols)))
    for k, i in enumerate(cols):
        dq = np.zeros(arm.nq)
        dq[i] = h
        out[:, k] = (arm.position_in_reference(q + dq, frame) - arm.position_in_reference(q - dq, frame)) / (2 * h)
    return out


def min_jerk(t, T):
    s = np.clip(t / T, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / T


# --- planar equivalence -------------------------------------------------------------------------

@settings(max_examples=150, deadline=None)
@given(
    trunk=st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3),
    rot=st.floats(-1.5, 1.2), abd=st.floats(-0.5, 2.5), flex=st.floats(-1.0, 2.8),
    q_e=st.floats(0.2, 2.3), qd_s=st.floats(-3.0, 3.0),
)
def test_in_plane_shoulder_motion_matches_closed_form(trunk, rot, abd, flex, q_e, qd_s):
    q = full(*trunk, rot, abd, flex, q_e)
    q_s, *_ = planar_angles(ARM, q)
    assume(abs(np.cos(q_s + q_e)) > 0.15)  # away from the forearm-perpendicular singularity
    syn = GeneralSynergy(ARM, damping=0.0, dt=1e-4)
    syn.engage(q)
    qd_u = np.zeros(6)
    qd_u[U_SFLEX] = qd_s  # shoulder_flexion turns about the S-E-H plane normal
    step = syn.step(q, qd_u)
    ref = closed_form_qd_e(q_s, q_e, qd_s, DEFAULT_SUBJECT.l_u, DEFAULT_SUBJECT.l_l)
    assert not step.at_limit
    assert abs(step.qd_p[0] - ref) <= 1e-9 * max(1.0, abs(ref))
    assert np.linalg.norm(step.v_perp) < 1e-9


def test_human_description_in_plane_motion_matches_closed_form():
    """The same equivalence on example-robot-data's human (y-up, upper arm along -y): the shoulder
    turns about the elbow axis through the three shoulder joints."""
    arm = human_description_arm()
    syn = GeneralSynergy(arm, damping=0.0, dt=1e-4, origin_frame="left_shoulder_Z")
    iq = {n: i for i, n in enumerate(arm.joint_names)}
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        q = np.zeros(arm.nq)
        for n in arm.groups["trunk"]:
            q[iq[n]] = rng.uniform(-0.3, 0.3)
        for n, (lo, hi) in zip(arm.groups["shoulder"], [(-1.0, 1.0), (-0.5, 1.5), (-1.0, 1.0)], strict=True):
            q[iq[n]] = rng.uniform(lo, hi)
        q[iq["left_elbow_Z"]] = rng.uniform(0.3, 2.2)
        p_s = arm.position_in_reference(q, "left_shoulder_Z")
        r_se = arm.position_in_reference(q, "elbow") - p_s
        r_sh = arm.position_in_reference(q, "hand") - p_s
        x_d = r_sh / np.linalg.norm(r_sh)
        z_d = np.cross(r_se, x_d)
        z_d /= np.linalg.norm(z_d)
        q_s = np.arctan2(r_se @ np.cross(z_d, x_d), r_se @ x_d)
        q_e = q[iq["left_elbow_Z"]]
        if abs(np.cos(q_s + q_e)) < 0.2:
            continue
        # shoulder angular velocity w = z_D (rad/s) through the shoulder joints (angular rows of
        # the elbow Jacobian relative to {R})
        sh = arm.idx_q("shoulder")
        j_ang = arm.frame_jacobian(q, "elbow", reference="shoulder")[3:, sh]
        qd_sh = np.linalg.solve(j_ang, 0.7 * z_d)
        syn.engage(q)
        qd_u = np.zeros(len(syn.user_joints))
        qd_u[[syn.user_joints.index(n) for n in arm.groups["shoulder"]]] = qd_sh
        step = syn.step(q, qd_u)
        l_u = np.linalg.norm(r_se)
        l_l = np.linalg.norm(r_sh - r_se)
        ref = closed_form_qd_e(q_s, q_e, 0.7, l_u, l_l)
        assert abs(step.qd_p[0] - ref) <= 1e-9 * max(1.0, abs(ref))
        checked += 1
    assert checked >= 20


def test_jacobians_equal_the_relative_jacobian_of_arm_model_on_both_models():
    """The step's shortcut (columns of joints supporting {R} are zero, the others are R^T times the
    world-aligned hand column) against ArmModel's general relative-velocity formula."""
    human = human_description_arm()
    rng = np.random.default_rng(21)
    for arm in (ARM_WRIST, human):
        syn = GeneralSynergy(arm)
        for _ in range(10):
            q = arm.random_q(rng)
            full = arm.frame_jacobian(q, "hand", reference="shoulder")[:3]
            j_u, j_p = syn.jacobians(q)
            np.testing.assert_allclose(j_u, full[:, arm.idx_q(syn.user_joints)], atol=1e-12)
            np.testing.assert_allclose(j_p, full[:, arm.idx_q(syn.prosthetic_joints)], atol=1e-12)
            np.testing.assert_allclose(syn.hand_in_reference(q), arm.position_in_reference(q, "hand"), atol=1e-12)


# --- 3-D optimality -----------------------------------------------------------------------------

def test_out_of_plane_shoulder_velocity_leaves_least_perpendicular_velocity():
    """Engage in a planar posture, then move the arm out of the switch-on S-E-H plane: the general
    step reaches the least-squares minimum of the perpendicular hand velocity (finite-difference
    Jacobians, np.linalg.lstsq); the planar formula on the angles projected on the switch-on plane
    does not."""
    rng = np.random.default_rng(11)
    syn = GeneralSynergy(ARM, damping=0.0, dt=1e-3)
    cols_u, cols_p = ARM.idx_q(syn.user_joints), ARM.idx_q(syn.prosthetic_joints)
    ratios = []
    for _ in range(40):
        q0 = full(*rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 0.5), rng.uniform(0, 1),
                  rng.uniform(0, 1.2), rng.uniform(0.6, 1.8))
        d = syn.engage(q0)
        _, x_d, y_d, _ = planar_angles(ARM, q0)
        q = q0.copy()
        q[I_SH[:2]] += rng.uniform(-0.4, 0.4, 2)  # shoulder rotation / abduction since switch-on
        qd_u = np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3)])

        def proj_angle(qq, a="shoulder", b="elbow", x_d=x_d, y_d=y_d):
            r = ARM.position_in_reference(qq, b) - ARM.position_in_reference(qq, a)
            return np.arctan2(r @ y_d, r @ x_d)

        q_s = proj_angle(q)
        q_e = proj_angle(q, "elbow", "hand") - q_s
        if abs(np.cos(q_s + q_e)) < 0.2:
            continue
        step = syn.step(q, qd_u)
        P = np.eye(3) - np.outer(d, d)
        j_u, j_p = fd_jacobian(ARM, q, cols_u), fd_jacobian(ARM, q, cols_p)
        x_ls, *_ = np.linalg.lstsq(P @ j_p, -P @ j_u @ qd_u, rcond=None)
        best = np.linalg.norm(P @ (j_u @ qd_u + j_p @ x_ls))
        v_general = np.linalg.norm(P @ (j_u @ qd_u + j_p @ step.qd_p))
        assert abs(step.qd_p[0] - x_ls[0]) < 1e-6 * max(1, abs(x_ls[0]))
        assert v_general <= best + 1e-8
        h = 1e-6
        dq = np.zeros(ARM.nq)
        dq[cols_u] = qd_u * h
        qd_s = (proj_angle(q + dq) - proj_angle(q - dq)) / (2 * h)
        qd_e_planar = closed_form_qd_e(q_s, q_e, qd_s, DEFAULT_SUBJECT.l_u, DEFAULT_SUBJECT.l_l)
        v_planar = np.linalg.norm(P @ (j_u @ qd_u + j_p[:, 0] * qd_e_planar))
        assert v_planar >= v_general - 1e-9
        ratios.append((v_planar - v_general) / max(v_general, 1e-3))
    print(f"\nplanar formula on projected angles: perpendicular hand velocity above the general minimum by "
          f"{np.median(ratios) * 100:.1f} % (median), {np.max(ratios) * 100:.1f} % (max) over {len(ratios)} postures")
    assert len(ratios) >= 20
    assert np.median(ratios) > 0.01  # the planar formula leaves clearly more perpendicular velocity


# --- simulated Far reach ------------------------------------------------------------------------

def _rot(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _shoulder_angles(R):
    """Toolkit shoulder joints (rotation +y, abduction -x, flexion +z: R = Ry(a) Rx(-b) Rz(c))."""
    beta = np.arcsin(-R[1, 2])
    return np.array([np.arctan2(R[0, 2], R[2, 2]), -beta, np.arctan2(R[1, 0], R[1, 1])])


def _far_reach(gain, fs=90.0, T=1.5, flex=0.7, abd=0.0, roll=0.0):
    """Shoulder flexion ramp (minimum jerk) from the Start posture (upper arm down, elbow 90 deg),
    plus an out-of-plane motion: shoulder abduction ``abd`` (rad), or a roll ``roll`` (rad) of the
    whole arm about the reach line (all three shoulder joints move). The shoulder follows the
    continuous profile, sampled at ``fs`` with its exact velocity; the elbow integrates the synergy.
    Returns the max perpendicular deviation (m) and its max components along the direction the
    elbow can move the hand (controllable) and normal to it (not controllable by the elbow)."""
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, gain=gain, dt=1.0 / fs)
    q = arm.neutral()
    q[I_ELBOW] = np.pi / 2
    d = syn.engage(q)
    P = np.eye(3) - np.outer(d, d)
    sh = arm.idx_q("shoulder")

    def shoulder(t):  # upper-arm orientation in {R}: roll about d, after flexion about z_R
        s = min_jerk(t, T)[0]
        return _shoulder_angles(_rot(d, roll * s) @ _rot([0, 0, 1], flex * s)) if roll else np.array(
            [0.0, abd * s, flex * s])

    if roll:  # the joint angles reproduce the intended upper-arm orientation
        s_mid = min_jerk(0.7 * T, T)[0]
        np.testing.assert_allclose(arm.frame_placement(full(0, 0, 0, *shoulder(0.7 * T), 1.0), "elbow").rotation,
                                   _rot(d, roll * s_mid) @ _rot([0, 0, 1], flex * s_mid), atol=1e-12)
    dev = np.zeros((int(T * fs) + 1, 3))
    for k in range(dev.shape[0]):
        t = k / fs
        q[sh] = shoulder(t)
        qd_u = np.zeros(6)
        qd_u[3:] = (shoulder(t + 1e-6) - shoulder(t - 1e-6)) / 2e-6
        e = syn.perpendicular_error(q)
        c = P @ syn.jacobians(q)[1][:, 0]  # the only perpendicular direction the elbow moves the hand
        c /= np.linalg.norm(c)
        dev[k] = [np.linalg.norm(e), abs(e @ c), abs(e @ np.cross(d, c))]
        step = syn.step(q, qd_u)
        assert not step.at_limit
        q[I_ELBOW] += step.qd_p[0] / fs
    return dev.max(axis=0)


def test_far_reach_closed_loop_removes_drift_of_open_loop_integration():
    open_roll = _far_reach(0.0, roll=0.25)
    closed_roll = _far_reach(50.0, roll=0.25)
    print(f"\nFar reach, flexion + roll about the line, 90 Hz: max perpendicular deviation "
          f"open loop {open_roll[0] * 1e3:.3f} mm, closed loop (50/s) {closed_roll[0] * 1e3:.3f} mm")
    assert open_roll[0] > 1e-3  # the open loop visibly drifts
    assert closed_roll[0] * 10 <= open_roll[0]


def test_far_reach_with_abduction_keeps_only_the_uncontrollable_deviation():
    """Abduction moves the hand out of the S-E-H plane, which a 1-DOF elbow cannot cancel: that
    component is the same open or closed loop; the controllable drift shrinks >= 10x."""
    open_abd = _far_reach(0.0, abd=0.03)
    closed_abd = _far_reach(50.0, abd=0.03)
    print(f"\nFar reach, flexion + 0.03 rad abduction, 90 Hz: max perpendicular deviation open loop "
          f"{open_abd[0] * 1e3:.3f} mm (controllable {open_abd[1] * 1e3:.3f}, not {open_abd[2] * 1e3:.3f}), "
          f"closed loop {closed_abd[0] * 1e3:.3f} mm (controllable {closed_abd[1] * 1e3:.3f}, "
          f"not {closed_abd[2] * 1e3:.3f})")
    assert closed_abd[1] * 10 <= open_abd[1]
    assert abs(closed_abd[2] - open_abd[2]) < 0.05 * open_abd[2]


# --- known target -------------------------------------------------------------------------------

def test_known_target_line_points_from_hand_to_target():
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, dt=1 / 90, damping=0.0)
    q = arm.neutral()
    q[I_ELBOW] = np.pi / 2
    p_h0 = syn.hand_in_reference(q)
    target = p_h0 + np.array([0.15, 0.1, 0.0])
    d = syn.engage(q, target=target)
    np.testing.assert_allclose(d, (target - p_h0) / np.linalg.norm(target - p_h0), atol=1e-15)
    for k in range(60):
        qd_u = np.zeros(6)
        qd_u[5] = 0.5 * min_jerk(k / 90, 60 / 90)[1]
        step = syn.step(q, qd_u)
        p_h = syn.hand_in_reference(q)
        np.testing.assert_allclose(step.d, (target - p_h) / np.linalg.norm(target - p_h), atol=1e-12)
        assert np.linalg.norm(step.v_perp) < 1e-9
        q[I_SFLEX] += qd_u[5] / 90
        q[I_ELBOW] += step.qd_p[0] / 90
    p_h = syn.hand_in_reference(q)
    u = (target - p_h0) / np.linalg.norm(target - p_h0)
    off = (p_h - p_h0) - u * ((p_h - p_h0) @ u)
    assert np.linalg.norm(off) < 2e-3  # the hand moved towards the target on (near) the line
    assert (p_h - p_h0) @ u > 0.05


def test_world_target_is_converted_into_the_moving_reference_frame():
    arm = ArmModel.from_subject()
    q = arm.neutral()
    q[:3] = [0.2, -0.1, 0.15]
    q[I_ELBOW] = 1.2
    target_w = arm.hand_position(q) + np.array([0.2, 0.05, -0.1])
    o_r = arm.frame_placement(q, "shoulder")
    target_r = o_r.rotation.T @ (target_w - o_r.translation)
    a, b = GeneralSynergy(arm), GeneralSynergy(arm)
    np.testing.assert_allclose(a.engage(q, target=target_w, target_frame="world"),
                               b.engage(q, target=target_r), atol=1e-12)
    for dq in ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.1, -0.2, 0.3, 0.2]):  # {R} as at engage
        qd_u = np.array([0.3, -0.2, 0.1, 0.5, 0.4, -0.6])
        sa, sb = a.step(q + full(*dq), qd_u), b.step(q + full(*dq), qd_u)
        for x, y in zip(sa, sb, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-12)


def test_trunk_motion_alone_needs_no_prosthetic_motion():
    syn = GeneralSynergy(ARM, dt=1e-3)
    q = full(0.1, 0.2, -0.1, 0.3, 0.4, 0.6, 1.1)
    syn.engage(q)
    step = syn.step(q, np.array([0.8, -0.5, 0.6, 0.0, 0.0, 0.0]))
    assert step.qd_p[0] == 0.0
    assert np.linalg.norm(step.v_perp) < 1e-15


# --- limits -------------------------------------------------------------------------------------

def test_steps_never_leave_the_joint_limits_and_report_the_binding_bound():
    arm = ArmModel.from_subject()  # paper elbow: 5..140 deg, 3 rad/s
    rng = np.random.default_rng(5)
    syn = GeneralSynergy(arm, dt=1 / 90)
    seen = set()
    for _ in range(20):
        q = arm.neutral()
        q[I_SH] = [rng.uniform(-0.5, 0.5), rng.uniform(0, 1), rng.uniform(0, 1)]
        q[I_ELBOW] = rng.uniform(0.3, 2.2)
        syn.engage(q)
        sign = rng.choice([-1.0, 1.0])
        for _ in range(90):
            qd_u = np.zeros(6)
            qd_u[5] = sign * 2.0
            step = syn.step(q, qd_u)
            q[I_SH] += qd_u[3:] / 90
            q[I_SH] = np.clip(q[I_SH], arm.lower[I_SH], arm.upper[I_SH])
            q[I_ELBOW] += step.qd_p[0] / 90
            assert arm.within_limits(q)
            assert abs(step.qd_p[0]) <= arm.velocity_limit[I_ELBOW]
            for joint, kind in step.active:
                seen.add(kind)
                assert joint == "elbow_flexion"
                bound = {"lower": (arm.lower[I_ELBOW] - (q[I_ELBOW] - step.qd_p[0] / 90)) * 90,
                         "upper": (arm.upper[I_ELBOW] - (q[I_ELBOW] - step.qd_p[0] / 90)) * 90,
                         "velocity_min": -3.0, "velocity_max": 3.0}[kind]
                assert step.qd_p[0] == pytest.approx(bound, abs=1e-9)
    assert {"lower", "velocity_min", "velocity_max"} <= seen


def test_at_the_position_limit_the_hand_leaves_the_line_and_the_step_says_so():
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, dt=1 / 90)
    q = arm.neutral()
    q[I_SFLEX] = 0.9
    q[I_ELBOW] = arm.lower[I_ELBOW] + 0.01  # almost straight: extension is nearly exhausted
    syn.engage(q, direction=[1.0, 0.0, 0.0])
    qd_u = np.zeros(6)
    qd_u[5] = 1.0  # raising the arm: keeping the hand on the horizontal line needs extension
    free = GeneralSynergy(ArmModel.from_subject(prosthesis=Prosthesis(elbow_min=0.0, elbow_velocity_limit=100)),
                          dt=1 / 90, damping=0.0)
    free.engage(q, direction=[1.0, 0.0, 0.0])
    unconstrained = free.step(q, qd_u)
    step = syn.step(q, qd_u)
    assert unconstrained.qd_p[0] < -0.01 * 90  # would leave the range within this step
    assert step.at_limit and step.active == (("elbow_flexion", "lower"),)
    assert step.qd_p[0] == pytest.approx(-0.01 * 90, abs=1e-12)
    assert arm.within_limits(q + np.eye(arm.nq)[I_ELBOW] * step.qd_p[0] / 90)
    assert np.linalg.norm(step.v_perp) > 1e-3  # the hand leaves the line instead
    assert np.linalg.norm(unconstrained.v_perp) < 1e-9


def test_box_least_squares_matches_a_dense_grid_search():
    rng = np.random.default_rng(2)
    for n in (1, 2, 3):
        for _ in range(10):
            A, b = rng.normal(size=(3, n)), rng.normal(size=3)
            lo, hi = -rng.uniform(0.05, 1, n), rng.uniform(0.05, 1, n)
            x, _ = box_least_squares(A, b, 1e-3, lo, hi)
            grid = np.stack(np.meshgrid(*[np.linspace(lo[i], hi[i], 41 if n < 3 else 21) for i in range(n)]),
                            -1).reshape(-1, n)
            cost = np.sum((grid @ A.T - b) ** 2, axis=1) + 1e-3 * np.sum(grid**2, axis=1)
            f_x = np.sum((A @ x - b) ** 2) + 1e-3 * x @ x
            assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
            assert f_x <= cost.min() + 1e-12


# --- redundancy ---------------------------------------------------------------------------------

@pytest.mark.parametrize("secondary", ["neutral", "palm"])
def test_secondary_objective_changes_the_wrist_not_the_perpendicular_hand_velocity(secondary):
    rng = np.random.default_rng(7)
    base = GeneralSynergy(ARM_WRIST, dt=1 / 90)
    sec = GeneralSynergy(ARM_WRIST, dt=1 / 90, secondary=secondary, secondary_gain=3.0)
    i_w = ARM_WRIST.joint_names.index("wrist_rotation")
    moved = 0
    for _ in range(20):
        q = full(*rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.5, 0.5), rng.uniform(0, 1), rng.uniform(0, 1),
                 rng.uniform(0.4, 2.0), rng.uniform(-1.2, 1.2))
        qd_u = rng.uniform(-0.5, 0.5, 6)
        base.engage(q)
        sec.engage(q)
        rot_r0 = ARM_WRIST.frame_placement(q, "shoulder").rotation.T @ ARM_WRIST.frame_placement(q, "hand").rotation
        q[i_w] += 0.2 * np.sign(q[i_w] + 1e-3)  # the palm turned since switch-on
        r0, r1 = base.step(q, qd_u), sec.step(q, qd_u)
        assert np.linalg.norm(r1.v_perp - r0.v_perp) < 1e-9
        # and the hand velocity predicted independently with finite differences agrees
        j = fd_jacobian(ARM_WRIST, q, range(ARM_WRIST.nq))
        P = np.eye(3) - np.outer(r0.d, r0.d)
        v0 = P @ (j[:, I_USER] @ qd_u + j[:, [I_ELBOW, I_WRIST]] @ r0.qd_p)
        v1 = P @ (j[:, I_USER] @ qd_u + j[:, [I_ELBOW, I_WRIST]] @ r1.qd_p)
        assert np.linalg.norm(v1 - v0) < 1e-9
        assert r1.qd_p[0] == pytest.approx(r0.qd_p[0], abs=1e-12)
        assert abs(r0.qd_p[1]) < 1e-9  # the wrist does not move the grasp point
        if secondary == "neutral":
            expected = np.clip(-3.0 * q[i_w], -3.0, 3.0)
            assert r1.qd_p[1] == pytest.approx(expected, abs=1e-6)
        else:
            # the wrist velocity is the damped 1-D least squares of the hand angular velocity
            # relative to {R} against -gain * (orientation error), given the elbow, then bounded
            jw = ARM_WRIST.frame_jacobian(q, "hand", reference="shoulder")[3:]
            rot_r = ARM_WRIST.frame_placement(q, "shoulder").rotation.T @ ARM_WRIST.frame_placement(q, "hand").rotation
            want = -3.0 * pin.log3(rot_r @ rot_r0.T) - jw[:, I_USER] @ qd_u - jw[:, I_ELBOW] * r1.qd_p[0]
            w_free = jw[:, I_WRIST] @ want / (jw[:, I_WRIST] @ jw[:, I_WRIST] + sec.damping)
            lo = max(-3.0, (ARM_WRIST.lower[i_w] - q[i_w]) * 90)
            hi = min(3.0, (ARM_WRIST.upper[i_w] - q[i_w]) * 90)
            assert r1.qd_p[1] == pytest.approx(np.clip(w_free, lo, hi), abs=1e-9)
        moved += abs(r1.qd_p[1]) > 1e-3
    assert moved >= 15


def test_palm_secondary_restores_the_switch_on_hand_orientation():
    syn = GeneralSynergy(ARM_WRIST, dt=1 / 90, secondary="palm", secondary_gain=20.0)
    q = full(0, 0, 0, 0.2, 0.3, 0.5, 1.2, 0.0)
    syn.engage(q)
    rot0 = ARM_WRIST.frame_placement(q, "hand").rotation
    q[I_WRIST] = 0.4  # turn the wrist away, the user holds still
    for _ in range(200):
        q[I_WRIST] += syn.step(q, np.zeros(6)).qd_p[1] / 90
    rot = ARM_WRIST.frame_placement(q, "hand").rotation
    assert np.linalg.norm(rot - rot0) < 1e-6
    assert abs(q[I_WRIST]) < 1e-6


# --- bad input ----------------------------------------------------------------------------------

def test_unknown_joint_and_frame_names_are_model_errors():
    with pytest.raises(ModelError, match="shoulder_flexon"):
        GeneralSynergy(ARM, user_joints=["shoulder_flexon"])
    with pytest.raises(ModelError, match="elbow_flex"):
        GeneralSynergy(ARM, prosthetic_joints=["elbow_flex"])
    with pytest.raises(ModelError, match="palm"):
        GeneralSynergy(ARM, hand_frame="palm")
    with pytest.raises(ModelError, match="both user and prosthetic"):
        GeneralSynergy(ARM, user_joints=["shoulder_flexion", "elbow_flexion"])


def test_zero_length_direction_is_a_frame_error():
    syn = GeneralSynergy(ARM)
    q = ARM.neutral()
    q[I_ELBOW] = 1.0
    with pytest.raises(FrameError, match="zero-length"):
        syn.engage(q, direction=[0.0, 0.0, 0.0])
    with pytest.raises(FrameError, match="target - hand"):
        syn.engage(q, target=syn.hand_in_reference(q))


def test_nan_measurements_and_bad_shapes_are_input_errors():
    syn = GeneralSynergy(ARM)
    q = ARM.neutral()
    q[I_ELBOW] = 1.0
    with pytest.raises(SynergyInputError, match="engage"):
        syn.step(q, np.zeros(6))
    syn.engage(q)
    bad_q = q.copy()
    bad_q[I_SH[1]] = np.nan
    with pytest.raises(SynergyInputError, match="shoulder_abduction"):
        syn.step(bad_q, np.zeros(6))
    with pytest.raises(SynergyInputError, match="shoulder_flexion"):
        syn.step(q, np.array([0, 0, 0, 0, 0, np.inf]))
    with pytest.raises(SynergyInputError, match="qd_u"):
        syn.step(q, np.zeros(5))
    with pytest.raises(SynergyInputError, match="direction"):
        syn.engage(q, direction=[1.0, np.nan, 0.0])
    out = q.copy()
    out[I_ELBOW] = 3.0
    with pytest.raises(SynergyInputError, match="elbow_flexion"):
        syn.step(out, np.zeros(6))
    for kw in ({"damping": -1.0}, {"dt": 0.0}, {"gain": np.nan}, {"secondary": "wrist"}, {"secondary": "neutral"}):
        with pytest.raises(SynergyInputError):
            GeneralSynergy(ARM, **kw)


@pytest.mark.parametrize("gain", [0.0, 15.0])
def test_two_joint_step_equals_scipy_bounded_least_squares_and_keeps_the_hand_velocity(gain):
    """The scalar elbow + wrist step (primary, "neutral" and "palm" secondary) against SciPy's bounded
    least squares (BVLS) of the damped primary, and the secondary along the null line (the wrist
    axis) clipped to the bounds; bounds active in part of the cases."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(31)
    plain = GeneralSynergy(ARM_WRIST, gain=gain, damping=1e-4)
    neutral = GeneralSynergy(ARM_WRIST, gain=gain, damping=1e-4, secondary="neutral", secondary_gain=4.0)
    palm = GeneralSynergy(ARM_WRIST, gain=gain, damping=1e-4, secondary="palm", secondary_gain=4.0)
    lower, upper, vmax = plain.limits
    limited = palm_limited = 0
    for _ in range(60):
        q = ARM_WRIST.random_q(rng)
        q[I_WRIST] = rng.choice([lower[1], upper[1], rng.uniform(lower[1], upper[1])])
        plain.engage(q)
        neutral.engage(q)
        palm.engage(q)
        rot_r0 = ARM_WRIST.frame_placement(q, "shoulder").rotation.T @ ARM_WRIST.frame_placement(q, "hand").rotation
        q[I_USER] += rng.normal(0, 0.02, 6)
        q[I_USER] = np.clip(q[I_USER], ARM_WRIST.lower[I_USER], ARM_WRIST.upper[I_USER])
        qd_u = rng.normal(0, 2.0, 6)
        j_u, j_p = plain.jacobians(q)
        d = plain.d
        P = np.eye(3) - np.outer(d, d)
        e = P @ (plain.hand_in_reference(q) - plain.p0)
        A, b = P @ j_p, -P @ (j_u @ qd_u) - gain * e
        q_p = q[plain.p_idx]
        lo = np.maximum(-vmax, (lower - q_p) * 90)
        hi = np.maximum(np.minimum(vmax, (upper - q_p) * 90), lo)
        ref = lsq_linear(np.vstack([A, 1e-2 * np.eye(2)]), np.r_[b, 0, 0], bounds=(lo, hi), method="bvls",
                         tol=1e-14).x
        step = plain.step(q, qd_u)
        np.testing.assert_allclose(step.qd_p, ref, atol=1e-9)
        np.testing.assert_allclose(step.v_perp, A @ step.qd_p - b - gain * e, atol=1e-9)
        limited += step.at_limit
        sec = neutral.step(q, qd_u)
        np.testing.assert_allclose(sec.v_perp, step.v_perp, atol=1e-9)  # null space: same hand velocity
        # the wrist does not move the grasp point: the null line of P J_p is the wrist axis, and the
        # secondary turns the wrist towards neutral within its bounds (the elbow as the primary)
        assert np.linalg.norm(A[:, 1]) < 1e-12
        assert sec.qd_p[0] == pytest.approx(step.qd_p[0], abs=1e-11)
        assert sec.qd_p[1] == pytest.approx(np.clip(-4.0 * (q_p[1] - neutral.neutral[1]), lo[1], hi[1]), abs=1e-9)
        # "palm": the wrist is the damped 1-D least squares of the hand angular velocity in {R}
        # against -gain * (orientation error from switch-on), given the elbow, then bounded
        pv = palm.step(q, qd_u)
        np.testing.assert_allclose(pv.v_perp, step.v_perp, atol=1e-9)
        assert pv.qd_p[0] == pytest.approx(step.qd_p[0], abs=1e-11)
        assert pv.at_limit == step.at_limit and pv.active == step.active
        jw = ARM_WRIST.frame_jacobian(q, "hand", reference="shoulder")[3:]
        rot_r = ARM_WRIST.frame_placement(q, "shoulder").rotation.T @ ARM_WRIST.frame_placement(q, "hand").rotation
        want = -4.0 * pin.log3(rot_r @ rot_r0.T) - jw[:, I_USER] @ qd_u - jw[:, I_ELBOW] * pv.qd_p[0]
        w_free = jw[:, I_WRIST] @ want / (jw[:, I_WRIST] @ jw[:, I_WRIST] + 1e-4)
        assert pv.qd_p[1] == pytest.approx(np.clip(w_free, lo[1], hi[1]), abs=1e-9)
        palm_limited += not lo[1] < pv.qd_p[1] < hi[1]
    assert limited >= 5
    assert palm_limited >= 3


def test_two_joint_known_target_step_equals_scipy_bounded_least_squares():
    """Known-target variant with elbow + wrist: the line runs from the current hand to the target
    ({R} or world), no position feedback; the scalar step against SciPy's BVLS."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(41)
    lower, upper, vmax = GeneralSynergy(ARM_WRIST).limits
    for frame in ("shoulder", "world"):
        syn = GeneralSynergy(ARM_WRIST, damping=1e-4)
        for _ in range(20):
            q = ARM_WRIST.random_q(rng)
            target = rng.uniform(-0.6, 0.6, 3) + (ARM_WRIST.hand_position(q) if frame == "world" else 0.0)
            syn.engage(q, target=target, target_frame=frame)
            qd_u = rng.normal(0, 2.0, 6)
            step = syn.step(q, qd_u)
            p_h = syn.hand_in_reference(q)
            if frame == "world":
                o_r = ARM_WRIST.frame_placement(q, "shoulder")
                target_r = o_r.rotation.T @ (target - o_r.translation)
            else:
                target_r = target
            d = (target_r - p_h) / np.linalg.norm(target_r - p_h)
            j_u, j_p = syn.jacobians(q)
            P = np.eye(3) - np.outer(d, d)
            A, b = P @ j_p, -P @ (j_u @ qd_u)
            q_p = q[syn.p_idx]
            lo = np.maximum(-vmax, (lower - q_p) * 90)
            hi = np.maximum(np.minimum(vmax, (upper - q_p) * 90), lo)
            ref = lsq_linear(np.vstack([A, 1e-2 * np.eye(2)]), np.r_[b, 0, 0], bounds=(lo, hi), method="bvls",
                             tol=1e-14).x
            np.testing.assert_allclose(step.d, d, atol=1e-12)
            np.testing.assert_allclose(step.qd_p, ref, atol=1e-9)
            np.testing.assert_allclose(step.e_perp, 0.0)


@pytest.mark.parametrize("gain", [0.0, 3.0])
@pytest.mark.parametrize("first", ["direction", "target"])
def test_a_refused_engage_leaves_the_previous_line_in_force(gain, first):
    arm = ArmModel.from_subject(DEFAULT_SUBJECT)
    syn = GeneralSynergy(arm, gain=gain)
    q = arm.neutral()
    q[arm.idx_q(["shoulder_flexion"])] = 0.4
    q[arm.idx_q(["elbow_flexion"])] = 0.9
    hand = syn.hand_in_reference(q)
    syn.engage(q, **({"target": hand + [0.3, 0.0, 0.1]} if first == "target" else {}))
    q2 = q.copy()
    q2[arm.idx_q(["shoulder_flexion", "shoulder_abduction"])] += [0.05, 0.02]
    qd_u = np.full(len(syn.user_joints), 0.3)
    before = syn.step(q2, qd_u)
    for bad in ({"target": hand}, {"target": [np.nan, 0, 0]}, {"direction": [0, 0, 0]},
                {"target": hand + 0.1, "target_frame": "hips"}):
        with pytest.raises((SynergyInputError, FrameError)):
            syn.engage(q, **bad)
        after = syn.step(q2, qd_u)
        for field in ("qd_p", "v_perp", "e_perp", "d"):
            np.testing.assert_array_equal(getattr(after, field), getattr(before, field), err_msg=f"{bad} {field}")
    # A later engage without a target does switch the target off.
    syn.engage(q)
    assert syn.step(q, qd_u).d is syn.step(q2, qd_u).d  # the engaged line, shared read-only


@pytest.mark.parametrize("gain", [0.0, 3.0])
def test_a_pickled_engaged_synergy_steps_like_the_original(gain):
    import pickle

    arm = ArmModel.from_subject(DEFAULT_SUBJECT)
    syn = GeneralSynergy(arm, gain=gain)
    q = arm.neutral()
    q[arm.idx_q(["shoulder_flexion"])] = 0.4
    q[arm.idx_q(["elbow_flexion"])] = 0.9
    syn.engage(q)
    copy = pickle.loads(pickle.dumps(syn))
    assert copy.arm_model is not arm
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = q + rng.normal(0.0, 0.02, arm.nq)
        qd_u = rng.normal(0.0, 0.5, len(syn.user_joints))
        a, b = syn.step(q, qd_u), copy.step(q, qd_u)
        np.testing.assert_array_equal(b.qd_p, a.qd_p)
        np.testing.assert_array_equal(b.e_perp, a.e_perp)


@pytest.mark.parametrize("prosthesis", [PAPER_ELBOW, Prosthesis(wrist=True)], ids=["elbow", "elbow+wrist"])
def test_a_step_leaves_the_models_own_pass_as_it_was(prosthesis):
    # 1-2 joint steps work on the hand's chain relative to {R} (ArmModel.relative_pass, its own
    # data): whatever the caller last computed with arm.update stays readable and unchanged.
    arm = ArmModel.from_subject(DEFAULT_SUBJECT, prosthesis=prosthesis)
    syn = GeneralSynergy(arm, gain=10.0)
    q = arm.neutral()
    q[arm.idx_q(["shoulder_flexion"])] = 0.4
    q[arm.idx_q(["elbow_flexion"])] = 0.9
    syn.engage(q)
    q2 = q.copy()
    q2[arm.idx_q(["trunk_flexion", "shoulder_abduction"])] = [0.2, 0.3]
    arm.update(q)
    before = {f: (arm.position(f).copy(), arm.rotation(f).copy()) for f in ("c7", "hand", "shoulder")}
    jac = arm.jacobian("hand")
    step = syn.step(q2, np.full(len(syn.user_joints), 0.3))
    for f, (p, r) in before.items():
        np.testing.assert_array_equal(arm.position(f), p)
        np.testing.assert_array_equal(arm.rotation(f), r)
    np.testing.assert_array_equal(arm.jacobian("hand"), jac)
    # and the step is that of q2, not of the model's pass at q
    np.testing.assert_allclose(step.e_perp, syn.perpendicular_error(q2), atol=1e-15)


@pytest.mark.parametrize("gain", [0.0, 15.0])
@pytest.mark.parametrize("users", [None, ["trunk_rotation", "shoulder_abduction", "shoulder_flexion"],
                                   ["shoulder_flexion", "shoulder_rotation"]],
                         ids=["trunk+shoulder", "trunk+two", "two-apart"])
def test_one_joint_step_equals_the_bounded_least_squares_of_the_full_models_jacobians(users, gain):
    """Whichever way the one-joint step forms the hand velocity (three user joints in a row: in
    scalars from the Jacobian's rows; other choices: through the selector product), it is the clip
    of the damped least squares built from the full model's relative Jacobians (GeneralSynergy.jacobians,
    ArmModel.update), with the error from perpendicular_error."""
    rng = np.random.default_rng(41)
    syn = GeneralSynergy(ARM, user_joints=users, gain=gain, damping=1e-4)
    lower, upper, vmax = syn.limits
    limited = 0
    for _ in range(80):
        q = ARM.random_q(rng)
        q[syn.p_idx[0]] = rng.choice([lower[0], upper[0], rng.uniform(lower[0], upper[0])])
        syn.engage(q)
        q[syn.u_idx] += rng.normal(0, 0.05, len(syn.u_idx))
        q = np.clip(q, ARM.lower, ARM.upper)
        qd_u = rng.normal(0, 1.5, len(syn.u_idx))
        j_u, j_p = syn.jacobians(q)
        d = syn.d
        P = np.eye(3) - np.outer(d, d)
        e = syn.perpendicular_error(q)
        a, b = P @ j_p[:, 0], -P @ (j_u @ qd_u) - gain * e
        q_p = q[syn.p_idx[0]]
        lo = max(-vmax[0], (lower[0] - q_p) * 90)
        hi = max(min(vmax[0], (upper[0] - q_p) * 90), lo)
        want = float(np.clip(a @ b / (a @ a + 1e-4), lo, hi))
        step = syn.step(q, qd_u)
        assert step.qd_p[0] == pytest.approx(want, rel=1e-10, abs=1e-10)
        np.testing.assert_allclose(step.v_perp, a * step.qd_p[0] - b - gain * e, atol=1e-10)
        np.testing.assert_allclose(step.e_perp, e if gain else 0.0, atol=1e-12)
        assert step.at_limit == (not lo < want < hi)
        limited += step.at_limit
    assert 5 <= limited <= 75

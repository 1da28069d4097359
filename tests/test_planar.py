"""Planar Jacobian and closed-form elbow velocity in {D}: against finite differences, the
constraint, Pinocchio, and at both degeneracies."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.arm.frames import direction_frame, planar_angles
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import SynergyInputError
from toolkit.synergy.planar import (
    elbow_velocity,
    elbow_velocity_scalar,
    hand_position,
    jacobian_determinant,
    planar_jacobian,
)

L_U, L_L, QD_MAX = 0.28, 0.3125, 3.0
angle = st.floats(-math.pi, math.pi, allow_nan=False)
rate = st.floats(-5.0, 5.0, allow_nan=False)


def test_planar_jacobian_matches_finite_differences_of_hand_position():
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(50):
        q_s, q_e = rng.uniform(-math.pi, math.pi, 2)
        J = planar_jacobian(q_s, q_e, L_U, L_L)
        fd = np.column_stack([
            (hand_position(q_s + h, q_e, L_U, L_L) - hand_position(q_s - h, q_e, L_U, L_L)) / (2 * h),
            (hand_position(q_s, q_e + h, L_U, L_L) - hand_position(q_s, q_e - h, L_U, L_L)) / (2 * h),
        ])
        np.testing.assert_allclose(J, fd, atol=1e-8)
        assert np.linalg.det(J) == pytest.approx(float(jacobian_determinant(q_e, L_U, L_L)), abs=1e-12)


@settings(max_examples=500, deadline=None)
@given(angle, angle, rate)
def test_hand_velocity_perpendicular_to_line_is_zero_where_not_limited(q_s, q_e, qd_s):
    qd_e, limited = elbow_velocity_scalar(q_s, q_e, qd_s, L_U, L_L, QD_MAX)
    assert math.isfinite(qd_e) and abs(qd_e) <= QD_MAX
    if limited:
        return
    J = planar_jacobian(q_s, q_e, L_U, L_L)
    ydot = J[1, 0] * qd_s + J[1, 1] * qd_e
    scale = abs(J[1, 0] * qd_s) + abs(J[1, 1] * qd_e) + 1e-300
    assert abs(ydot) <= 1e-9 * scale


@settings(max_examples=300, deadline=None)
@given(angle, angle, rate)
def test_vectorised_equals_scalar(q_s, q_e, qd_s):
    v, lim = elbow_velocity(np.array([q_s]), np.array([q_e]), np.array([qd_s]), L_U, L_L, QD_MAX)
    s = elbow_velocity_scalar(q_s, q_e, qd_s, L_U, L_L, QD_MAX)
    assert v[0] == pytest.approx(s.qd_e, rel=1e-12, abs=1e-15) and bool(lim[0]) == s.limited


def test_forearm_perpendicular_to_line_is_the_formula_singularity_and_is_limited():
    q_s = -0.6
    q_e = math.pi / 2 - q_s  # q_s + q_e = pi/2: l_l cos(q_s + q_e) = 0
    r = elbow_velocity_scalar(q_s, q_e, 1.0, L_U, L_L, QD_MAX)
    assert r.limited and abs(r.qd_e) == QD_MAX
    # Approaching from either side the exact command diverges with opposite signs; the limited
    # command follows the side's sign.
    for side in (-1.0, 1.0):
        r = elbow_velocity_scalar(q_s, q_e + side * 1e-7, 1.0, L_U, L_L, QD_MAX)
        exact = -(L_U * math.cos(q_s) + L_L * math.cos(q_s + q_e + side * 1e-7)) / (
            L_L * math.cos(q_s + q_e + side * 1e-7))
        assert r.limited and r.qd_e == math.copysign(QD_MAX, exact)
    # Vectorised: finite, bounded, flagged.
    qd_e, lim = elbow_velocity(np.full(3, q_s), np.full(3, q_e), np.array([1.0, -1.0, 0.0]), L_U, L_L, QD_MAX)
    assert np.all(np.isfinite(qd_e)) and lim.tolist() == [True, True, False] and qd_e[2] == 0.0


def test_paper_condition_q_s_plus_q_e_equal_n_pi_is_regular():
    # q_s + q_e = 0 with a flexed elbow: forearm parallel to the line; C_se = 1, det J != 0.
    q_e = 1.0
    q_s = -q_e
    r = elbow_velocity_scalar(q_s, q_e, 0.5, L_U, L_L, QD_MAX)
    assert not r.limited
    assert r.qd_e == pytest.approx(-(L_U * math.cos(q_s) + L_L) / L_L * 0.5)
    assert abs(float(jacobian_determinant(q_e, L_U, L_L))) > 0.05


def test_straight_arm_det_zero_keeps_the_closed_form_finite():
    assert float(jacobian_determinant(0.0, L_U, L_L)) == 0.0
    r = elbow_velocity_scalar(0.2, 0.0, 0.5, L_U, L_L, 100.0)
    assert not r.limited and r.qd_e == pytest.approx(-(L_U + L_L) / L_L * 0.5)


def test_limited_exactly_when_exact_command_exceeds_limit():
    rng = np.random.default_rng(11)
    q_s, q_e, qd_s = rng.uniform(-math.pi, math.pi, (3, 20000))
    qd_e, lim = elbow_velocity(q_s, q_e, qd_s, L_U, L_L, QD_MAX)
    exact = -(L_U * np.cos(q_s) + L_L * np.cos(q_s + q_e)) / (L_L * np.cos(q_s + q_e)) * qd_s
    np.testing.assert_array_equal(lim, np.abs(exact) > QD_MAX)
    np.testing.assert_allclose(qd_e[~lim], exact[~lim], rtol=1e-12)
    np.testing.assert_array_equal(np.abs(qd_e[lim]), QD_MAX)
    np.testing.assert_array_equal(np.sign(qd_e[lim]), np.sign(exact[lim]))


def test_vectorised_broadcasts_and_keeps_shapes():
    qd_e, lim = elbow_velocity(-0.5, 1.0, 0.3, L_U, L_L, QD_MAX)
    assert qd_e.shape == () and float(qd_e) == elbow_velocity_scalar(-0.5, 1.0, 0.3, L_U, L_L, QD_MAX).qd_e
    qd_e, lim = elbow_velocity(np.zeros((2, 3)), np.linspace(0.1, 1.0, 3), 1.0, L_U, L_L, QD_MAX)
    assert qd_e.shape == lim.shape == (2, 3)
    with pytest.raises(SynergyInputError, match="broadcast"):
        elbow_velocity(np.zeros(2), np.zeros(3), 0.0, L_U, L_L, QD_MAX)


def test_vectorised_rejects_nan_input():
    with pytest.raises(SynergyInputError, match="q_e"):
        elbow_velocity(np.zeros(2), np.array([0.1, np.nan]), np.zeros(2), L_U, L_L, QD_MAX)


@pytest.mark.parametrize("subject", [DEFAULT_SUBJECT, Subject(1.65, 0.28, 0.23, 0.165, name="S1")])
def test_planar_jacobian_equals_pinocchio_hand_jacobian_in_d(subject):
    model = ArmModel.from_subject(subject, PAPER_ELBOW)
    sf, ef = (int(model.idx_q([name])[0]) for name in ("shoulder_flexion", "elbow_flexion"))
    rng = np.random.default_rng(2020)
    for _ in range(200):
        q = model.random_q(rng)
        p_E = model.position_in_reference(q, "elbow")
        p_H = model.position_in_reference(q, "hand")
        assert np.linalg.norm(p_E) == pytest.approx(subject.l_u, abs=1e-12)
        assert np.linalg.norm(p_H - p_E) == pytest.approx(subject.l_l, abs=1e-12)
        R_D_R = direction_frame(p_H, p_E)
        q_s, q_e = planar_angles(R_D_R, p_E, p_H - p_E)
        J6 = model.frame_jacobian(q, "hand", reference="shoulder")
        # Both joints' axes are normal to the S-E-H plane, along +z_D (flexion = positive in {D}).
        for col in (sf, ef):
            np.testing.assert_allclose(R_D_R @ J6[3:, col], [0.0, 0.0, 1.0], atol=1e-10)
        J_D = R_D_R @ J6[:3][:, [sf, ef]]
        np.testing.assert_allclose(J_D[:2], planar_jacobian(q_s, q_e, subject.l_u, subject.l_l), atol=1e-10)
        np.testing.assert_allclose(J_D[2], 0.0, atol=1e-10)
        # The elbow joint angle is the planar q_e.
        assert q_e == pytest.approx(q[ef], abs=1e-10)

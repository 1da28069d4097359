"""{D} frame from the axes, the paper's Y-X-Z Euler formulas against it, planar angles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from toolkit.arm.frames import (
    STRAIGHT_ARM_TOL,
    direction_frame,
    paper_euler_angles,
    paper_rotation,
    planar_angles,
    yxz_angles,
)
from toolkit.errors import FrameError

finite = st.floats(-1.0, 1.0, allow_nan=False)
vec = st.tuples(finite, finite, finite).map(np.array)


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _sagittal(gamma):
    """R_D_R of a forward reach in the x-y plane of {R} at elevation gamma (|gamma| < 90 deg), with
    the elbow below the line so that z_D = z_R."""
    x = np.array([math.cos(gamma), math.sin(gamma), 0.0])
    elbow = 0.3 * np.array([math.cos(gamma - 1.0), math.sin(gamma - 1.0), 0.0])
    return direction_frame(x, elbow)


@settings(max_examples=200, deadline=None)
@given(vec, vec)
def test_direction_frame_is_a_rotation_with_x_on_reach_and_z_normal_to_plane(p, r):
    assume(np.linalg.norm(p) > 1e-3 and np.linalg.norm(np.cross(r, p)) > 1e-3 * np.linalg.norm(p))
    R = direction_frame(p, r)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R[0], p / np.linalg.norm(p), atol=1e-12)
    # z_D is normal to the S-E-H plane (both r_SE and p lie in D's x-y plane) and along r_SE x p.
    assert abs(R[2] @ r) < 1e-12 and abs(R[2] @ p) < 1e-12
    assert R[2] @ np.cross(r, p) > 0
    # In {D} the elbow lies below the line: the upper-arm angle is negative.
    assert (R @ r)[1] < 0


def test_straight_arm_and_zero_vectors_raise_frame_error_naming_the_cause():
    with pytest.raises(FrameError, match="p_SH"):
        direction_frame([0, 0, 0], [0, -1, 0])
    with pytest.raises(FrameError, match="r_SE"):
        direction_frame([1, 0, 0], [0, 0, 0])
    with pytest.raises(FrameError, match="straight arm"):
        direction_frame([0, -2, 0], [0, -1, 0])
    # Just inside / outside the documented tolerance.
    eps = STRAIGHT_ARM_TOL
    with pytest.raises(FrameError, match="straight arm"):
        direction_frame([0.5 * eps, -1, 0], [0, -0.3, 0])
    direction_frame([5 * eps, -1, 0], [0, -0.3, 0])
    with pytest.raises(FrameError, match="3-vector"):
        direction_frame([1, 0], [0, -1, 0])
    with pytest.raises(FrameError, match="non-finite"):
        direction_frame([np.nan, 0, 0], [0, -1, 0])


@settings(max_examples=300, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-1.55, 1.55), st.floats(-math.pi, math.pi))
def test_exact_yxz_angles_invert_the_paper_product_away_from_gimbal_lock(a, b, g):
    R_D_R = paper_rotation(a, b, g).T  # the product is the orientation of {D} in {R}
    a2, b2, g2 = yxz_angles(R_D_R)
    np.testing.assert_allclose(paper_rotation(a2, b2, g2).T, R_D_R, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.5, 1.5))
def test_paper_gamma_is_right_where_valid_sagittal_forward_reach(gamma):
    # The paper's formulas hold per angle only where valid: reach in the sagittal plane
    # (alpha = beta = 0 in the exact sense) pointing forward. There gamma = the exact gamma
    # = the platform's planar offset atan2(y, x).
    R = _sagittal(gamma)
    _, _, g_paper = paper_euler_angles(R)
    a, b, g = yxz_angles(R)
    assert a == pytest.approx(0.0, abs=1e-12) and b == pytest.approx(0.0, abs=1e-12)
    assert g_paper == pytest.approx(g, abs=1e-12)
    assert g_paper == pytest.approx(math.atan2(R[0, 1], R[0, 0]), abs=1e-12)
    np.testing.assert_allclose(R, _rz(g_paper).T, atol=1e-12)


def test_paper_composition_fails_for_sagittal_reach_kept_failing_example():
    # A forward reach 20 deg below horizontal, in the sagittal plane: the platform's case.
    R = _sagittal(math.radians(-20))
    alpha, beta, gamma = paper_euler_angles(R)
    # alpha = atan(x_D.x / x_D.z) divides by x_D.z = 0: +-90 deg instead of 0.
    assert abs(alpha) == pytest.approx(math.pi / 2)
    P = paper_rotation(alpha, beta, gamma)
    assert np.max(np.abs(P - R)) > 0.5 and np.max(np.abs(P.T - R)) > 0.5
    # Passive elementary rotations or the reverse order do not rescue it.
    passive = paper_rotation(-alpha, -beta, -gamma)
    reverse = _rz(gamma) @ _rx(beta) @ _ry(alpha)
    for M in (passive, passive.T, reverse, reverse.T):
        assert np.max(np.abs(M - R)) > 0.5


def test_paper_alpha_is_the_complement_and_beta_has_the_opposite_sign():
    a = 0.3  # pure rotation about y_R: alpha formula measures from z_R
    alpha, _, _ = paper_euler_angles(_ry(a).T)
    assert alpha == pytest.approx(a - math.pi / 2)
    b = 0.4  # pure rotation about x_R: beta formula has the passive sign
    _, beta, _ = paper_euler_angles(_rx(b).T)
    assert beta == pytest.approx(-b)


def test_paper_gamma_loses_the_quadrant_for_backward_reach():
    g = math.radians(150)
    _, _, gamma = paper_euler_angles(_rz(g).T)
    assert gamma == pytest.approx(g - math.pi)
    assert yxz_angles(_rz(g).T)[2] == pytest.approx(g)


def test_paper_composition_agrees_only_at_isolated_rotations():
    for s in (1.0, -1.0):
        R = _ry(s * math.pi / 4)
        np.testing.assert_allclose(paper_rotation(*paper_euler_angles(R)), R, atol=1e-12)
        R_near = _ry(s * math.pi / 4 + 0.01)
        assert np.max(np.abs(paper_rotation(*paper_euler_angles(R_near)) - R_near)) > 0.01
    rng = np.random.default_rng(3)
    for _ in range(200):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        R = q * np.sign(np.linalg.det(q))
        P = paper_rotation(*paper_euler_angles(R))
        assert min(np.max(np.abs(P - R)), np.max(np.abs(P.T - R))) > 1e-6


@settings(max_examples=200, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.05, 3.0), st.floats(-3.0, 3.0), st.floats(-1.5, 1.5),
       st.floats(0.2, 0.4), st.floats(0.2, 0.45))
def test_planar_angles_recover_the_arm_in_d(yaw, q_e, roll, pitch, l_u, l_l):
    # Arm built in {D} from planar angles, then rotated into {R} by a random rotation.
    R_D_R = (_ry(yaw) @ _rx(pitch) @ _rz(roll)).T
    # Choose q_s so that the hand lies on x_D: q_s = -atan2(l_l sin q_e, l_u + l_l cos q_e).
    q_s = -math.atan2(l_l * math.sin(q_e), l_u + l_l * math.cos(q_e))
    r_SE_D = l_u * np.array([math.cos(q_s), math.sin(q_s), 0.0])
    r_EH_D = l_l * np.array([math.cos(q_s + q_e), math.sin(q_s + q_e), 0.0])
    r_SE, r_EH = R_D_R.T @ r_SE_D, R_D_R.T @ r_EH_D
    if q_e > 3.0 or np.linalg.norm(r_SE + r_EH) < 1e-3:
        return
    R = direction_frame(r_SE + r_EH, r_SE)
    np.testing.assert_allclose(R, R_D_R, atol=1e-9)
    qs2, qe2 = planar_angles(R, r_SE, r_EH)
    assert qs2 == pytest.approx(q_s, abs=1e-9) and qe2 == pytest.approx(q_e, abs=1e-9)

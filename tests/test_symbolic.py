"""CasADi formulation: symbolic kinematics against Pinocchio, QP and closed-form steps against the
exact NumPy solver of toolkit.synergy.general."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.arm.human_description import human_description_arm
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import ModelError
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.symbolic import ACTIVE_CODES, SymbolicArm, SymbolicSynergy


def _models():
    left = Subject.from_height(1.62, sex="female", side="left", name="left")
    return {
        "toolkit-wrist": ArmModel.from_subject(DEFAULT_SUBJECT, Prosthesis(wrist=True)),
        "toolkit-left": ArmModel.from_subject(left),
        "human": human_description_arm(prosthesis=("elbow_Z", "elbow_Y")),
    }


@pytest.mark.parametrize("name", ["toolkit-wrist", "toolkit-left", "human"])
def test_symbolic_kinematics_match_pinocchio_to_1e_10(name):
    arm = _models()[name]
    sym = SymbolicArm(arm)
    rng = np.random.default_rng(1)
    for _ in range(25):
        q = arm.random_q(rng)
        p, R = (np.array(x) for x in sym.fk(q))
        np.testing.assert_allclose(p.ravel(), arm.position_in_reference(q, "hand"), atol=1e-10)
        o_r, o_h = arm.frame_placement(q, "shoulder"), arm.frame_placement(q, "hand")
        np.testing.assert_allclose(R, o_r.rotation.T @ o_h.rotation, atol=1e-10)
        np.testing.assert_allclose(np.array(sym.jac(q)), arm.frame_jacobian(q, "hand", reference="shoulder")[:3],
                                   atol=1e-10)


def _cases(arm, syn, rng, n=40):
    """(q, qd_u) pairs near a switch-on posture, with velocities large enough to hit limits."""
    i_p = arm.idx_q(syn.prosthetic_joints)
    for _ in range(n):
        q0 = arm.random_q(rng)
        q0[i_p] = rng.uniform(arm.lower[i_p] + 0.05, arm.upper[i_p] - 0.05)
        if rng.uniform() < 0.3:  # a prosthetic joint at or near a limit
            gap = rng.choice([0.0, 0.01])
            q0[i_p[0]] = arm.lower[i_p[0]] + gap if rng.uniform() < 0.5 else arm.upper[i_p[0]] - gap
        syn.engage(q0)
        q = q0.copy()
        q[: i_p[0]] = np.clip(q0[: i_p[0]] + rng.normal(0, 0.02, i_p[0]), arm.lower[: i_p[0]], arm.upper[: i_p[0]])
        yield q, rng.normal(0, 1.5, len(syn.user_joints))


@pytest.mark.parametrize("solver,tol", [("qrqp", 1e-9), ("qpoases", 1e-9), ("osqp", 1e-7)])
def test_qp_step_matches_the_exact_solver(solver, tol, capfd):
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, gain=20.0)
    f = SymbolicSynergy(arm, gain=20.0).qp_function(solver)
    rng = np.random.default_rng(4)
    limited = 0
    syn.engage(arm.neutral())
    f(arm.neutral(), np.zeros(len(syn.user_joints)), syn.d, syn.p0)
    capfd.readouterr()  # qpOASES prints its banner when it is built and on the first solve
    for q, qd_u in _cases(arm, syn, rng):
        ref = syn.step(q, qd_u)
        qd_p, v_perp = (np.array(x).ravel() for x in f(q, qd_u, syn.d, syn.p0))
        np.testing.assert_allclose(qd_p, ref.qd_p, atol=tol)
        np.testing.assert_allclose(v_perp, ref.v_perp, atol=tol)
        limited += ref.at_limit
    assert limited >= 5
    assert capfd.readouterr().out == ""  # nothing printed per step, which would flood a control loop


def test_qp_step_with_elbow_and_wrist_on_human_model_matches_the_exact_solver():
    arm = _models()["human"]
    syn = GeneralSynergy(arm, origin_frame="left_shoulder_Z")
    f = SymbolicSynergy(arm).qp_function("qrqp")
    rng = np.random.default_rng(8)
    for q, qd_u in _cases(arm, syn, rng, n=25):
        ref = syn.step(q, qd_u)
        qd_p = np.array(f(q, qd_u, syn.d, syn.p0)[0]).ravel()
        np.testing.assert_allclose(qd_p, ref.qd_p, atol=1e-8)


def test_closed_form_step_matches_the_exact_solver_and_names_the_active_bound(exact_step_check):
    arm = ArmModel.from_subject()
    syn = GeneralSynergy(arm, gain=30.0)
    f = SymbolicSynergy(arm, gain=30.0).step_function()
    kinds = exact_step_check(f, syn, _cases(arm, syn, np.random.default_rng(6), n=200), 1e-12, ACTIVE_CODES)
    assert {None, "lower", "upper", "velocity_min", "velocity_max"} <= kinds


def test_closed_form_step_refuses_two_prosthetic_joints():
    with pytest.raises(ModelError, match="exactly one prosthetic joint"):
        SymbolicSynergy(_models()["toolkit-wrist"]).step_function()


def test_unknown_solver_is_rejected():
    with pytest.raises(ModelError, match="solver"):
        SymbolicSynergy(ArmModel.from_subject()).qp_function("ipopt")

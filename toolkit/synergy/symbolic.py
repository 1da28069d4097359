"""The general synergy in CasADi: symbolic kinematics from the Pinocchio model, a QP with limits,
and the closed-form step used for C code generation.

Kinematics: an SX chain built from the model's joint placements and revolute axes, from {R}
(the ``shoulder`` frame) to the hand frame, so the hand position is relative to {R} in {R}
axes exactly as :meth:`toolkit.arm.model.ArmModel.frame_jacobian` with ``reference="shoulder"``
(joints supporting {R}, the trunk, do not appear: their columns are zero).

The step problem is the one of :mod:`toolkit.synergy.general`:

    min_qd_p |P (J_u qd_u + J_p qd_p) + gain * e_perp|^2 + damping |qd_p|^2,
    max(-v_max, (q_min - q_p)/dt) <= qd_p <= min(v_max, (q_max - q_p)/dt),

``P = I - d d^T``, ``e_perp = P (p_hand - p0)``. :meth:`SymbolicSynergy.qp_function` solves it
with a QP solver shipped in the casadi wheel (``qrqp`` by default) inside one CasADi
``Function``. :meth:`SymbolicSynergy.step_function` is the same problem for one prosthetic
joint in closed form, the clip of the unconstrained minimiser, exact in 1-D and needing no
solver library in C.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from toolkit.arm.kinematic_tree import joint_axis
from toolkit.arm.model import ArmModel
from toolkit.errors import ModelError
from toolkit.synergy.bounded_qp import DAMPING_FLOOR
from toolkit.synergy.general import GeneralSynergy

QP_SOLVERS = ("qrqp", "qpoases", "osqp")
# Codes of the ``active`` output of the closed-form step (also in the generated header).
ACTIVE_CODES = {0: None, 1: "lower", 2: "upper", 3: "velocity_min", 4: "velocity_max"}

def rotation_about(axis, angle) -> ca.SX:
    """Rodrigues rotation (3, 3) about the unit ``axis`` (constant, 3 numbers) by the symbolic
    ``angle`` (rad)."""
    x, y, z = (float(a) for a in axis)
    K = ca.SX(np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]))
    return ca.SX.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


class SymbolicArm:
    """SX forward kinematics of ``hand_frame`` relative to {R} for ``arm_model``.

    ``position(q)`` and ``rotation(q)`` take an SX/MX/numeric q of shape (nq,); ``fk`` is the
    CasADi Function ``q -> (p, R)`` (p in m, {R} axes; R the hand orientation in {R}) and
    ``jac`` the Function ``q -> dp/dq`` (3, nq).
    """

    def __init__(self, arm_model: ArmModel, hand_frame: str = "hand") -> None:
        model = arm_model.model
        hid, rid = arm_model.frame_id(hand_frame), arm_model.frame_id("shoulder")
        h_joint, r_joint = model.frames[hid].parentJoint, model.frames[rid].parentJoint
        support = list(model.supports[h_joint])
        if r_joint not in support:
            raise ModelError(f"frame {arm_model.frame_names['shoulder']!r} ({{R}}) is not on the chain of "
                             f"{hand_frame!r}")
        chain = support[support.index(r_joint) + 1:]
        q = ca.SX.sym("q", arm_model.nq)
        f_r = model.frames[rid].placement.inverse()
        R, p = ca.SX(f_r.rotation), ca.SX(f_r.translation)
        for j in chain:
            joint = model.joints[j]
            axis = joint_axis(joint, model.names[j])  # ModelError for non-revolute joints
            M = model.jointPlacements[j]
            p = p + R @ ca.SX(M.translation)
            R = R @ ca.SX(M.rotation) @ rotation_about(axis, q[joint.idx_q])
        f_h = model.frames[hid].placement
        p = p + R @ ca.SX(f_h.translation)
        R = R @ ca.SX(f_h.rotation)
        self.arm_model = arm_model
        self.chain_joints = [model.names[j] for j in chain]
        self._q = q
        self._p, self._R = p, R
        self.fk = ca.Function("hand_in_reference", [q], [p, R], ["q"], ["p", "R"])
        self.jac = ca.Function("hand_jacobian", [q], [ca.jacobian(p, q)], ["q"], ["J"])

    def position(self, q):
        return self.fk(q)[0]

    def rotation(self, q):
        return self.fk(q)[1]


class SymbolicSynergy:
    """CasADi version of :class:`~toolkit.synergy.general.GeneralSynergy` (no secondary objective).

    Same parameters and defaults; the line is passed in at each call as ``d`` (unit reach
    direction in {R}) and ``p0`` (hand position at switch-on in {R}), so one Function serves
    the open-loop, closed-loop and known-target variants (for a target, pass
    ``d = unit(target - hand)`` and ``p0`` = current hand, or ``gain = 0``).
    """

    def __init__(self, arm_model: ArmModel, user_joints: Sequence[str] | None = None,
                 prosthetic_joints: Sequence[str] | None = None, hand_frame: str = "hand",
                 damping: float = 1e-6, dt: float = 1.0 / 90.0, gain: float = 0.0) -> None:
        # GeneralSynergy validates names and numbers with the toolkit's errors.
        ref = GeneralSynergy(arm_model, user_joints, prosthetic_joints, hand_frame, damping=damping, dt=dt,
                             gain=gain)
        self.arm_model = arm_model
        self.user_joints, self.prosthetic_joints = ref.user_joints, ref.prosthetic_joints
        self.damping, self.dt, self.gain = ref.damping, ref.dt, ref.gain
        self.kinematics = SymbolicArm(arm_model, hand_frame)
        self.u_idx, self.p_idx = ref.u_idx, ref.p_idx
        self._lower, self._upper, self._vmax = ref.limits

    def _problem(self):
        """SX symbols and expressions of one step: A = P J_p, b, bounds, pv = P J_u qd_u, e."""
        nq, nu, n_p = self.arm_model.nq, len(self.u_idx), len(self.p_idx)
        q, qd_u = ca.SX.sym("q", nq), ca.SX.sym("qd_u", nu)
        d, p0 = ca.SX.sym("d", 3), ca.SX.sym("p0", 3)
        p = self.kinematics.position(q)
        J = ca.jacobian(p, q)
        J_u = J[:, [int(i) for i in self.u_idx]]
        J_p = J[:, [int(i) for i in self.p_idx]]
        dn = d / ca.norm_2(d)
        P = ca.SX.eye(3) - dn @ dn.T
        e = P @ (p - p0)
        A = P @ J_p
        pv = P @ (J_u @ qd_u)
        b = -pv - self.gain * e
        q_p = q[[int(i) for i in self.p_idx]]
        lo_pos = (ca.DM(self._lower) - q_p) / self.dt
        hi_pos = (ca.DM(self._upper) - q_p) / self.dt
        lo = ca.fmax(-ca.DM(self._vmax), lo_pos)
        hi = ca.fmin(ca.DM(self._vmax), hi_pos)
        lam = max(self.damping, DAMPING_FLOOR)
        return dict(q=q, qd_u=qd_u, d=d, p0=p0, A=A, b=b, pv=pv, e=e, lo=lo, hi=hi, lo_pos=lo_pos,
                    hi_pos=hi_pos, lam=lam, n_p=n_p)

    def qp_function(self, solver: str = "qrqp") -> ca.Function:
        """Function ``(q, qd_u, d, p0) -> (qd_p, v_perp)`` solving the bounded QP with ``solver``
        (one of :data:`QP_SOLVERS`, all shipped in the casadi wheel). Build once, call per step."""
        if solver not in QP_SOLVERS:
            raise ModelError(f"solver: {solver!r} is not one of {', '.join(QP_SOLVERS)}")
        s = self._problem()
        n_p = s["n_p"]
        A, b = s["A"], s["b"]
        H = 2 * (A.T @ A + s["lam"] * ca.SX.eye(n_p))
        g = -2 * (A.T @ b)
        inputs = [s["q"], s["qd_u"], s["d"], s["p0"]]
        data = ca.Function("qp_data", inputs, [H, g, s["lo"], s["hi"], A, s["pv"]])
        # No polishing for OSQP 1.0: its "Polishing not needed" line is printed on every solve with
        # no active bound, whatever "verbose" says (osqp/osqp#785). Without it the solution is
        # within 1e-9 rad/s of the exact one at these tolerances (measured on 400 limit-heavy cases).
        solver_opts: dict[str, dict[str, Any]] = {
            "qpoases": {"printLevel": "none", "error_on_fail": True},
            "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": True},
            "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10, "polish": False,
                              "max_iter": 10000}, "error_on_fail": True}}
        opts = solver_opts[solver]
        # qpOASES through casadi 3.8 ignores lbx/ubx for a single variable without constraint
        # rows (measured: h=2, g=-10, ubx=3 returns 5), so for it the bounds are also passed as
        # rows A = I.
        n_a = n_p if solver == "qpoases" else 0
        qp = ca.conic("synergy_qp", solver, {"h": ca.Sparsity.dense(n_p, n_p), "a": ca.Sparsity.dense(n_a, n_p)},
                      opts)
        mx = [ca.MX.sym(n, x.sparsity()) for n, x in zip(("q", "qd_u", "d", "p0"), inputs, strict=True)]
        H_, g_, lo_, hi_, A_, pv_ = data(*mx)
        rows = ca.MX(ca.DM.eye(n_p)) if n_a else ca.MX(0, n_p)
        x = qp(h=H_, g=g_, lbx=lo_, ubx=hi_, a=rows, lba=lo_ if n_a else ca.MX(0, 1),
               uba=hi_ if n_a else ca.MX(0, 1))["x"]
        return ca.Function("synergy_qp_step", mx, [x, A_ @ x + pv_], ["q", "qd_u", "d", "p0"], ["qd_p", "v_perp"])

    def step_function(self, name: str = "synergy_step") -> ca.Function:
        """SX Function ``(q, qd_u, d, p0) -> (qd_p, v_perp, e_perp, active)`` for ONE prosthetic
        joint: ``qd_p = clip(a.b / (a.a + damping), lo, hi)`` with ``a = P J_p``; for a 1-D convex
        quadratic the clip of the unconstrained minimiser is the exact bounded minimiser.
        ``active``: 0 none, 1/2 lower/upper position limit within the step, 3/4 velocity min/max."""
        s = self._problem()
        if s["n_p"] != 1:
            raise ModelError(f"prosthetic_joints: the closed-form (C) step needs exactly one prosthetic joint, got "
                             f"{s['n_p']} ({', '.join(self.prosthetic_joints)}); use qp_function for more")
        a, b = s["A"], s["b"]
        x_free = ca.dot(a, b) / (ca.dot(a, a) + s["lam"])
        lo, hi = s["lo"], s["hi"]
        x = ca.fmin(ca.fmax(x_free, lo), hi)
        active = ca.if_else(x_free > hi, ca.if_else(hi >= s["hi_pos"], 2, 4),
                            ca.if_else(x_free < lo, ca.if_else(lo <= s["lo_pos"], 1, 3), 0))
        return ca.Function(name, [s["q"], s["qd_u"], s["d"], s["p0"]], [x, a @ x + s["pv"], s["e"], active],
                           ["q", "qd_u", "d", "p0"], ["qd_p", "v_perp", "e_perp", "active"])

"""Optimal reach: the trunk and shoulder motion that reaches a target under an interface with the
least trunk displacement and jerk (the best case the interface allows), by CasADi ``Opti`` + ipopt.

Kinematics: :class:`SymbolicChain` rebuilds the ArmModel's kinematic tree as CasADi SX
expressions from the Pinocchio model itself (``jointPlacements``, joint axes, frame placements;
revolute joints only), so the optimiser and :class:`toolkit.arm.model.ArmModel` share one geometry;
a test checks them against each other.

Problem (interface ``"TS"``, the task-space synergy), on ``n`` intervals of ``duration / n`` s:

- variables: every joint's trajectory ``q_k``, ``k = 0..n``, and the hand's distance ``r_k``
  along the aim line;
- girdle: held where it starts (zero at Start; the coupling to arm elevation of
  :mod:`toolkit.arm.girdle` is not part of the optimisation, and a free girdle would be a
  second shoulder);
- start: trunk upright as in Start, elbow at the Start angle (the interface is switched on with
  the elbow where the aim phase left it), shoulder free: the aim posture is optimised too (the
  aim phase itself moves only the shoulder, with the interface off, and no trunk);
- interface: the hand position relative to {R} stays on the line through the shoulder along
  the shoulder->hand direction at switch-on, ``p_RH(q_k) = r_k p_RH(q_0) / |p_RH(q_0)|``: what the
  task-space synergy enforces. The elbow is whatever keeps that true. After switch-on only
  ``shoulder_flexion`` (the rotation in the arm's plane) and the trunk move: the planar synergy
  measures the upper arm in a plane frozen at switch-on, so rotating that plane (the other
  shoulder joints) would take the hand off the line;
- end: the hand at the target (world), at rest (``q_n = q_{n-1}``), also at rest at the start;
- limits: joint positions and speeds;
- cost: ``sum over C7 and acromion of |p_n - p_0|^2 + mean_k |p_k - p_0|^2`` (trunk
  displacement, m^2) plus
  ``JERK_WEIGHT`` times the mean squared joint jerk (third differences, rad^2/s^6).

The solution is checked by re-simulation: the shoulder and trunk trajectories, resampled at
90 Hz, are fed to the toolkit's ``TaskSpaceSynergy`` object (the same one the simulated users
drive, see :func:`resimulate`), whose elbow output is integrated through the ArmModel.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from planners.interface_driver import InterfaceDriver
from planners.reach import DT, Motion, geometry, start_posture
from toolkit.arm.kinematic_tree import joint_axis
from toolkit.arm.model import ArmModel
from toolkit.errors import PlannerError
from toolkit.synergy.symbolic import rotation_about

INTERFACES = ("TS",)
"""Interfaces the optimal reach supports."""
JERK_WEIGHT = 1e-7
"""Weight of the mean squared joint jerk relative to trunk displacement (m^2 per rad^2/s^6)."""


class SymbolicChain:
    """CasADi forward kinematics of an ArmModel: world position (3,) and rotation (3, 3) of
    named frames as functions of ``q`` (nq,), standing frame, m."""

    def __init__(self, model: ArmModel, frames=("shoulder", "elbow", "hand", "c7", "acromion")) -> None:
        pm = model.model
        q = ca.SX.sym("q", pm.nq)
        rot: list = [ca.DM.eye(3)]
        pos: list = [ca.DM.zeros(3)]
        for i in range(1, pm.njoints):
            j = pm.joints[i]
            m_i = pm.jointPlacements[i]
            parent = pm.parents[i]
            r_p, p_p = rot[parent], pos[parent]
            r = r_p @ ca.DM(m_i.rotation) @ rotation_about(joint_axis(j, pm.names[i]), q[j.idx_q])
            rot.append(r)
            pos.append(p_p + r_p @ ca.DM(m_i.translation))
        self.frames = [f for f in frames if pm.existFrame(f)]
        outs = []
        for f in self.frames:
            fr = pm.frames[model.frame_id(f)]
            r_j, p_j = rot[fr.parentJoint], pos[fr.parentJoint]
            outs += [p_j + r_j @ ca.DM(fr.placement.translation), r_j @ ca.DM(fr.placement.rotation)]
        self.q = q
        self.function = ca.Function("fk", [q], outs)
        self.nq = pm.nq

    def __call__(self, q) -> dict[str, tuple]:
        """``{frame: (position, rotation)}`` for a numeric or symbolic ``q``."""
        out = self.function(q)
        return {f: (out[2 * i], out[2 * i + 1]) for i, f in enumerate(self.frames)}


@dataclass
class OptimalReach:
    """Solution: ``t`` (n+1,) s, ``q`` (n+1, nq) rad, the hand distance along the line ``r``
    (n+1,) m, ``c7_displacement`` (m, final minus initial), ``cost`` and ipopt's ``status``."""

    t: np.ndarray
    q: np.ndarray
    r: np.ndarray
    target: np.ndarray
    c7_displacement: float
    cost: float
    status: str


def optimal_reach(
    model: ArmModel,
    target,
    interface: str = "TS",
    n: int = 30,
    duration: float = 2.0,
    init: Motion | None = None,
    q_start=None,
    max_iter: int = 3000,
) -> OptimalReach:
    """Least trunk displacement and jerk reach of the standing-frame ``target`` (3,) m under
    ``interface`` (module docstring). ``init`` (e.g. the heuristic TS user's motion, enabled
    phase) seeds ipopt; without it the seed holds the start posture. ``PlannerError`` if the
    interface is unsupported or ipopt finds no solution."""
    if interface not in INTERFACES:
        raise PlannerError(f"interface: {interface!r} is not one of {', '.join(INTERFACES)} (optimal reach)")
    if not isinstance(n, int) or n < 6:
        raise PlannerError(f"n: expected an integer >= 6 intervals, got {n!r}")
    if not (isinstance(duration, (int, float)) and 0.2 <= duration <= 20.0):
        raise PlannerError(f"duration: expected 0.2..20 s, got {duration!r}")
    target = np.asarray(target, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise PlannerError(f"target: expected 3 finite coordinates (m), got {target!r}")
    g = geometry(model)
    q0 = start_posture(model) if q_start is None else model.check_q(q_start)
    chain = SymbolicChain(model)
    h = duration / n
    opti = ca.Opti()
    Q = opti.variable(model.nq, n + 1)
    R = opti.variable(1, n + 1)

    def rel_hand(qk):
        fk = chain(qk)
        (p_s, r_s), (p_h, _) = fk["shoulder"], fk["hand"]
        return r_s.T @ (p_h - p_s)

    fixed = np.concatenate([g.trunk, [g.elbow]])
    opti.subject_to(Q[fixed.tolist(), 0] == q0[fixed])
    held = g.girdle.tolist()  # the shoulder girdle stays at the start (module docstring)
    plane = g.shoulder[:-1].tolist()  # shoulder joints that would rotate the arm's plane
    h0 = rel_hand(Q[:, 0])
    u = h0 / ca.norm_2(h0)
    fk_0 = chain(Q[:, 0])
    marks = [f for f in ("c7", "acromion") if f in chain.frames]
    base = {f: fk_0[f][0] for f in marks}
    cost_path = 0
    for k in range(n + 1):
        qk = Q[:, k]
        opti.subject_to(opti.bounded(model.lower, qk, model.upper))
        if k >= 1:
            opti.subject_to(rel_hand(qk) == R[k] * u)
            opti.subject_to(opti.bounded(-model.velocity_limit * h, Q[:, k] - Q[:, k - 1], model.velocity_limit * h))
            opti.subject_to(Q[plane, k] == Q[plane, 0])
        if held:
            opti.subject_to(Q[held, k] == q0[held])
        fk_k = chain(qk)
        cost_path += sum(ca.sumsqr(fk_k[f][0] - base[f]) for f in marks)
    opti.subject_to(R[0] == ca.norm_2(h0))
    fk_n = chain(Q[:, n])
    opti.subject_to(fk_n["hand"][0] == target)
    opti.subject_to(Q[:, n] == Q[:, n - 1])
    opti.subject_to(Q[:, 1] == Q[:, 0])
    jerk = Q[:, 3:] - 3 * Q[:, 2:-1] + 3 * Q[:, 1:-2] - Q[:, :-3]
    disp = sum(ca.sumsqr(fk_n[f][0] - base[f]) for f in marks)
    cost = disp + cost_path / (n + 1) + JERK_WEIGHT * ca.sumsqr(jerk) / h**6 / (n - 2)
    opti.minimize(cost)

    q_init = np.tile(q0, (n + 1, 1))
    if init is not None:
        src = init.q
        if init.enable is not None and init.enable.any():
            on = int(np.argmax(init.enable))
            off = on + int(np.argmin(init.enable[on:])) if not init.enable[on:].all() else src.shape[0]
            src = init.q[on:off]
        tau = np.linspace(0.0, 1.0, src.shape[0])
        q_init = np.stack(
            [np.interp(np.linspace(0, 1, n + 1), tau, src[:, i]) for i in range(model.nq)], axis=1
        )
        q_init[0, fixed] = q0[fixed]
        q_init[:, plane] = q_init[0, plane]
        q_init = np.clip(q_init, model.lower, model.upper)
    r_init = np.empty(n + 1)
    for k in range(n + 1):
        model.update(q_init[k])
        r_init[k] = np.linalg.norm(model.position("hand") - model.position("shoulder"))
    opti.set_initial(Q, q_init.T)
    opti.set_initial(R, r_init[None, :])
    opti.solver(
        # expand: the problem's MX graph as SX (a third of the Hessian's time); the adaptive
        # barrier update: 20-50 iterations where the monotone one took 500-900 (Far, Mid), to a
        # cost as low or lower (the trunk's C7 travel the same to 1e-5 m).
        "ipopt", {"print_time": False, "expand": True},
        {"print_level": 0, "max_iter": max_iter, "tol": 1e-6, "sb": "yes", "mu_strategy": "adaptive"},
    )
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        status = opti.stats().get("return_status", str(exc))
        raise PlannerError(
            f"optimal reach of target {np.round(target, 3).tolist()} m under {interface}: "
            f"ipopt found no solution ({status})"
        ) from None
    q = np.array(sol.value(Q)).T
    c7 = model.placements(q[[0, -1]], ("c7",))["c7"][0]
    return OptimalReach(
        np.arange(n + 1) * h,
        q,
        np.array(sol.value(R)).ravel(),
        target,
        float(np.linalg.norm(c7[1] - c7[0])),
        float(sol.value(cost)),
        opti.stats()["return_status"],
    )


def resample(opt: OptimalReach, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """The optimal joint trajectory resampled at ``dt`` by cubic interpolation: (t, q)."""
    t = np.arange(0.0, opt.t[-1] + 0.5 * dt, dt)
    return t, CubicSpline(opt.t, opt.q, axis=0)(t)


def resimulate(
    model: ArmModel, opt: OptimalReach, subject, prosthesis, dt: float = DT
) -> Motion:
    """Re-run the optimal reach through the toolkit's ``TaskSpaceSynergy``: the trunk and shoulder
    follow the (90 Hz, cubic) optimal trajectories, the button is pressed at the first sample,
    and the elbow is the interface's reference, integrated from the Start angle. Returns the
    resulting :class:`Motion` (standing frame), whose hand can be checked against the target and
    the line."""
    from toolkit.synergy.interfaces import TaskSpaceSynergy

    arm, g = model, geometry(model)
    t, q_plan = resample(opt, dt)
    qd_plan = CubicSpline(opt.t, opt.q, axis=0)(t, 1)
    iface = TaskSpaceSynergy(subject, prosthesis, dt)
    q = q_plan[0].copy()
    iface.reset(q_e0=float(q[g.elbow]))
    drive = InterfaceDriver(arm, iface, fixed_plane=True)
    out, enable = [q.copy()], [False]
    drive.press()
    isf = int(g.shoulder[-1])
    arm.update(q)
    drive.meas.freeze()
    sign = 1.0 if arm.axis(isf) @ (arm.rotation("shoulder") @ drive.meas.n) > 0 else -1.0
    for k in range(t.shape[0] - 1):
        arm.update(q)
        ref = drive.step(q, sign * float(qd_plan[k, isf]))
        q = q_plan[k + 1].copy()
        q[g.elbow] = ref
        out.append(q.copy())
        enable.append(drive.enabled)
    return Motion(
        "TS",
        "optimal",
        t,
        np.array(out),
        np.asarray(opt.target, dtype=float),
        np.array(enable),
        switch_on=[1],
    )


__all__ = [
    "INTERFACES",
    "JERK_WEIGHT",
    "OptimalReach",
    "SymbolicChain",
    "optimal_reach",
    "resample",
    "resimulate",
]

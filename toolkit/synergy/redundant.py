"""The general synergy's step for a prosthesis of 2 or 3 joints, and its
secondary objective: the same bounded least squares as the one-joint step, the two-joint case in
scalar arithmetic (:func:`step_two`), then, with ``secondary`` set, a second problem over the
prosthetic velocities that give the same perpendicular hand velocity (the null space of
``P J_p``, intersected with the bounds; :func:`secondary`).

These functions are :class:`~toolkit.synergy.general.GeneralSynergy`'s: its
:meth:`~toolkit.synergy.general.GeneralSynergy.step` calls :func:`step_many` for 2-3 joints and
they read the synergy's prepared state (the module docstring of :mod:`toolkit.synergy.general`
states the problem).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from toolkit.synergy.bounded_qp import NULL_TOL, along_null_line, box2, box_least_squares, null2, null_space, solve_qp
from toolkit.synergy.reach_line import NO_ERROR, in_reference, unit
from toolkit.synergy.step_limits import LIMIT_TOL, SynergyStep, active_bounds, velocity_bounds

if TYPE_CHECKING:
    from toolkit.synergy.general import GeneralSynergy


def step_many(syn: GeneralSynergy, q: np.ndarray, qd_u: np.ndarray) -> SynergyStep:
    """``step`` for 2-3 prosthetic joints."""
    if syn.d is None:
        syn._not_engaged()
    q, qd_u = syn._check(q, qd_u)
    if syn._n_p == 2:
        return step_two(syn, q, qd_u)
    jh, rt, p_h, p_r = syn._kinematics(q)
    W = rt @ (jh[:3] @ syn._S)  # (3, n_u + n_p) in {R}
    v_u, A = W[:, : syn._nu] @ qd_u, W[:, syn._nu:]
    if syn._target is not None:
        d = unit(in_reference(syn._target, syn._target_frame, rt, p_r) - p_h, "target - hand")
        e = np.zeros(3)
    else:
        d = syn.d
        e = p_h - syn.p0
        e -= d * float(d @ e)
    PA = A - np.outer(d, d @ A)
    pv = v_u - d * float(d @ v_u)
    lo, hi, lo_pos, hi_pos = velocity_bounds(q[syn.p_idx], syn._lower, syn._upper, syn._vmax, syn._inv_dt,
                                             syn.prosthetic_joints)
    x, rows = box_least_squares(PA, -pv - syn._K * e, syn._lam, lo, hi)
    active = active_bounds(rows, lo, hi, lo_pos, hi_pos, syn.prosthetic_joints)
    if syn.secondary is not None:
        x = secondary(syn, q, x, PA, jh, rt, qd_u, lo, hi)
    return SynergyStep(x, bool(active), active, PA @ x + pv, e, d.copy())


def step_two(syn: GeneralSynergy, q: np.ndarray, qd_u: np.ndarray) -> SynergyStep:
    """``step`` for two prosthetic joints in scalar arithmetic: the same problem,
    :func:`box2` for the bounded least squares and :func:`null2` for the null space of
    ``P J_p``, the secondary objective on the null line (as :func:`secondary`)."""
    rel = syn._rel
    jr = rel.run(q[rel.columns])  # as the one-joint step
    Mt = syn._Mt
    if syn._u_slices is not None:
        Mt[syn._u_slices[0], 0] = qd_u[syn._u_slices[1]]
    else:
        Mt[:, 0] = syn._S_u.dot(qd_u)
    # columns in {R}: hand velocity from qd_u, prosthetic joint 1, prosthetic joint 2; rows
    # 3:6 the same for the hand's angular velocity (the "palm" objective)
    (vx, ax, bx_), (vy, ay, by_), (vz, az, bz_), *angular = jr.dot(Mt).tolist()
    (dx, dy, dz), (ex, ey, ez) = syn._line_and_error(q) if syn._target is not None or syn._K \
        else (syn._d3, NO_ERROR)
    dv, da, db = dx * vx + dy * vy + dz * vz, dx * ax + dy * ay + dz * az, dx * bx_ + dy * by_ + dz * bz_
    pvx, pvy, pvz = vx - dx * dv, vy - dy * dv, vz - dz * dv
    pax, pay, paz = ax - dx * da, ay - dy * da, az - dz * da
    pbx, pby, pbz = bx_ - dx * db, by_ - dy * db, bz_ - dz * db
    K = syn._K
    cx, cy, cz = -pvx - K * ex, -pvy - K * ey, -pvz - K * ez
    (q0, q1), (l0, l1), (u0, u1), (m0, m1) = (q[syn.p_idx].tolist(), syn._lower.tolist(),
                                              syn._upper.tolist(), syn._vmax.tolist())
    if not (l0 - LIMIT_TOL <= q0 <= u0 + LIMIT_TOL and l1 - LIMIT_TOL <= q1 <= u1 + LIMIT_TOL):
        velocity_bounds(q[syn.p_idx], syn._lower, syn._upper, syn._vmax, syn._inv_dt,
                        syn.prosthetic_joints)  # raises, naming the joint
    inv_dt = syn._inv_dt
    lo_pos0, lo_pos1 = (l0 - q0) * inv_dt, (l1 - q1) * inv_dt
    hi_pos0, hi_pos1 = (u0 - q0) * inv_dt, (u1 - q1) * inv_dt
    lo0, lo1 = max(-m0, lo_pos0), max(-m1, lo_pos1)
    hi0, hi1 = max(min(m0, hi_pos0), lo0), max(min(m1, hi_pos1), lo1)  # as in velocity_bounds
    lam = syn._lam
    x0, x1, rows = box2(pax * pax + pay * pay + paz * paz + lam, pax * pbx + pay * pby + paz * pbz,
                        pbx * pbx + pby * pby + pbz * pbz + lam, pax * cx + pay * cy + paz * cz,
                        pbx * cx + pby * cy + pbz * cz, lo0, lo1, hi0, hi1)
    kinds = []
    for row in rows:  # as active_bounds
        i = row % 2
        if row < 2:
            kinds.append((syn.prosthetic_joints[i], "upper" if (hi0, hi1)[i] >= (hi_pos0, hi_pos1)[i]
                          else "velocity_max"))
        else:
            kinds.append((syn.prosthetic_joints[i], "lower" if (lo0, lo1)[i] <= (lo_pos0, lo_pos1)[i]
                          else "velocity_min"))
    active = tuple(kinds)
    if syn.secondary is not None:
        g = null2(pax, pay, paz, pbx, pby, pbz)
        if g is None:  # P J_p = 0: a 2-D null space, the general solver
            jh, rt, _, _ = syn._kinematics(q)
            x = secondary(syn, q, np.array((x0, x1)), np.array(((pax, pbx), (pay, pby), (paz, pbz))), jh,
                          rt, qd_u, np.array((lo0, lo1)), np.array((hi0, hi1)))
            x0, x1 = x.tolist()
        elif g and syn.secondary == "palm":
            # hand angular velocity in {R}: from qd_u (w) and per prosthetic joint (columns of B)
            (wx, Bx0, Bx1), (wy, By0, By1), (wz, Bz0, Bz1) = angular
            ex_, ey_, ez_ = pin.log3(rel.rotation.dot(syn._R0.T)).tolist()
            gain = syn.secondary_gain
            g0, g1 = g
            mx, my, mz = Bx0 * g0 + Bx1 * g1, By0 * g0 + By1 * g1, Bz0 * g0 + Bz1 * g1
            rx = -wx - gain * ex_ - (Bx0 * x0 + Bx1 * x1)
            ry = -wy - gain * ey_ - (By0 * x0 + By1 * x1)
            rz = -wz - gain * ez_ - (Bz0 * x0 + Bz1 * x1)
            t = (mx * rx + my * ry + mz * rz) / (mx * mx + my * my + mz * mz + lam)
            x0, x1 = along_null_line(t, g0, g1, x0, x1, lo0, hi0, lo1, hi1)
        elif g:  # "neutral" on the null line x + g t inside the bounds (see secondary)
            g0, g1 = g
            gain = syn.secondary_gain
            n0, n1 = syn.neutral.tolist()
            t = (g0 * (-gain * (q0 - n0) - x0) + g1 * (-gain * (q1 - n1) - x1)) / (g0 * g0 + g1 * g1)
            x0, x1 = along_null_line(t, g0, g1, x0, x1, lo0, hi0, lo1, hi1)
    out = np.array((x0, x1, pax * x0 + pbx * x1 + pvx, pay * x0 + pby * x1 + pvy, paz * x0 + pbz * x1 + pvz,
                    ex, ey, ez, dx, dy, dz))
    return SynergyStep(out[0:2], bool(active), active, out[2:5], out[5:8], out[8:11])


def secondary(syn: GeneralSynergy, q: np.ndarray, x1: np.ndarray, PA: np.ndarray, jh: np.ndarray,
              rt: np.ndarray, qd_u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Secondary objective over {x in bounds : P J_p x = P J_p x1} (null space of P J_p)."""
    vn = null_space(PA)  # orthonormal basis of the null space of P J_p, (n_p, k)
    if vn.shape[1] == 0:
        return x1
    if syn.secondary == "neutral" and vn.shape[1] == 1:
        # min |g t - (c - x1)|^2 over the segment of the null line g inside the bounds
        g = vn[:, 0].tolist()
        c = (-syn.secondary_gain * (q[syn.p_idx] - syn.neutral)).tolist()
        xs, los, his = x1.tolist(), lo.tolist(), hi.tolist()
        t = sum(gi * (ci - xi) for gi, ci, xi in zip(g, c, xs, strict=True)) / sum(gi * gi for gi in g)
        t_lo, t_hi = -math.inf, math.inf
        for gi, xi, li, hi_i in zip(g, xs, los, his, strict=True):
            if gi > NULL_TOL:
                t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
            elif gi < -NULL_TOL:
                t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
        t = min(max(t, t_lo), t_hi)
        return np.array([min(max(xi + gi * t, li), hi_i) for gi, xi, li, hi_i in zip(g, xs, los, his,
                                                                                    strict=True)])
    if syn.secondary == "neutral":
        B = np.eye(syn._n_p)
        c = -syn.secondary_gain * (q[syn.p_idx] - syn.neutral)
    else:  # "palm": hand angular velocity relative to {R} towards the switch-on orientation
        w_u = np.zeros(3)
        if len(syn._u_live):
            w_u = rt @ (jh[3:, syn._u_cols] @ qd_u[syn._u_live])
        B = rt @ jh[3:, syn.p_idx]
        R_cur = rt @ syn._arm.rotation(syn._hid)
        e_rot = pin.log3(R_cur @ syn._R0.T)  # rotation vector taking R0 to R_cur, {R} axes
        c = -w_u - syn.secondary_gain * e_rot
    # "neutral": M has orthonormal columns, H = I already; "palm": damped like the primary.
    eps = syn._lam if syn.secondary == "palm" else 0.0
    if vn.shape[1] == 1:  # a segment of the null line: clip the 1-D minimiser (scalar arithmetic)
        g = vn[:, 0]
        m = B @ g
        t = float(m @ (c - B @ x1)) / (float(m @ m) + eps)
        t_lo, t_hi = -math.inf, math.inf
        for gi, xi, li, hi_i in zip(g.tolist(), x1.tolist(), lo.tolist(), hi.tolist(), strict=True):
            if gi > NULL_TOL:
                t_lo, t_hi = max(t_lo, (li - xi) / gi), min(t_hi, (hi_i - xi) / gi)
            elif gi < -NULL_TOL:
                t_lo, t_hi = max(t_lo, (hi_i - xi) / gi), min(t_hi, (li - xi) / gi)
        t = min(max(t, t_lo), t_hi)
        x = x1 + g * t
    else:
        M = B @ vn
        H = M.T @ M + eps * np.eye(vn.shape[1])
        f = M.T @ (c - B @ x1)
        t, _ = solve_qp(H, f, np.vstack([vn, -vn]), np.concatenate([hi - x1, x1 - lo]))
        x = x1 + vn @ t
    return np.minimum(np.maximum(x, lo), hi)  # removes rounding (ulps) at a bound only

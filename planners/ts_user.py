"""The task-space synergy (TS) user, one of the simulated prosthesis users of :mod:`planners.users`.

From Start, aim with the shoulder only (elbow fixed, interface off): the hand moves on
the sphere about the shoulder until the shoulder->hand direction points at the target, with
an aim error of ``AIM_ERROR`` rad (s.d.). After a reaction time, press the button (rising
edge: interface on). Then extend by rotating the upper arm in its plane (``shoulder_flexion``
only: the one shoulder motion the planar synergy can keep on the line): each sample the user
picks the shoulder and trunk velocities by damped least squares so that the hand follows a
minimum-jerk straight world path from the switch-on position to the target, using an
internal model of the synergy (the shoulder's hand-Jacobian column plus ``c`` times the
elbow's, ``c`` the coupling that keeps the hand on the line). The trunk covers what the arm
cannot: its weight is tiny while the desired point is within the arm's reach and rises to 1
near it (as in the AB reach); the user stops the shoulder before the elbow comes within
``REACH_MARGIN / 2`` of its extension limit and keeps the synergy's elbow speed below
``SPEED_SHARE`` of its limit (past it the interface saturates and the hand leaves the line).
A smooth tremor is added to the shoulder rate the interface measures. The line lives in
{R}, so trunk motion carries it along. If line and trunk together cannot close the gap (the
error stops shrinking; on Far, flexing the trunk pitches the line down), the user presses the
button again (off) and finishes with trunk and shoulder, elbow fixed, as JS/EP users do.

The calibrated user (:mod:`planners.users`) aims with the arm's plane turned vertical
(:func:`_aim_upright`), leans as planned while the synergy is on, raising the shoulder by what
the lean's gyro reading takes from the elbow, and keeps the synergy on while the hand still
approaches, within its planned time; its shoulder girdle follows the shoulder by the coupling
(``ArmModel.couple_girdle``) at every sample.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from planners.behaviour import MIN_CORRECTION
from planners.corrective import corrective_phase
from planners.interface_driver import InterfaceDriver, cross3, unit
from planners.reach import (
    CALIBRATED_TRUNK_ONSET,
    DAMPING,
    DT,
    GAIN,
    HOLD,
    TRUNK_ONSET,
    Motion,
    dls_joint,
    dls_step,
    geometry,
    minimum_jerk,
    planned_trunk,
    trunk_weight,
)
from planners.user_parameters import UserParameters
from planners.users import (
    MAX_CORRECTION,
    REACH_MARGIN,
    TOLERANCE,
    TRUNK_W,
    Recorder,
    begin,
    follow_path,
    reaction_samples,
    tremor,
)
from toolkit.arm.model import ArmModel

AIM_ERROR = 0.01
"""Standard deviation of the TS user's aim direction error (rad)."""
TRUNK_RATE = 0.3
"""Fraction of the hand error the trunk removes per sample (TS)."""
SPEED_SHARE = 0.7
"""Fraction of the elbow's speed limit the TS user lets the synergy command."""
STALL = 18
"""Samples over which a hand error that shrinks by less than 1 mm counts as stalled."""


def _shape(arm: ArmModel, target: np.ndarray) -> tuple[float, float]:
    """Reach geometry: the arm's planned maximum shoulder->hand distance (elbow REACH_MARGIN short
    of its extension limit) and the matching elbow angle."""
    g = geometry(arm)
    e = arm.lower[g.elbow] + REACH_MARGIN
    return math.sqrt(g.l_u**2 + g.l_l**2 + 2 * g.l_u * g.l_l * math.cos(e)), e


def _swivel_upright(arm: ArmModel, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Shoulder joints that put the hand at ``goal`` (on the sphere about the shoulder that the
    hand lies on at ``q``) with the arm's plane vertical (the elbow axis horizontal) and the elbow
    below the shoulder->hand line: rotate the upper arm by the smallest rotation
    that takes the hand there, then about the shoulder->goal axis; the joints by Gauss-Newton on
    the upper arm's orientation (the shoulder's limits kept)."""
    from scipy.spatial.transform import Rotation

    g = geometry(arm)
    arm.update(q)
    p_s = arm.position("shoulder").copy()
    h = unit(arm.position("hand") - p_s)
    u = unit(goal - p_s)
    axis = cross3(h, u)
    sn = float(np.linalg.norm(axis))
    turn = (Rotation.from_rotvec(axis / sn * math.atan2(sn, float(h @ u))) if sn > 1e-12 else Rotation.identity())
    n = turn.apply(np.array(arm.axis(g.elbow)))
    elbow = turn.apply(arm.position("elbow") - p_s)
    # n(phi) . y for a turn phi about u (n is perpendicular to u): a cos phi + b sin phi; of its
    # two zeros, the one that leaves the elbow below the shoulder->hand line
    a, b = float(n[1]), float(cross3(u, n)[1])
    phi = min((math.atan2(-a, b), math.atan2(a, -b)),
              key=lambda x: float(Rotation.from_rotvec(u * x).apply(elbow)[1]))
    want = (Rotation.from_rotvec(u * phi) * turn * Rotation.from_matrix(np.array(arm.rotation("elbow")))).as_matrix()
    sh = g.shoulder
    for _ in range(12):
        arm.update(q)
        err = Rotation.from_matrix(want @ arm.rotation("elbow").T).as_rotvec()
        if float(np.linalg.norm(err)) < 1e-6:
            break
        jac = arm.jacobian("elbow")[3:, sh]
        q = q.copy()
        q[sh] = np.clip(q[sh] + np.linalg.lstsq(jac, err, rcond=None)[0], arm.lower[sh], arm.upper[sh])
    return q


def _aim_upright(arm: ArmModel, rec: Recorder, q: np.ndarray, goal: np.ndarray, n: int) -> np.ndarray:
    """The calibrated TS user's aim: the shoulder joints from ``q`` to :func:`_swivel_upright`'s
    posture along a minimum-jerk joint path of ``n`` samples (recorded in ``rec``, interface off).
    The platform measured the upper arm's angle in the world's sagittal plane and the gyro about
    the elbow axis: its synergy keeps the hand on its line only while the arm moves in a vertical
    plane, so the user turns the arm into the vertical plane through the target as it aims
    (aimed with the smallest rotation instead, the arm plane leans 30-40 deg on Far and the hand
    leaves the line sideways by 10 cm, which the corrective phase then makes up with the trunk)."""
    q_goal = _swivel_upright(arm, q, goal)
    s = minimum_jerk(np.arange(1, n + 1) / n)[0]
    path = q + (q_goal - q) * s[:, None]
    for row in path:
        rec.add(arm.couple_girdle(row), False)
    return path[-1].copy()


def ts_reach(arm: ArmModel, iface, target, target_name: str = "target", rng: np.random.Generator | None = None,
             dt: float = DT, user: UserParameters | None = None) -> Motion:
    """One reach of the TS user (module docstring), ``iface`` a ``TaskSpaceSynergy``: aim, press,
    extend along the line frozen at the press, switch off and correct if the line falls short.
    The arguments, as for every user: :mod:`planners.users`."""
    target, timing, q0, rec, plan, elbow = begin(arm, iface, target, target_name, rng, user, "TS", dt)
    g = geometry(arm)
    hand = arm.frame_id("hand")
    if plan is not None:
        rec.hold(q0, False, int(round(plan.reaction / dt)))
    q = q0.copy()
    arm.update(q)
    p_s, p_h = arm.position("shoulder").copy(), arm.position("hand").copy()
    d = float(np.linalg.norm(p_h - p_s))
    u0 = (p_h - p_s) / d
    u_t = unit(target - p_s)
    if rng is not None:
        u_t = unit(u_t + rng.normal(0.0, AIM_ERROR, 3))
    ang = math.acos(float(np.clip(u0 @ u_t, -1.0, 1.0)))
    axis = cross3(u0, u_t)
    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-12 else np.array([0.0, 0.0, 1.0])

    # Aim: the hand on the sphere about the (still) shoulder, rotated about `axis` by s * ang.
    n_aim = max(int(round((0.45 + 0.35 * ang) * timing.factor / dt)), 2)
    if plan is not None:  # the press comes at the calibrated switch-on time, straight after aiming
        n_aim = max(int(round((plan.switch_on - plan.reaction) / dt)), int(round(0.25 / dt)))
    w = np.zeros(arm.nq)
    w[g.shoulder] = 1.0

    cross_u0, along_u0 = cross3(axis, u0), axis * (axis @ u0)

    def on_sphere(s: np.ndarray) -> np.ndarray:
        c, sn = np.cos(s * ang)[:, None], np.sin(s * ang)[:, None]
        return p_s + d * (u0 * c + cross_u0 * sn + along_u0 * (1 - c))

    # The aim path for k = 1..n_aim at once; its velocity by a forward difference in s.
    s_aim, ds_aim = minimum_jerk(np.arange(1, n_aim + 1) / n_aim)
    p_aim = on_sphere(s_aim)
    v_aim = (on_sphere(np.minimum(s_aim + 1e-4, 1.0)) - p_aim) / 1e-4 * (ds_aim / (n_aim * dt))[:, None]
    v_aim[s_aim >= 1] = 0.0
    if plan is None:
        q = follow_path(arm, rec, q, p_aim, v_aim, w, False, dt)
    else:
        q = _aim_upright(arm, rec, q, p_s + d * u_t, n_aim)
    rec.hold(q, False, reaction_samples(timing, plan, dt))

    # Switch on (the drive freezes the plane); the line is the shoulder->hand direction now.
    arm.update(q)
    drive = InterfaceDriver(arm, iface, fixed_plane=True, sagittal=plan is not None)
    drive.press()
    meas = drive.meas
    meas.freeze()
    line = unit(meas.angles()[2])
    p_on = arm.position(hand).copy()
    # Movement time from the perceived distance: the part the arm covers and the rest (trunk).
    dist = float(np.linalg.norm(target - arm.position("shoulder")))
    if rng is not None:
        dist *= 1.0 + rng.normal(0.0, 0.02)
    r_max, _ = _shape(arm, target)
    h_r = meas.angles()[2]
    r_on = float(np.linalg.norm(h_r))
    r_goal = min(dist, r_max)
    isf = int(g.shoulder[-1])
    # Rotating shoulder_flexion by +x turns the upper arm by +x or -x about the plane normal.
    sign = 1.0 if arm.axis(isf) @ (arm.rotation("shoulder") @ meas.n) > 0 else -1.0
    trunk_need = max(dist - r_goal, 0.0)
    n_ext = max(int(round((0.6 + 1.5 * abs(r_goal - r_on) + 1.5 * trunk_need) * timing.factor / dt)), 2)
    theta, onset, i_flex = 0.0, TRUNK_ONSET, int(g.trunk[0])
    if plan is not None:
        elapsed = len(rec.q) * dt
        n_ext = max(int(round((plan.total - elapsed - plan.correction - HOLD) / dt)), int(round(0.4 / dt)))
        theta = planned_trunk(arm, q, plan.trunk_c7)
        onset = CALIBRATED_TRUNK_ONSET
    # The calibrated user keeps to its planned time: it keeps the synergy on past n_ext while the
    # hand still approaches the line's end (the hinge lags, and a fast reach leaves the extension
    # 0.4 s), as long as the planned time leaves the shortest correction; the rest of the planned
    # time goes to the corrective phase with the interface off.
    n_tot = n_ext + int(round(MAX_CORRECTION / dt))
    if plan is not None:
        n_tot = max(n_ext + 1, int(round((plan.total - elapsed - MIN_CORRECTION - HOLD) / dt)) - 1)
    _, trem_v = tremor(rng, n_tot + 1, dt)
    e_stop = arm.lower[g.elbow] + 0.5 * REACH_MARGIN
    errs: list[float] = []
    span, i_e, i_s = target - p_on, g.elbow, arm.frame_id("shoulder")
    w_base = np.zeros(arm.nq)
    w_base[isf] = 1.0
    vmax_share, trem = SPEED_SHARE * float(arm.velocity_limit[g.elbow]), trem_v.tolist()
    if plan is not None and plan.elbow_speed:  # below the peak elbow speed the recorded users drove
        vmax_share = min(plan.elbow_speed, float(arm.velocity_limit[g.elbow]))
    gyro = 0.0
    ff_rate = theta * minimum_jerk(np.arange(1, n_tot + 1) / n_ext)[1] / (n_ext * dt)
    q_e = float(q[g.elbow])
    s_ext, ds_ext = minimum_jerk(np.arange(1, n_tot + 1) / n_ext)
    p_ext = p_on + span * s_ext[:, None]
    v_ext = span * (ds_ext / (n_ext * dt))[:, None]
    p_ext_l, v_ext_l, ff_l = p_ext.tolist(), v_ext.tolist(), ff_rate.tolist()
    lam2 = DAMPING**2
    sf_limits = (float(arm.lower[isf]), float(arm.upper[isf]), float(g.v_min[isf]), float(arm.velocity_limit[isf]))
    girdle = g.girdle.tolist()
    qd_cal = np.zeros(arm.nq)  # the calibrated user's joint velocity: shoulder flexion and the planned trunk
    # The hand's chain alone: it moves every frame the loop reads, and its Jacobian's angular rows
    # are the joint axes; but the first step re-freezes the plane (the switch-on press), which
    # reads the elbow axis of a full pass.
    kinematics = arm.jacobian_pass(hand, ("shoulder", "elbow"))
    for k in range(n_tot):
        if k:
            jac6 = kinematics(q)
        else:
            arm.update(q)
            jac6 = arm.jacobian(hand)
        px, py, pz = p_ext_l[k]
        hx, hy, hz = arm.position(hand).tolist()
        ex, ey, ez = px - hx, py - hy, pz - hz
        errs.append(math.sqrt(ex * ex + ey * ey + ez * ez))
        stalled = k >= n_ext + STALL and errs[-1 - STALL] - errs[-1] < 1e-3
        if k >= n_ext and (errs[-1] < TOLERANCE * 0.5 or stalled):
            break
        # The user's internal model of the synergy: the elbow moves with the shoulder so that the
        # hand stays on the line (world direction line_w); the column of shoulder_flexion becomes
        # J_sf + c J_e with c the least-squares coupling.
        jac = jac6[:3]  # (of a new array: the coupling is added in place)
        rows = jac6.tolist()
        # c = -(P j_s . P j_e) / |P j_e|^2 with P = I - l l^T (l the line in world axes):
        # P j . P j' = j . j' - (l . j)(l . j')
        lx, ly, lz = arm.rotation(i_s).dot(line).tolist()
        sx, sy, sz = rows[0][isf], rows[1][isf], rows[2][isf]
        ux, uy, uz = rows[0][i_e], rows[1][i_e], rows[2][i_e]
        ls, le = lx * sx + ly * sy + lz * sz, lx * ux + ly * uy + lz * uz
        ee = ux * ux + uy * uy + uz * uz - le * le
        c = -(sx * ux + sy * uy + sz * uz - ls * le) / max(ee, 1e-12)
        # The user keeps the elbow the synergy drives below SPEED_SHARE of its speed limit.
        cap = vmax_share / max(abs(c), 1e-9)
        vx, vy, vz = v_ext_l[k]
        vx, vy, vz = vx + GAIN * ex, vy + GAIN * ey, vz + GAIN * ez
        if plan is None:
            jac[:, isf] += c * jac[:, i_e]
            w = w_base.copy()
            w[g.trunk] = TRUNK_W * trunk_weight(arm, p_ext_l[k], onset)
            v = np.array((vx, vy, vz))
            qd = dls_step(arm, q, jac, v, w, dt=dt)
            if q_e + c * float(qd[isf]) * dt < e_stop:  # the user stops short of the elbow's limit
                w[isf] = 0.0
                w[g.trunk] = TRUNK_W
                qd = dls_step(arm, q, jac, v, w, dt=dt)
            qd_sf = min(max(float(qd[isf]), -cap), cap) + trem[k]
            qd[isf] = qd_sf
            ref = drive.step(q, sign * qd_sf)
        else:
            # Calibrated: shoulder flexion alone (weight 1) solves for the hand velocity the
            # planned trunk flexion leaves; the trunk moves only as planned while the synergy is
            # on (module docstring).
            f, lean_e = 0.0, 0.0
            nx, ny, nz = rows[3][i_e], rows[4][i_e], rows[5][i_e]
            g_sf = rows[3][isf] * nx + rows[4][isf] * ny + rows[5][isf] * nz
            g_f = rows[3][i_flex] * nx + rows[4][i_flex] * ny + rows[5][i_flex] * nz
            if theta and k < n_ext:  # the planned trunk flexion, in time with the hand
                f = ff_l[k]
                # The user knows the gyro reads its lean as the shoulder's motion: the elbow the
                # synergy moves with it (c per unit of the shoulder's gyro share) moves the hand too.
                lean_e = c * f * g_f / g_sf if abs(g_sf) > 1e-6 else 0.0
                vx -= rows[0][i_flex] * f + ux * lean_e
                vy -= rows[1][i_flex] * f + uy * lean_e
                vz -= rows[2][i_flex] * f + uz * lean_e
            qd_sf = dls_joint((sx + c * ux, sy + c * uy, sz + c * uz), (vx, vy, vz), 1.0, lam2, dt, float(q[isf]),
                              *sf_limits)
            if q_e + (c * qd_sf + lean_e) * dt < e_stop:  # the user stops short of the elbow's limit
                qd_sf = 0.0
            # The elbow the synergy drives, lean included, stays below the cap.
            shift = lean_e / c if abs(c) > 1e-9 else 0.0
            qd_sf = min(max(qd_sf + shift, -cap), cap) - shift + trem[k]
            qd = qd_cal
            qd[isf], qd[i_flex] = qd_sf, f
            # The platform's gyro reading at this sample is the motion up to it (the last step's):
            # tracker_gyro(arm, qd), in floats from the axes of the two joints that move.
            ref = drive.step(q, gyro)
            gyro = qd_sf * g_sf + f * g_f
        q_prev = q
        q = q + qd * dt
        if plan is not None and girdle:  # the girdle follows the shoulder (the idealised user's dls_step moves it)
            arm.couple_girdle(q)
            for i in girdle:  # and the gyro reads its motion too
                gyro += (q[i] - q_prev[i]) / dt * (rows[3][i] * nx + rows[4][i] * ny + rows[5][i] * nz)
        q[i_e] = q_e = elbow.follow(ref)
        rec.add(q, drive.enabled)
    arm.update(q)
    if plan is not None or np.linalg.norm(target - arm.position("hand")) > TOLERANCE:
        # The line cannot be brought to the target: press the button (off) and finish with the
        # trunk and the shoulder, elbow fixed, as the JS and EP users do. (The recorded users
        # switched off at the end of nearly every reach, then took their corrective phase.)
        for _ in range(reaction_samples(timing, plan, dt)):
            arm.update(q)
            q[g.elbow] = drive.step(q, 0.0)
            rec.add(q, drive.enabled)
        drive.press()
        arm.update(q)
        drive.step(q, 0.0)
        rec.add(q, drive.enabled)
        if plan is not None:  # what the planned time leaves
            plan = replace(plan, correction=max(plan.total - len(rec.q) * dt - HOLD, MIN_CORRECTION))
        q = corrective_phase(arm, rec, q, plan, target, rng, timing, False, dt)
    else:
        for _ in range(int(round(HOLD / dt))):
            arm.update(q)
            q[g.elbow] = drive.step(q, 0.0)
            rec.add(q, drive.enabled)
    return rec.motion(
        "TS",
        target_name,
        target,
        dt,
        line=line,
        plane=(meas.e1, meas.e2, meas.n),
        r_goal=r_goal,
        dist=dist,
        p_on=p_on,
    )


__all__ = ["ts_reach"]

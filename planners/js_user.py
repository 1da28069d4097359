"""The joint-space synergy (JS) user, one of the simulated prosthesis users of :mod:`planners.users`.

The reach: plan a final posture by inverse kinematics (trunk weighted as in the AB reach), move
all shoulder joints (and the planned trunk) towards it in joint space, minimum-jerk, the shoulder
girdle following the shoulder by its coupling (``ArmModel.couple_girdle``); switch the
synergy on at the moment the user judges that the remaining shoulder motion will extend the
elbow by what it needs (with timing noise), switch it off when the shoulder stops. Then the
trunk (and, less, the shoulder) correct the remaining hand error with the elbow fixed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.corrective import corrective_phase
from planners.interface_driver import InterfaceDriver
from planners.posture import final_posture
from planners.reach import DT, HOLD, Motion, geometry, minimum_jerk
from planners.user_parameters import UserParameters
from planners.users import begin, idle, reaction_samples, tremor
from toolkit.arm.model import ArmModel


def _gyro_path(arm: ArmModel, q: np.ndarray, qd: np.ndarray, joints: Sequence[int] | np.ndarray) -> np.ndarray:
    """Angular velocity (N,) rad/s about the elbow axis that the joints ``joints`` give, moving at
    ``qd`` (N, nq) at the postures ``q`` (N, nq), every sample at once: the shoulder joints give
    the upper arm's rate relative to the trunk (the idealised users' gyro), the joints that move
    the upper arm (trunk and shoulder) the :func:`planners.interface_driver.tracker_gyro` reading."""
    axes = arm.joint_axes(q, [*joints, geometry(arm).elbow])  # (N, 3, len(joints) + 1)
    along = (axes[:, :, :-1] * axes[:, :, -1:]).sum(axis=1)  # each joint's axis . the elbow axis
    return (along * qd[:, joints]).sum(axis=1)


def _min_jerk_inverse(s_target: float) -> float:
    """``tau`` in [0, 1] with minimum_jerk(tau) = s_target (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if minimum_jerk(mid)[0] < s_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def js_reach(arm: ArmModel, iface, target, target_name: str = "target", rng: np.random.Generator | None = None,
             dt: float = DT, user: UserParameters | None = None) -> Motion:
    """One reach of the JS user (module docstring) with a ``JointSpaceSynergy`` as ``iface``, whose
    ``theta`` (default 1) sets the elbow the shoulder's rise must produce (arguments: :mod:`planners.users`)."""
    target, timing, q0, rec, plan, elbow = begin(arm, iface, target, target_name, rng, user, "JS", dt)
    g = geometry(arm)
    drive = InterfaceDriver(arm, iface)
    if plan is not None:
        idle(drive, rec, q0, int(round(plan.reaction / dt)))
    q_f = final_posture(arm, q0, target, plan)
    arm.update(q0)
    n_w = arm.axis(g.elbow).copy()
    moving = np.concatenate([g.trunk, g.shoulder])
    delta = q_f[moving] - q0[moving]
    # Elbow change the synergy must produce, and the gyro rotation that produces it.
    theta = float(getattr(iface, "theta", 1.0))
    need = -(q_f[g.elbow] - q0[g.elbow]) / theta
    gyro_total = float(sum((q_f[i] - q0[i]) * (arm.axis(i) @ n_w) for i in g.shoulder))
    dist = float(np.linalg.norm(arm.frame_position(q_f, "hand") - arm.frame_position(q0, "hand")))
    n_mv = max(int(round((0.7 + 1.4 * dist) * timing.factor / dt)), 2)
    if plan is not None:
        n_mv = max(int(round((plan.total - plan.reaction - plan.correction - HOLD) / dt)), int(round(0.4 / dt)))
    use = need > 0.09 and gyro_total > 0.0  # the synergy only extends the elbow as the arm rises
    tau_on, noise = 2.0, 0.0
    if use:
        tau_on = _min_jerk_inverse(max(1.0 - need / gyro_total, 0.0)) if need < gyro_total else 0.0
        if rng is not None:
            noise = float(rng.normal(0.0, 0.05))
            tau_on = float(np.clip(tau_on + noise, 0.0, 0.9))
    _, trem_v = tremor(rng, n_mv + 2, dt)
    # The joint velocities of the whole movement at once.
    ds = minimum_jerk(np.arange(n_mv) / n_mv)[1]
    qd_mv = np.zeros((n_mv, q0.shape[0]))
    qd_mv[:, moving] = delta * ds[:, None] / (n_mv * dt)
    qd_mv[:, g.shoulder[-1]] += trem_v[:n_mv]
    # The postures too (q + qd dt step by step, as a cumulative sum adds), the elbow's column set in
    # the loop from the interface; the gyro does not depend on the elbow, so it comes at once.
    path = np.cumsum(np.vstack([q0, qd_mv * dt]), axis=0)
    if g.girdle.size:  # the shoulder girdle follows the shoulder (its coupling), and moves the tracker
        for row in path:
            arm.couple_girdle(row)
        qd_mv[:, g.girdle] = np.diff(path[:, g.girdle], axis=0) / dt
    if plan is None:
        qd_s = _gyro_path(arm, path[:-1], qd_mv, g.shoulder).tolist()
    else:  # the tracker's reading of the last step, read at the next sample as the platform's gyro
        qd_s = [0.0, *_gyro_path(arm, path[:-2], qd_mv[:-1], arm.supporting_joints("elbow")).tolist()]
    if use and plan is not None:
        # The calibrated user presses when the rest of its shoulder motion, as the tracker reads it
        # (trunk included), will extend the elbow by what it needs (at once if it cannot).
        rest = np.cumsum(np.asarray(qd_s[::-1]))[::-1] * dt
        enough = np.flatnonzero(rest[:n_mv] >= need)
        tau_on = float(np.clip((enough[-1] / n_mv if enough.size else 0.0) + noise, 0.0, 0.9))
    i_e, q = g.elbow, path[0]
    for k in range(n_mv):
        if use and not drive.enabled and k / n_mv >= tau_on:
            drive.press()
        drive.update(q)
        ref = drive.step(q, qd_s[k])
        nxt = path[k + 1]
        if plan is not None:
            nxt[i_e] = elbow.follow(ref)
        else:
            nxt[i_e] = ref if drive.enabled else q[i_e]
        q = nxt
        rec.add(q, drive.enabled)
    q = q.copy()
    if drive.enabled:
        idle(drive, rec, q, reaction_samples(timing, plan, dt))
        drive.press()
        idle(drive, rec, q, 1)
    corrective_phase(arm, rec, q, plan, target, rng, timing, False, dt)
    return rec.motion("JS", target_name, target, dt, planned=q_f, tau_on=tau_on if use else None)


__all__ = ["js_reach"]

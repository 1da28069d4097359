"""The reconstruction's calibration fit: tracker-to-segment offsets (constant per trial) and the
trunk's start, from the trial itself (steps 1-3 of :mod:`~toolkit.recordings.reconstruct`).

:class:`TrackerProblem` holds a trial's tracker measurements and their weights (:data:`SIGMA_POSITION`,
:data:`SIGMA_ORIENTATION`), for these fits and the per-sample inverse kinematics. The arm of a
prosthetic trial is registered to the platform's rigid hand (:func:`register_hand`), that of an AB
trial fitted jointly with its angles (:func:`calibrate_arm`); the trunk trackers' offsets are then
taken at the first sample (:func:`recalibrate_trunk`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from toolkit.arm.model import ArmModel
from toolkit.recordings.tracker_geometry import MIRROR, TRACKER_FRAMES, tracker_rotation
from toolkit.recordings.trial import Trial

SIGMA_POSITION = {"c7": 0.02, "acromion": 0.02, "upper_arm": 0.002, "forearm": 0.004}
"""Position noise per tracker (m): residual weights are 1/sigma."""
SIGMA_ORIENTATION = {"c7": 0.2, "acromion": 0.2, "upper_arm": 0.005, "forearm": 0.02}
"""Orientation noise per tracker (rad). The trunk trackers sit on skin over moving bone (spine,
scapula): their orientation counts little."""
SIGMA_HAND = 0.004
"""Hand position noise (m) in the arm calibration."""
SIGMA_SHOULDER_CENTRE = 0.02
"""How well (m) the model's shoulder centre at the first sample is known relative to the trackers."""
REGISTRATION_SAMPLES = 240
"""Samples (at most) used to register the upper-arm tracker to the platform's hand."""
_LWA = pin.LOCAL_WORLD_ALIGNED


class TrackerProblem:
    """Per-trial data of the solver: frame ids, measurements in ``L`` and ``W``, weights."""

    def __init__(self, rec_model: ArmModel, trial: Trial, names: tuple[str, ...]):
        self.arm = rec_model
        self.model, self.data = rec_model.model, rec_model.data
        self.names = names
        self.fid = {k: rec_model.frame_id(TRACKER_FRAMES[k]) for k in names}
        self.pos_L = {k: trial.trackers[k].position * MIRROR for k in names}
        self.rot_L = {k: tracker_rotation(trial.trackers[k].angles) for k in names}
        self.hand_L = np.asarray(trial.hand, dtype=float) * MIRROR
        self.wp = {k: 1.0 / SIGMA_POSITION[k] for k in names}
        self.wr = {k: 1.0 / SIGMA_ORIENTATION[k] for k in names}
        self.hid = rec_model.frame_id("hand")



def _point_rows(data, fid: int, off: pin.SE3, J6: np.ndarray):
    """Placement of a tracker on frame ``fid`` and its Jacobian rows (linear (3, nv), angular (3, nv))."""
    oMf = data.oMf[fid]
    oMt = oMf * off
    r = oMt.translation - oMf.translation
    Jl = J6[:3] - pin.skew(r) @ J6[3:]
    return oMt, Jl, J6[3:]


def trunk_angles(prob: TrackerProblem, offsets, pos_W, samples, trunk, q0) -> np.ndarray:
    """Trunk angles (len(samples), nq) from the C7 and acromion positions (Gauss-Newton)."""
    out = np.zeros((len(samples), q0.shape[0]))
    q = q0.copy()
    for i, k in enumerate(samples):
        for _ in range(20):
            pin.computeJointJacobians(prob.model, prob.data, q)
            pin.updateFramePlacements(prob.model, prob.data)
            rows, res = [], []
            for name in ("c7", "acromion"):
                J6 = pin.getFrameJacobian(prob.model, prob.data, prob.fid[name], _LWA)
                oMt, Jl, _ = _point_rows(prob.data, prob.fid[name], offsets[name], J6)
                w = prob.wp[name]
                rows.append(w * Jl[:, trunk])
                res.append(w * (oMt.translation - pos_W[name][k]))
            J, r = np.vstack(rows), np.concatenate(res)
            dq = -np.linalg.solve(J.T @ J + 1e-6 * np.eye(len(trunk)), J.T @ r)
            q[trunk] += dq
            if np.max(np.abs(dq)) < 1e-10:
                break
        out[i] = q
    return out


def recalibrate_trunk(prob: TrackerProblem, offsets, pos_W, q0, pelvis, free, arm_trackers) -> np.ndarray:
    """Sample 0 again, trunk upright: the pelvis translation and the arm angles that place the arm
    trackers exactly; the trunk trackers' offsets are then taken there (updated in ``offsets``), so
    their residuals measure motion against the trunk, not the anthropometric guess of where the
    acromion sits over the shoulder centre. Returns the configuration."""
    model, data = prob.model, prob.data
    q = q0.copy()
    var = np.concatenate([pelvis, free])
    for _ in range(50):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rows, res = [], []
        for name in arm_trackers:
            fid = prob.fid[name]
            J6 = pin.getFrameJacobian(model, data, fid, _LWA)
            oMt, Jl, Ja = _point_rows(data, fid, offsets[name], J6)
            E = oMt.rotation @ prob.rot_L[name][0].T
            rows += [prob.wp[name] * Jl[:, var], prob.wr[name] * (pin.Jlog3(E) @ E.T @ Ja[:, var])]
            res += [prob.wp[name] * (oMt.translation - pos_W[name][0]), prob.wr[name] * pin.log3(E)]
        J, r = np.vstack(rows), np.concatenate(res)
        dq = -np.linalg.solve(J.T @ J + 1e-9 * np.eye(len(var)), J.T @ r)
        q[var] += dq
        if np.max(np.abs(dq)) < 1e-12:
            break
    pin.framesForwardKinematics(model, data, q)
    for name in ("c7", "acromion"):
        oMf = data.oMf[prob.fid[name]]
        offsets[name] = pin.SE3(oMf.rotation.T @ prob.rot_L[name][0],
                                oMf.rotation.T @ (pos_W[name][0] - oMf.translation))
    return q


def register_hand(prob: TrackerProblem, arm, q0, elbow, shoulder, q_e, pos_W, hand_W, lag) -> dict[str, pin.SE3]:
    """Upper-arm tracker pose in the ``upper_arm`` frame and the logged hand's point in the ``hand``
    frame, from the platform's rigid hand: the logged hand in the tracker frame is a function of
    the elbow only. The one rotation left free by that (about the elbow axis) is fixed by the
    model's shoulder centre at the first sample (trunk upright), with :data:`SIGMA_SHOULDER_CENTRE`."""
    model, data = prob.model, prob.data
    n = hand_W.shape[0]
    ks = np.arange(0, n - lag)
    if ks.size > REGISTRATION_SAMPLES:
        ks = np.unique(np.linspace(0, n - 1 - lag, REGISTRATION_SAMPLES).round().astype(int))
    fu, fh = prob.fid["upper_arm"], prob.hid
    q = q0.copy()
    T_R, T_p = np.empty((ks.size, 3, 3)), np.empty((ks.size, 3))
    for i, k in enumerate(ks):
        q[elbow] = q_e[k + lag]
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[fu].actInv(data.oMf[fh])
        T_R[i], T_p[i] = T.rotation, T.translation
    R_ua, p_ua = prob.rot_L["upper_arm"], pos_W["upper_arm"]
    h_tr = np.einsum("nji,nj->ni", R_ua[ks], hand_W[ks + lag] - p_ua[ks])
    # Initial guess at sample 0: shoulder angles from the hand and a point 60 % down the upper arm.
    l_u = float(np.linalg.norm(arm.frame_position(q0, "elbow") - arm.frame_position(q0, "shoulder")))
    q = q0.copy()
    q[elbow] = q_e[lag]
    mid = np.array([0.0, -0.6 * l_u, 0.0])
    for _ in range(50):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J6 = pin.getFrameJacobian(model, data, fu, _LWA)
        oMt, Jl, _ = _point_rows(data, fu, pin.SE3(np.eye(3), mid), J6)
        Jh = pin.getFrameJacobian(model, data, fh, _LWA)
        J = np.vstack([0.3 * Jl[:, shoulder], Jh[:3, shoulder]])
        r = np.concatenate([0.3 * (oMt.translation - p_ua[0]), data.oMf[fh].translation - hand_W[lag]])
        dq = -np.linalg.solve(J.T @ J + 1e-4 * np.eye(len(shoulder)), J.T @ r)
        q[shoulder] += dq
        if np.max(np.abs(dq)) < 1e-9:
            break
    pin.framesForwardKinematics(model, data, q)
    link0 = pin.SE3(data.oMf[fu])
    track0 = pin.SE3(R_ua[0], p_ua[0])
    off0 = link0.actInv(track0)
    centre = track0.actInv(link0.translation)  # the model's shoulder centre in the tracker frame

    def fun(x):
        R_off, p_off = pin.exp3(x[3:6]), x[:3]
        pred = (np.einsum("nij,j->ni", T_R, x[6:9]) + T_p - p_off) @ R_off
        return np.concatenate([((pred - h_tr) / SIGMA_HAND).ravel(),
                               (R_off.T @ -p_off - centre) / SIGMA_SHOULDER_CENTRE])

    x0 = np.concatenate([off0.translation, pin.log3(off0.rotation), np.zeros(3)])
    sol = least_squares(fun, x0, method="lm", xtol=1e-12, ftol=1e-12, max_nfev=400)
    return {"upper_arm": pin.SE3(pin.exp3(sol.x[3:6]), sol.x[:3].copy()),
            "hand": pin.SE3(np.eye(3), sol.x[6:9].copy())}


def calibrate_arm(prob: TrackerProblem, cal, q_trunk, q0, free, elbow, q_e, pos_W, hand_W, arm_trackers, arm, lag,
                   trunk, trunk_offsets):
    """Arm tracker offsets (and the angles at ``cal``) by a joint least-squares with the hand."""
    model, data = prob.model, prob.data
    nf = len(free)
    qs = np.repeat(q0[None], len(cal), axis=0)
    qs[:, :] = q_trunk
    if q_e is not None:
        qs[:, elbow] = q_e[cal + lag]
    # Initial free angles: position-only fit of the hand and of a point on each arm link.
    l_u = float(np.linalg.norm(arm.frame_position(q0, "elbow") - arm.frame_position(q0, "shoulder")))
    guess = {"upper_arm": pin.SE3(np.eye(3), np.array([0.0, -0.6 * l_u, 0.0])),
             "forearm": pin.SE3(np.eye(3), np.array([0.0, -0.1, 0.0]))}
    x0 = []
    q = qs[0].copy()
    for i, k in enumerate(cal):
        q[:] = qs[i] if i == 0 else np.where(np.isin(np.arange(q.size), free), q, qs[i])
        for _ in range(30):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            rows, res = [], []
            for name in arm_trackers:
                J6 = pin.getFrameJacobian(model, data, prob.fid[name], _LWA)
                oMt, Jl, _ = _point_rows(data, prob.fid[name], guess[name], J6)
                rows.append(Jl[:, free] * 0.3)  # the guessed offset is rough: the hand leads
                res.append((oMt.translation - pos_W[name][k]) * 0.3)
            Jh = pin.getFrameJacobian(model, data, prob.hid, _LWA)
            rows.append(Jh[:3, free])
            res.append(data.oMf[prob.hid].translation - hand_W[k + lag])
            J, r = np.vstack(rows), np.concatenate(res)
            dq = -np.linalg.solve(J.T @ J + 1e-4 * np.eye(nf), J.T @ r)
            q[free] += dq
            if np.max(np.abs(dq)) < 1e-9:
                break
        qs[i] = q
        x0.append(q[free].copy())
    # Initial offsets from those angles: mean rotation (SVD projection) and mean position.
    off0 = []
    for name in arm_trackers:
        Rs, ps = [], []
        for i, k in enumerate(cal):
            pin.framesForwardKinematics(model, data, qs[i])
            oMf = data.oMf[prob.fid[name]]
            Rs.append(oMf.rotation.T @ prob.rot_L[name][k])
            ps.append(oMf.rotation.T @ (pos_W[name][k] - oMf.translation))
        U, _, Vt = np.linalg.svd(np.sum(Rs, axis=0))
        R0 = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        off0 += [*np.mean(ps, axis=0), *pin.log3(R0)]
    n_t = len(arm_trackers)
    # The logged hand's point in the hand frame, on the forearm's line (x = 0): otherwise a turn of
    # the forearm tracker about the elbow axis and an opposite elbow angle explain the data equally.
    off0 += [0.0, 0.0]
    var = np.concatenate([trunk, free])
    nf = len(var)
    xs0 = np.concatenate([np.array(off0), np.concatenate([qs[i, var] for i in range(len(cal))])])
    h0 = 6 * n_t + 2
    base_q = qs.copy()
    ua_R, ua_p = prob.rot_L["upper_arm"], pos_W["upper_arm"]
    h_track = np.array([ua_R[k].T @ (hand_W[k + lag] - ua_p[k]) for k in cal])

    def fun(x):
        offs = {}
        for j, name in enumerate(arm_trackers):
            o = x[6 * j: 6 * j + 6]
            offs[name] = pin.SE3(pin.exp3(o[3:]), o[:3])
        res = []
        p_hand = np.array([0.0, x[6 * n_t], x[6 * n_t + 1]])
        for i, k in enumerate(cal):
            qk = base_q[i].copy()
            qk[var] = x[h0 + nf * i: h0 + nf * (i + 1)]
            pin.framesForwardKinematics(model, data, qk)
            for name in ("c7", "acromion"):
                oMt = data.oMf[prob.fid[name]] * trunk_offsets[name]
                res.append(prob.wp[name] * (oMt.translation - pos_W[name][k]))
                res.append(prob.wr[name] * pin.log3(oMt.rotation @ prob.rot_L[name][k].T))
            for name in arm_trackers:
                oMt = data.oMf[prob.fid[name]] * offs[name]
                res.append(prob.wp[name] * (oMt.translation - pos_W[name][k]))
                res.append(prob.wr[name] * pin.log3(oMt.rotation @ prob.rot_L[name][k].T))
            p_h = data.oMf[prob.hid].act(p_hand)
            if q_e is None:
                res.append((p_h - hand_W[k + lag]) / SIGMA_HAND)
            else:  # the platform's hand is rigid with the upper-arm tracker pose: compare in its frame
                oMt = data.oMf[prob.fid["upper_arm"]] * offs["upper_arm"]
                res.append((oMt.actInv(p_h) - h_track[i]) / SIGMA_HAND)
        return np.concatenate(res)

    sol = least_squares(fun, xs0, method="lm", xtol=1e-12, ftol=1e-12, max_nfev=2000)
    out = {}
    for j, name in enumerate(arm_trackers):
        o = sol.x[6 * j: 6 * j + 6]
        out[name] = pin.SE3(pin.exp3(o[3:]), o[:3].copy())
    out["hand"] = pin.SE3(np.eye(3), np.array([0.0, sol.x[6 * n_t], sol.x[6 * n_t + 1]]))
    return out

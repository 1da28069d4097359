"""Reconstruction of a recorded trial: joint trajectories ``q(t)`` of the subject's ``ArmModel``
from the motion trackers, by per-sample weighted inverse kinematics on Pinocchio.

Model. The subject's model (:func:`~toolkit.recordings.reconstruction_model.reconstruction_model`)
on the trial's arm, its base carried by three pelvis translations
(:data:`~toolkit.recordings.reconstruction_model.PELVIS_JOINTS`): standing subjects shift their
hips, and the platform's arm followed the upper-arm tracker wherever the shoulder went. The shoulder girdle
(:mod:`toolkit.arm.girdle`) is held at zero: the trunk is rigid, the shoulder fixed to it (what the
girdle does is in the acromion tracker's residual below, and fitted by :mod:`planners.girdle`).

Frames and tracker angles are those of :mod:`~toolkit.recordings.tracker_geometry`: the log world
maps to a right-handed copy ``L``, in which the model's standing frame ``W`` is placed by a pure
translation ``base`` (``p_L = p_W + base``). The planners' simulated logs
(``planners.log_frame.to_log``) write *other* angles (segment elevations) and carry the column
``simulated`` (:data:`toolkit.protocol.SIMULATED`), which makes the reconstruction refuse them;
the tests reconstruct simulated motion with the orientation channels replaced by
:func:`~toolkit.recordings.tracker_geometry.tracker_angles` of tracker poses and that column dropped.

Calibration from the trial itself (tracker-to-segment offsets are constant per trial; steps 2 and
3 are :mod:`~toolkit.recordings.tracker_calibration`'s):

1. Base. At the first sample the trunk is taken upright (trunk and pelvis joints 0): ``base``
   puts the model's ``acromion`` frame on the acromion (``SH``) tracker, provisionally.
2. Arm, prosthetic trials (:func:`~toolkit.recordings.tracker_calibration.register_hand`): the
   upper-arm tracker's pose in the ``upper_arm`` frame and the logged hand's point in the ``hand``
   frame are registered to the logged hand in the tracker's frame, which depends on the elbow
   (``qE``) only, over up to :data:`~toolkit.recordings.tracker_calibration.REGISTRATION_SAMPLES`
   samples; the one turn about the elbow axis this leaves free is fixed by the model's shoulder
   centre at the first sample. The logged hand is not the model's grasp point: on S1 the platform
   logged a point about 0.27 m from the elbow axis, against ``l_l = forearm + hand/2 = 0.31 m``
   that its synergy used; the synergies and the counterfactual measure the grasp point. AB trials
   (:func:`~toolkit.recordings.tracker_calibration.calibrate_arm`): a joint least-squares over
   ``calibration_samples`` samples fits the upper-arm and forearm trackers' poses, the trunk,
   shoulder and elbow angles there and the logged (tracked) hand, whose point is taken on the
   forearm's line.
3. Trunk trackers (:func:`~toolkit.recordings.tracker_calibration.recalibrate_trunk`): at the
   first sample, trunk upright, the pelvis translation and arm angles that place the arm trackers
   exactly are solved, and the C7 (``UB``) and acromion trackers' offsets (position and rotation)
   are taken there.
4. Every sample: Gauss-Newton (Levenberg-Marquardt damped) on the weighted residuals of all
   trackers (:data:`~toolkit.recordings.tracker_calibration.SIGMA_POSITION`,
   :data:`~toolkit.recordings.tracker_calibration.SIGMA_ORIENTATION`: the upper-arm tracker is
   trusted, the trunk trackers on skin over moving bone much less), warm-started by a
   constant-velocity prediction from the previous samples, with a weak pull towards the previous
   sample (``smoothing``). The elbow is the logged ``qE`` (``q_e = -qE``) on prosthetic trials and
   a free joint, measured by the forearm tracker, on AB trials.

Residuals are reported per tracker and sample (position m, orientation rad) with the
reconstructed hand against the logged hand (m); the hand is used in the calibration only. The
rigid trunk cannot follow the acromion tracker where the upper arm goes (scapular and skin
motion): on S1-S3's prosthetic trials it is the worst tracker, 2-6 cm (median), while the hand
residual is 1.5-2 mm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW, VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.protocol import SIMULATED
from toolkit.recordings.reconstruction_model import PELVIS_JOINTS, reconstruction_model
from toolkit.recordings.tracker_calibration import (
    TrackerProblem,
    calibrate_arm,
    recalibrate_trunk,
    register_hand,
    trunk_angles,
)
from toolkit.recordings.tracker_geometry import MIRROR, TRACKER_FRAMES
from toolkit.recordings.trial import Trial

HAND_LAG = 2
"""Samples by which the logged hand trails the logged tracker poses: on S1's TS logs the hand in
the upper-arm tracker's frame is a circle about the elbow axis to 1.0 mm RMS with the tracker
pose 2 samples earlier, 4.9 mm with the same sample (the avatar runs on older tracker data)."""
_LWA = pin.LOCAL_WORLD_ALIGNED


@dataclass
class Reconstruction:
    """Joint trajectories of ``model`` for one trial, and how well they explain the log.

    ``t`` (N,) s; ``q`` (N, nq) rad in ``model.joint_names`` order; ``base`` (3,) m: the model's
    world origin in ``L`` (module docstring); ``offsets[tracker]``: the tracker's placement in
    its model frame (:data:`~toolkit.recordings.tracker_geometry.TRACKER_FRAMES`);
    ``position_residual[tracker]`` (N,) m and ``orientation_residual[tracker]`` (N,) rad;
    ``hand_residual`` (N,) m: reconstructed hand vs the logged hand; ``calibration`` sample
    indices that used the logged hand; ``iterations`` Gauss-Newton iterations per sample.
    """

    trial: Trial
    model: ArmModel
    t: np.ndarray
    q: np.ndarray
    base: np.ndarray
    offsets: dict[str, pin.SE3]
    position_residual: dict[str, np.ndarray]
    orientation_residual: dict[str, np.ndarray]
    hand_residual: np.ndarray
    calibration: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    def to_model(self, p_log) -> np.ndarray:
        """Log-world positions (..., 3) -> the model's world ``W``."""
        return np.asarray(p_log, dtype=float) * MIRROR - self.base

    def to_log(self, p_model) -> np.ndarray:
        """The model's world positions (..., 3) -> the log world."""
        return (np.asarray(p_model, dtype=float) + self.base) * MIRROR

    def tracker_rotations(self, tracker: str, q=None) -> np.ndarray:
        """Rotations (N, 3, 3) in ``L`` of ``tracker`` as the model places it (``q``: default the
        reconstruction)."""
        q = self.q if q is None else np.asarray(q, dtype=float)
        fid = self.model.frame_id(TRACKER_FRAMES[tracker])
        R_off = self.offsets[tracker].rotation
        out = np.empty((q.shape[0], 3, 3))
        for k in range(q.shape[0]):
            pin.framesForwardKinematics(self.model.model, self.model.data, q[k])
            out[k] = self.model.data.oMf[fid].rotation @ R_off
        return out

    def median_residuals(self) -> dict[str, float]:
        """Median residual per tracker (``<tracker>_m``, ``<tracker>_rad``) and of the hand (``hand_m``)."""
        out = {}
        for name, r in self.position_residual.items():
            out[f"{name}_m"] = float(np.median(r))
            out[f"{name}_rad"] = float(np.median(self.orientation_residual[name]))
        out["hand_m"] = float(np.median(self.hand_residual))
        return out

    def worst_tracker(self) -> tuple[str, float]:
        """The tracker with the largest median position residual, and that residual (m)."""
        name = max(self.position_residual, key=lambda k: float(np.median(self.position_residual[k])))
        return name, float(np.median(self.position_residual[name]))

    def summary(self) -> str:
        med = self.median_residuals()
        parts = [f"{name} {med[name + '_m'] * 1e3:.1f} mm / {math.degrees(med[name + '_rad']):.1f} deg"
                 for name in self.position_residual]
        worst, value = self.worst_tracker()
        return (f"{self.n} samples; median residuals: {', '.join(parts)}; hand {med['hand_m'] * 1e3:.1f} mm; "
                f"worst tracker {worst} ({value * 1e3:.1f} mm)")


def _where(trial: Trial) -> str:
    return str(trial.source) if trial.source is not None else (
        f"trial {trial.subject or '?'} {trial.modality}/{trial.target} i_{trial.iteration}")


def _trackers_needed(trial: Trial) -> tuple[str, ...]:
    return ("c7", "acromion", "upper_arm", "forearm") if trial.modality == "AB" else ("c7", "acromion", "upper_arm")


def _check_trial(trial: Trial) -> None:
    where = _where(trial)
    if not isinstance(trial, Trial):
        raise SynergyInputError(f"trial: expected a toolkit Trial, got {type(trial).__name__}")
    n = trial.n
    if n < 1:
        raise LogFormatError(f"{where}: no samples; a reconstruction needs at least one")
    if SIMULATED in trial.extra:
        raise LogFormatError(f"{where}: a simulated log (column {SIMULATED!r}): its tracker angles are segment "
                             f"elevations, not the Unity Euler angles a reconstruction reads; replay it "
                             f"(synergy replay) or simulate each interface instead")
    suffix = {"c7": "UB", "acromion": "SH", "upper_arm": "UA", "forearm": "E"}
    for name in _trackers_needed(trial):
        tr = trial.trackers.get(name)
        if tr is None:
            raise LogFormatError(f"{where}: no {name} tracker ({suffix[name]} columns); reconstructing a "
                                 f"{trial.modality} trial needs {', '.join(_trackers_needed(trial))}")
        for what, arr in (("position", tr.position), ("angles", tr.angles)):
            arr = np.asarray(arr, dtype=float)
            if arr.shape != (n, 3):
                raise LogFormatError(f"{where}: {name} tracker {what} has shape {arr.shape}, expected ({n}, 3)")
            bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
            if bad.size:
                raise LogFormatError(f"{where}: {name} tracker {what} is not finite at sample {int(bad[0])}")
    hand = np.asarray(trial.hand, dtype=float)
    if hand.shape != (n, 3) or not np.all(np.isfinite(hand)):
        raise LogFormatError(f"{where}: hand position must be finite, shape ({n}, 3)")
    if trial.modality != "AB":
        if trial.elbow_angle is None:
            raise LogFormatError(f"{where}: {trial.modality} trial without qE; the prosthetic elbow comes from qE")
        qE = np.asarray(trial.elbow_angle, dtype=float)
        if qE.shape != (n,) or not np.all(np.isfinite(qE)):
            raise LogFormatError(f"{where}: qE must be finite, one per sample")


def model_for(subject: Subject, trial: Trial, prosthesis: Prosthesis = VRPROEP_ELBOW) -> ArmModel:
    """:func:`~toolkit.recordings.reconstruction_model.reconstruction_model` on the arm the trial
    used (``trial.side``, which the reader takes from the subject: :meth:`Subject.trial_side`);
    ``LogFormatError`` when the subject did this modality with the other arm. AB trials get
    :data:`~toolkit.arm.prosthesis.HUMAN_ELBOW`."""
    if not isinstance(subject, Subject):
        raise SynergyInputError(f"subject: expected a toolkit Subject, got {type(subject).__name__}")
    side = trial.side
    expected = subject.trial_side(trial.modality)
    if side != expected:
        raise LogFormatError(f"{_where(trial)}: the trial is a {side}-arm log, but subject {subject.name!r} did "
                             f"{trial.modality} trials with the {expected} arm (lefty, type in userInfo.json)")
    if side != subject.side:
        from dataclasses import replace
        subject = replace(subject, side=side)
    return reconstruction_model(subject, HUMAN_ELBOW if trial.modality == "AB" else prosthesis)


def min_samples(modality: str, hand_lag: int = HAND_LAG) -> int:
    """The fewest samples :func:`reconstruct` can calibrate a ``modality`` trial from: the logged
    hand at sample ``k`` is paired with the arm pose of sample ``k - hand_lag``, and the hand
    registration of a prosthetic trial (:func:`~toolkit.recordings.tracker_calibration.register_hand`:
    9 unknowns, 3 equations per pair and 3 from the shoulder centre) needs 2 such pairs; an AB
    trial's calibration needs 1."""
    return int(hand_lag) + (1 if modality == "AB" else 2)


def reconstruct(trial: Trial, subject: Subject, prosthesis: Prosthesis = VRPROEP_ELBOW,
                model: ArmModel | None = None, calibration_samples: int = 6, smoothing: float = 1e-4,
                max_iterations: int = 2, tol: float = 1e-9, hand_lag: int = HAND_LAG) -> Reconstruction:
    """Reconstruct ``trial`` on ``subject``'s model (``model``: default :func:`model_for`), see the
    module docstring. ``smoothing``: weight (1/rad) of the pull towards the previous sample's
    angles; ``tol``: step size (rad) that ends a sample's iterations; ``hand_lag`` (samples, >= 0):
    the logged hand at sample ``k`` is compared with the arm pose of sample ``k - hand_lag`` and
    the elbow of sample ``k`` (:data:`HAND_LAG`; 0 for simulated trials).

    ``LogFormatError`` naming the trial for a log without the needed trackers (C7, acromion,
    upper arm; AB also the forearm), without ``qE`` (prosthetic), with non-finite values, or
    shorter than :func:`min_samples` (the file, its sample count and the minimum).
    """
    if not isinstance(trial, Trial):
        raise SynergyInputError(f"trial: expected a toolkit Trial, got {type(trial).__name__}")
    _check_trial(trial)
    if isinstance(hand_lag, bool) or not isinstance(hand_lag, (int, np.integer)) or hand_lag < 0:
        raise SynergyInputError(f"hand_lag: {hand_lag!r} is not accepted; expected an integer >= 0 (samples)")
    need = min_samples(trial.modality, int(hand_lag))
    if trial.n < need:
        raise LogFormatError(f"{_where(trial)}: the log is too short: {trial.n} sample(s); reconstructing a "
                             f"{trial.modality} trial needs at least {need} (hand lag {int(hand_lag)} + "
                             f"{need - int(hand_lag)} for the arm calibration)")
    arm = model if model is not None else model_for(subject, trial, prosthesis)
    names = _trackers_needed(trial)
    prob = TrackerProblem(arm, trial, names)
    n, nq = trial.n, arm.nq
    elbow = int(arm.idx_q("prosthesis")[0])
    trunk = arm.idx_q("trunk")
    pelvis = [j for j in PELVIS_JOINTS if j in arm.joint_names]
    body = np.concatenate([arm.idx_q(pelvis), trunk]).astype(int) if pelvis else trunk
    shoulder = arm.idx_q("shoulder")
    prosthetic = trial.modality != "AB"
    q_e = -np.asarray(trial.elbow_angle, dtype=float) if prosthetic else None

    # 1. trunk calibration at sample 0, trunk upright.
    q0 = np.zeros(nq)
    q0[elbow] = q_e[0] if q_e is not None else 0.5 * math.pi
    pin.framesForwardKinematics(prob.model, prob.data, q0)
    oMa = prob.data.oMf[prob.fid["acromion"]]
    base = prob.pos_L["acromion"][0] - oMa.translation
    offsets: dict[str, pin.SE3] = {}
    for k in ("acromion", "c7"):
        oMf = prob.data.oMf[prob.fid[k]]
        p_W = prob.pos_L[k][0] - base
        offsets[k] = pin.SE3(oMf.rotation.T @ prob.rot_L[k][0], oMf.rotation.T @ (p_W - oMf.translation))

    # 2. arm calibration with the logged hand.
    lag = int(hand_lag)
    m = max(1, min(int(calibration_samples), n - lag))
    cal = np.unique(np.linspace(0, n - 1 - lag, m).round().astype(int))
    pos_W = {k: prob.pos_L[k] - base for k in names}
    hand_W = prob.hand_L - base
    q_trunk = trunk_angles(prob, offsets, pos_W, cal, body, q0)
    if prosthetic:
        offsets.update(register_hand(prob, arm, q0, elbow, shoulder, q_e, pos_W, hand_W, lag))
        free = shoulder
    else:
        free = np.concatenate([shoulder, [elbow]])
        offsets.update(calibrate_arm(prob, cal, q_trunk, q0, free, elbow, q_e, pos_W, hand_W,
                                      ("upper_arm", "forearm"), arm, lag, body, offsets))

    if pelvis:
        q0 = recalibrate_trunk(prob, offsets, pos_W, q0, arm.idx_q(pelvis), free,
                                ("upper_arm", "forearm") if not prosthetic else ("upper_arm",))
        q_trunk[0] = q0

    # 3. per-sample IK.
    q, iters = _solve_all(prob, offsets, pos_W, q0, q_trunk[0], cal[0] if cal.size else 0, body, free, elbow,
                          q_e, smoothing, max_iterations, tol, names)
    pos_res, rot_res, hand_res = _residuals(prob, offsets, pos_W, q, hand_W, names, lag, elbow, prosthetic)
    return Reconstruction(trial=trial, model=arm, t=np.asarray(trial.t, dtype=float).copy(), q=q, base=base,
                          offsets=offsets, position_residual=pos_res, orientation_residual=rot_res,
                          hand_residual=hand_res, calibration=cal, iterations=iters)


def _solve_all(prob: TrackerProblem, offsets, pos_W, q0, q_trunk0, k_start, trunk, free, elbow, q_e, smoothing,
               max_iterations, tol, names):
    model, data = prob.model, prob.data
    n = prob.hand_L.shape[0]
    var = np.concatenate([trunk, free])
    nv = len(var)
    q = np.zeros((n, q0.shape[0]))
    iters = np.zeros(n, dtype=int)
    fids = [prob.fid[k] for k in names]
    offs = [offsets[k] for k in names]
    wps = [prob.wp[k] for k in names]
    wrs = [prob.wr[k] for k in names]
    P = [pos_W[k] for k in names]
    Rm = [prob.rot_L[k] for k in names]
    rows = 6 * len(names)
    J = np.empty((rows, nv))
    r = np.empty(rows)
    mu = float(smoothing) ** 2
    lam = 1e-10
    reg = (mu + lam) * np.eye(nv)
    sel = slice(int(var[0]), int(var[-1]) + 1) if np.all(np.diff(var) == 1) else var  # a view when contiguous
    R_off = [o.rotation.copy() for o in offs]
    t_off = [o.translation.copy() for o in offs]
    cur = q0.copy()
    cur[trunk] = q_trunk0[trunk]
    skew, log3, Jlog3, getJ = pin.skew, pin.log3, pin.Jlog3, pin.getFrameJacobian
    arm = prob.arm
    Rv = [arm.rotation(f) for f in fids]  # read-only views into the data of the last update
    pv = [arm.position(f) for f in fids]
    for k in range(n):
        if q_e is not None:
            cur[elbow] = q_e[k]
        prev = cur[var].copy()
        if k >= 2:  # constant-velocity prediction: most samples then converge in one or two steps
            cur[var] = 2.0 * q[k - 1, var] - q[k - 2, var]
        budget = max_iterations * (4 if k == 0 else 1)
        for it in range(budget):  # noqa: B007 - it counts the iterations below
            arm.update(cur)
            for j, fid in enumerate(fids):
                R_f = Rv[j]
                J6 = getJ(model, data, fid, _LWA)
                arm_ = R_f @ t_off[j]
                Jv = J6[3:, sel]
                J[6 * j: 6 * j + 3] = wps[j] * (J6[:3, sel] - skew(arm_) @ Jv)
                r[6 * j: 6 * j + 3] = wps[j] * (pv[j] + arm_ - P[j][k])
                E = R_f @ R_off[j] @ Rm[j][k].T
                J[6 * j + 3: 6 * j + 6] = wrs[j] * (Jlog3(E) @ E.T @ Jv)
                r[6 * j + 3: 6 * j + 6] = wrs[j] * log3(E)
            g = J.T @ r
            g += mu * (cur[var] - prev)
            dq = np.linalg.solve(J.T @ J + reg, g)
            cur[var] -= dq
            if abs(dq).max() < tol:
                break
        iters[k] = it + 1
        q[k] = cur
    return q, iters


def _residuals(prob: TrackerProblem, offsets, pos_W, q, hand_W, names, lag=0, elbow=None, prosthetic=False):
    n = q.shape[0]
    pos = {k: np.empty(n) for k in names}
    rot = {k: np.empty(n) for k in names}
    hand = np.empty(n)
    p_hand = offsets["hand"].translation if "hand" in offsets else np.zeros(3)
    for i in range(n):
        pin.framesForwardKinematics(prob.model, prob.data, q[i])
        for k in names:
            oMt = prob.data.oMf[prob.fid[k]] * offsets[k]
            pos[k][i] = np.linalg.norm(oMt.translation - pos_W[k][i])
            rot[k][i] = np.linalg.norm(pin.log3(oMt.rotation @ prob.rot_L[k][i].T))
    for i in range(n):
        qk = q[max(i - lag, 0)]
        if lag and prosthetic:
            qk = qk.copy()
            qk[elbow] = q[i, elbow]
        pin.framesForwardKinematics(prob.model, prob.data, qk)
        hand[i] = np.linalg.norm(prob.data.oMf[prob.hid].act(p_hand) - hand_W[i])
    return pos, rot, hand


def reconstruction_from_q(trial: Trial, model: ArmModel, q, base=None,
                          offsets: Mapping[str, pin.SE3] | None = None) -> Reconstruction:
    """A :class:`Reconstruction` from known joint angles ``q`` (N, nq) (simulations, tests): residuals
    are computed against ``trial``'s trackers with ``offsets`` (default identity) and ``base``
    (default zero)."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape != (trial.n, model.nq) or not np.all(np.isfinite(q)):
        raise SynergyInputError(f"q: expected finite angles of shape ({trial.n}, {model.nq}), got {q.shape}")
    names = tuple(k for k in _trackers_needed(trial) if k in trial.trackers)
    offs = {k: pin.SE3.Identity() for k in names} | dict(offsets or {})
    base = np.zeros(3) if base is None else np.asarray(base, dtype=float)
    prob = TrackerProblem(model, trial, names)
    pos_W = {k: prob.pos_L[k] - base for k in names}
    pos, rot, hand = _residuals(prob, offs, pos_W, q, prob.hand_L - base, names)
    return Reconstruction(trial=trial, model=model, t=np.asarray(trial.t, dtype=float).copy(), q=q.copy(),
                          base=base, offsets=offs, position_residual=pos, orientation_residual=rot,
                          hand_residual=hand)

"""Reconstruction of a recorded trial: joint trajectories ``q(t)`` of the subject's ``ArmModel``
from the motion trackers, by per-sample weighted inverse kinematics on Pinocchio.

Model. The subject's model (:func:`reconstruction_model`) on the trial's arm, its base carried by
three pelvis translations (:data:`PELVIS_JOINTS`): standing subjects shift their hips, and the
platform's arm followed the upper-arm tracker wherever the shoulder went. The shoulder girdle
(:mod:`toolkit.arm.girdle`) is held at zero: the trunk is rigid, the shoulder fixed to it (what the
girdle does is in the acromion tracker's residual below, and fitted by :mod:`planners.girdle`).

Frames. The log world is Unity's left-handed frame (y up, the subject faces -x, +z is the
subject's right); ``M = diag(-1, 1, 1)`` maps it to a right-handed copy ``L`` (x forward, y up,
z right) in which the model's standing frame ``W`` is placed by a pure translation ``base``
(``p_L = p_W + base``; the subject is taken to face -x of the log, as the platform's data README
states, so any start yaw shows up as trunk and shoulder angles).

Tracker orientation. The log's angles are Unity Euler angles, ``a = 270deg - eulerX``,
``b = 90deg - eulerY``, ``g = 180deg - eulerZ``; Unity composes ``R = R_y(eulerY) R_x(eulerX)
R_z(eulerZ)`` (log axes), which is ``M R M`` in ``L`` (:func:`tracker_rotation`,
:func:`tracker_angles`). Checked on S1: the tracker angular velocities ``aDot, bDot, gDot`` are
the body rates about the tracker's z, y, x axes of that rotation (correlation >= 0.95), and the
logged prosthetic hand, in the upper-arm tracker's frame, is a circle about the elbow axis
parametrised by ``qE`` to 1.0 mm RMS (with the tracker pose :data:`HAND_LAG` samples earlier).
The planners' simulated logs (``planners.log_frame.to_log``) write *other* angles (segment
elevations) and carry the column ``simulated`` (:data:`toolkit.protocol.SIMULATED`), which makes
the reconstruction refuse them; the tests reconstruct simulated motion with the orientation
channels replaced by :func:`tracker_angles` of tracker poses and that column dropped.

Calibration from the trial itself (tracker-to-segment offsets are constant per trial):

1. Base. At the first sample the trunk is taken upright (trunk and pelvis joints 0): ``base``
   puts the model's ``acromion`` frame on the acromion (``SH``) tracker, provisionally.
2. Arm, prosthetic trials (:func:`_register_hand`): the upper-arm tracker's pose in the
   ``upper_arm`` frame and the logged hand's point in the ``hand`` frame are registered to the
   logged hand in the tracker's frame, which depends on the elbow (``qE``) only, over up to
   :data:`REGISTRATION_SAMPLES` samples; the one turn about the elbow axis this leaves free is
   fixed by the model's shoulder centre at the first sample. The logged hand is not the model's
   grasp point: on S1 the platform logged a point about 0.27 m from the elbow axis, against
   ``l_l = forearm + hand/2 = 0.31 m`` that its synergy used; the synergies and the
   counterfactual measure the grasp point. AB trials (:func:`_calibrate_arm`): a joint
   least-squares over ``calibration_samples`` samples fits the upper-arm and forearm trackers'
   poses, the trunk, shoulder and elbow angles there and the logged (tracked) hand, whose point
   is taken on the forearm's line.
3. Trunk trackers (:func:`_recalibrate_trunk`): at the first sample, trunk upright, the pelvis
   translation and arm angles that place the arm trackers exactly are solved, and the C7
   (``UB``) and acromion trackers' offsets (position and rotation) are taken there.
4. Every sample: Gauss-Newton (Levenberg-Marquardt damped) on the weighted residuals of all
   trackers (:data:`SIGMA_POSITION`, :data:`SIGMA_ORIENTATION`: the upper-arm tracker is trusted,
   the trunk trackers on skin over moving bone much less), warm-started by a constant-velocity
   prediction from the previous samples, with a weak pull towards the previous sample
   (``smoothing``). The elbow is the logged ``qE`` (``q_e = -qE``) on prosthetic trials and a
   free joint, measured by the forearm tracker, on AB trials.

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
from scipy.optimize import least_squares

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.protocol import SIMULATED
from toolkit.recordings.trial import Trial

MIRROR = np.array([-1.0, 1.0, 1.0])
"""Axis signs of the log world -> right-handed ``L`` map (module docstring)."""
TRACKER_FRAMES = {"c7": "c7", "acromion": "acromion", "upper_arm": "upper_arm", "forearm": "forearm"}
"""Model frame each tracker is attached to."""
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
HAND_LAG = 2
"""Samples by which the logged hand trails the logged tracker poses: on S1's TS logs the hand in
the upper-arm tracker's frame is a circle about the elbow axis to 1.0 mm RMS with the tracker
pose 2 samples earlier, 4.9 mm with the same sample (the avatar runs on older tracker data)."""
_M3 = np.diag(MIRROR)
_LWA = pin.LOCAL_WORLD_ALIGNED


def _rot(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((a.shape[0], 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[:, axis, axis] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, i, j] = -s
    R[:, j, i] = s
    return R


def tracker_rotation(angles) -> np.ndarray:
    """Tracker rotations (N, 3, 3) in the right-handed log frame ``L`` from the log's angles
    ``a, b, g`` (N, 3) rad (module docstring)."""
    ang = np.asarray(angles, dtype=float).reshape(-1, 3)
    ex, ey, ez = 1.5 * math.pi - ang[:, 0], 0.5 * math.pi - ang[:, 1], math.pi - ang[:, 2]
    R_log = _rot(1, ey) @ _rot(0, ex) @ _rot(2, ez)
    return _M3 @ R_log @ _M3


def tracker_angles(R, like=None) -> np.ndarray:
    """Inverse of :func:`tracker_rotation`: log angles ``a, b, g`` (N, 3) rad of rotations (N, 3, 3)
    in ``L``, unwrapped in time; with ``like`` (N, 3) each channel is shifted by a multiple of
    2 pi to lie within pi of ``like``'s first sample (the log's unwrapped channels)."""
    R_log = _M3 @ np.asarray(R, dtype=float).reshape(-1, 3, 3) @ _M3
    ex = np.arcsin(np.clip(-R_log[:, 1, 2], -1.0, 1.0))
    ey = np.arctan2(R_log[:, 0, 2], R_log[:, 2, 2])
    ez = np.arctan2(R_log[:, 1, 0], R_log[:, 1, 1])
    out = np.unwrap(np.stack([1.5 * math.pi - ex, 0.5 * math.pi - ey, math.pi - ez], axis=1), axis=0)
    if like is not None:
        ref = np.asarray(like, dtype=float).reshape(-1, 3)[0]
        out += 2.0 * math.pi * np.round((ref - out[0]) / (2.0 * math.pi))
    return out


def body_rates(R, dt: float) -> np.ndarray:
    """Angular velocity (N, 3) rad/s in the log's tracker channels ``aDot, bDot, gDot`` from
    rotations (N, 3, 3) in ``L``: body rates about the Unity tracker axes z, y, x, forward
    differences (the last sample repeats the one before)."""
    R_log = _M3 @ np.asarray(R, dtype=float) @ _M3
    n = R_log.shape[0]
    w = np.zeros((n, 3))
    if n > 1:
        rel = np.swapaxes(R_log[:-1], 1, 2) @ R_log[1:]  # R_k^T R_{k+1}: one step, body axes
        theta = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
        vee = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], 1)
        sin = np.sin(theta)
        scale = np.where(theta > 1e-8, theta / (2.0 * np.where(sin > 1e-12, sin, 1.0)), 0.5)  # log map
        w[:-1] = vee * scale[:, None] / dt
        w[-1] = w[-2]
    return w[:, ::-1].copy()


@dataclass
class Reconstruction:
    """Joint trajectories of ``model`` for one trial, and how well they explain the log.

    ``t`` (N,) s; ``q`` (N, nq) rad in ``model.joint_names`` order; ``base`` (3,) m: the model's
    world origin in ``L`` (module docstring); ``offsets[tracker]``: the tracker's placement in
    its model frame (:data:`TRACKER_FRAMES`); ``position_residual[tracker]`` (N,) m and
    ``orientation_residual[tracker]`` (N,) rad; ``hand_residual`` (N,) m: reconstructed hand vs
    the logged hand; ``calibration`` sample indices that used the logged hand; ``iterations``
    Gauss-Newton iterations per sample.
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


PELVIS_JOINTS = ("pelvis_x", "pelvis_y", "pelvis_z")
"""Prismatic joints (m, standing-frame axes) that carry the model's base in the reconstruction:
standing subjects shift their hips and bend their knees when they reach, and the platform's arm
followed the upper-arm tracker wherever the shoulder went."""
PELVIS_RANGE = 1.0
"""Pelvis translation range (m, each axis)."""


def _with_pelvis(text: str) -> str:
    """URDF ``text`` with the root link ``base`` carried by :data:`PELVIS_JOINTS` from a new root."""
    head, sep, tail = text.partition('  <link name="base"/>')
    if not sep:
        raise SynergyInputError("model: the toolkit URDF's root link 'base' was not found")
    lines = ['  <link name="floor"/>']
    parent = "floor"
    for name, axis in zip(PELVIS_JOINTS, ("1 0 0", "0 1 0", "0 0 1"), strict=True):
        child = "base" if name == PELVIS_JOINTS[-1] else f"{name}_link"
        lines += [f'  <joint name="{name}" type="prismatic">', f'    <parent link="{parent}"/>',
                  f'    <child link="{child}"/>', '    <origin xyz="0 0 0" rpy="0 0 0"/>',
                  f'    <axis xyz="{axis}"/>',
                  f'    <limit lower="{-PELVIS_RANGE:g}" upper="{PELVIS_RANGE:g}" velocity="10" effort="1000"/>',
                  "  </joint>"]
        if child != "base":
            lines.append(f'  <link name="{child}"/>')
        parent = child
    return head + "\n".join(lines) + "\n" + sep + tail


def reconstruction_model(subject: Subject, prosthesis: Prosthesis = VRPROEP_ELBOW) -> ArmModel:
    """``subject``'s model with ``prosthesis`` on ``subject.side``, its base carried by
    :data:`PELVIS_JOINTS` (in no joint group: they move {R} and the hand together, so the
    synergies ignore them)."""
    from toolkit.arm import urdf as _urdf
    from toolkit.arm.joints import default_groups
    text = _with_pelvis(_urdf.build_urdf(subject, prosthesis))
    model = ArmModel._load(text, source=f"subject {subject.name!r} (reconstruction)")
    return ArmModel(model, default_groups(list(model.names)[1:]), subject=subject, prosthesis=prosthesis,
                    urdf=text)


HUMAN_ELBOW = Prosthesis(elbow_min=0.0, elbow_max=math.radians(150.0), elbow_velocity_limit=10.0,
                         name="human-elbow")
"""The elbow of AB reconstructions: 0..150 deg (AAOS flexion)."""


def model_for(subject: Subject, trial: Trial, prosthesis: Prosthesis = VRPROEP_ELBOW) -> ArmModel:
    """:func:`reconstruction_model` on the arm the trial used (``trial.side``, which the reader takes
    from the subject: :meth:`Subject.trial_side`); ``LogFormatError`` when the subject did this
    modality with the other arm. AB trials get :data:`HUMAN_ELBOW`."""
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


class _Problem:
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


def min_samples(modality: str, hand_lag: int = HAND_LAG) -> int:
    """The fewest samples :func:`reconstruct` can calibrate a ``modality`` trial from: the logged
    hand at sample ``k`` is paired with the arm pose of sample ``k - hand_lag``, and the hand
    registration of a prosthetic trial (:func:`_register_hand`: 9 unknowns, 3 equations per
    pair and 3 from the shoulder centre) needs 2 such pairs; an AB trial's calibration needs 1."""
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
    prob = _Problem(arm, trial, names)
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
    q0[elbow] = q_e[0] if prosthetic else 0.5 * math.pi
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
    q_trunk = _trunk_only(prob, offsets, pos_W, cal, body, q0)
    if prosthetic:
        offsets.update(_register_hand(prob, arm, q0, elbow, shoulder, q_e, pos_W, hand_W, lag))
        free = shoulder
    else:
        free = np.concatenate([shoulder, [elbow]])
        offsets.update(_calibrate_arm(prob, cal, q_trunk, q0, free, elbow, q_e, pos_W, hand_W,
                                      ("upper_arm", "forearm"), arm, lag, body, offsets))

    if pelvis:
        q0 = _recalibrate_trunk(prob, offsets, pos_W, q0, arm.idx_q(pelvis), free,
                                ("upper_arm", "forearm") if not prosthetic else ("upper_arm",))
        q_trunk[0] = q0

    # 3. per-sample IK.
    q, iters = _solve_all(prob, offsets, pos_W, q0, q_trunk[0], cal[0] if cal.size else 0, body, free, elbow,
                          q_e, smoothing, max_iterations, tol, names)
    pos_res, rot_res, hand_res = _residuals(prob, offsets, pos_W, q, hand_W, names, lag, elbow, prosthetic)
    return Reconstruction(trial=trial, model=arm, t=np.asarray(trial.t, dtype=float).copy(), q=q, base=base,
                          offsets=offsets, position_residual=pos_res, orientation_residual=rot_res,
                          hand_residual=hand_res, calibration=cal, iterations=iters)


def _point_rows(data, fid: int, off: pin.SE3, J6: np.ndarray):
    """Placement of a tracker on frame ``fid`` and its Jacobian rows (linear (3, nv), angular (3, nv))."""
    oMf = data.oMf[fid]
    oMt = oMf * off
    r = oMt.translation - oMf.translation
    Jl = J6[:3] - pin.skew(r) @ J6[3:]
    return oMt, Jl, J6[3:]


def _trunk_only(prob: _Problem, offsets, pos_W, samples, trunk, q0) -> np.ndarray:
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


def _recalibrate_trunk(prob: _Problem, offsets, pos_W, q0, pelvis, free, arm_trackers) -> np.ndarray:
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


def _register_hand(prob: _Problem, arm, q0, elbow, shoulder, q_e, pos_W, hand_W, lag) -> dict[str, pin.SE3]:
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


def _calibrate_arm(prob: _Problem, cal, q_trunk, q0, free, elbow, q_e, pos_W, hand_W, arm_trackers, arm, lag,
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


def _solve_all(prob: _Problem, offsets, pos_W, q0, q_trunk0, k_start, trunk, free, elbow, q_e, smoothing,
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


def _residuals(prob: _Problem, offsets, pos_W, q, hand_W, names, lag=0, elbow=None, prosthetic=False):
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
    prob = _Problem(model, trial, names)
    pos_W = {k: prob.pos_L[k] - base for k in names}
    pos, rot, hand = _residuals(prob, offs, pos_W, q, prob.hand_L - base, names)
    return Reconstruction(trial=trial, model=model, t=np.asarray(trial.t, dtype=float).copy(), q=q.copy(),
                          base=base, offsets=offs, position_residual=pos, orientation_residual=rot,
                          hand_residual=hand)

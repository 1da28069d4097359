"""A simulated reach as a VRProEP-like trial: the standing -> log-frame map and :func:`motion_to_trial`.

Simulated trials are :class:`toolkit.recordings.trial.Trial` objects in the **log world frame** of the
recorded data, so one reader/metrics pipeline handles both. The VRProEP world is Unity's, which is
*left-handed*: y up, the subject faces -x, and the subject's right is +z (in S1's logs the right
acromion tracker is at larger z than C7, and the Close target, +0.12 m to the right in the table,
at larger z than Far). The map from the standing frame (right-handed: x forward, y up, z right)
is therefore the reflection of the forward axis, not a rotation::

    p_log = (-x, y, z) + LOG_ORIGIN

(a proper rotation about y, (x, y, z) -> (-x, y, -z), would put a right arm on the subject's
left). ``LOG_ORIGIN`` is zero: the standing frame's origin (floor below the hip) sits at the log
origin; metrics only use differences.

Simulated columns, per sample (``dt = 1/90 s``, ``t`` from 0 at the start of the reach, which
stands for the grasp at Start; the log runs 0.3 s past the release as on the platform):

- ``hand``: model frame ``hand`` (grasp point); ``c7``, ``acromion`` trackers: model frames
  ``c7``, ``acromion``; ``upper_arm`` tracker: 60 % of the way from the shoulder joint centre to
  the elbow; ``forearm`` tracker (AB only): half-way from elbow to grasp point.
- Tracker angles ``a, b, g`` (rad, unwrapped) are *not* Unity Euler angles (the trackers'
  mounting is unknown); they are chosen so the platform's conventions hold: for each arm
  segment with direction ``u`` (proximal to distal, standing frame) ``g = atan2(u_y, u_x) - pi/2``
  (so that ``q_s = gUA + pi/2`` is the upper arm's elevation in the sagittal plane, -pi/2
  hanging), ``a = atan2(u_z, -u_y)`` (elevation in the frontal plane, 0 hanging) and ``b`` the
  segment's rotation about its own axis relative to the standing frame, unwrapped. Trunk
  trackers (C7, acromion) carry the trunk joint angles ``(lateral bend, rotation, -flexion)``.
- Tracker angular velocity (rad/s, tracker frame): the segment's angular velocity in its own
  link frame ``omega = (wx, wy, wz)``, logged as ``(-wz, wx, wy)``, so that ``aDotUA`` is minus
  the rotation rate about the elbow axis: ``aDotUA = -d(gUA)/dt`` for sagittal motion, as the
  platform's logs show.
- ``hand_orientation``: roll-pitch-yaw (as ``pinocchio.rpy.matrixToRpy``) of the hand frame in the standing
  frame, wrapped to [0, 2 pi) (the log's 0..360 deg range); not Unity's Euler angles either.
- Extra columns: ``simulated`` (1.0, :data:`toolkit.protocol.SIMULATED`, on every simulated log: the
  reconstruction refuses it, as the angles above are not Unity Euler angles) and, on prosthetic
  trials, the clearance figures (:data:`CLEARANCE_COLUMNS`).
- ``qE = -q_e``, ``qDotE = -qd_e`` (log sign: negative = flexion); ``enable`` is the
  interface's own state delayed by one sample, as the platform logged it; ``emg`` (EP) the
  simulated processed sEMG, columns A (flexor) and B (extensor).
- A left arm (the model of a left-side subject, the z-mirror of the right one) is logged in the
  platform's left-arm convention: its motion mirrored back to the right arm (``z -> -z``,
  rotations ``M R M``), logged as above and mirrored with :meth:`toolkit.recordings.trial.Trial.mirrored`
  about the standing frame's mid-line (``z0 = 0``); positions are then those of the left model.
  A case-study subject (``Subject.is_case_study``) does the AB trials with the sound arm.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from planners.reach import DT, Motion, geometry
from toolkit.arm.model import ArmModel
from toolkit.protocol import SIMULATED
from toolkit.recordings.trial import Tracker, Trial

LOG_ORIGIN = np.zeros(3)
"""Standing-frame origin in the log world (m)."""
LOG_MIRROR = np.array([-1.0, 1.0, 1.0])
"""Axis signs of the standing -> log map (module docstring)."""
UPPER_ARM_TRACKER = 0.6
"""Upper-arm tracker position as a fraction of the way shoulder -> elbow."""
SESSION = 1


def to_log(p: ArrayLike) -> np.ndarray:
    """Standing-frame positions (..., 3) m -> VRProEP log world (module docstring)."""
    return np.asarray(p, dtype=float) * LOG_MIRROR + LOG_ORIGIN


def from_log(p: ArrayLike) -> np.ndarray:
    """Inverse of :func:`to_log`."""
    return (np.asarray(p, dtype=float) - LOG_ORIGIN) * LOG_MIRROR


def _unwrap(x: np.ndarray) -> np.ndarray:
    """``numpy.unwrap(x, axis=0)``, without its work when no step reaches pi (no turn to undo)."""
    if np.all(np.abs(np.diff(x, axis=0)) < math.pi):
        return x
    return np.unwrap(x, axis=0)


def _segment_angles(u: np.ndarray, rot: np.ndarray, g_offset: float = 0.0) -> np.ndarray:
    """(N, 3) angles a, b, g of a segment with direction u (N, 3) and link rotations (N, 3, 3).

    ``g_offset`` shifts g: the real AB logs put the forearm tracker's g half a turn from the
    upper arm's (the elbow angle is ``gE - gUA - pi`` there), so the forearm passes ``pi``.
    """
    g = np.arctan2(u[:, 1], u[:, 0]) - math.pi / 2 + g_offset
    a = np.arctan2(u[:, 2], -u[:, 1])
    # Rotation about the segment axis: angle of the link's x axis about -y (its long axis).
    b = np.arctan2(-rot[:, 2, 0], rot[:, 0, 0])
    return _unwrap(np.stack([a, b, g], axis=1))


def _angular_velocity(rot: np.ndarray, dt: float) -> np.ndarray:
    """(N, 3) angular velocity in the link frame from rotations (N, 3, 3), logged as (-wz, wx, wy)."""
    w = np.zeros((rot.shape[0], 3))
    if rot.shape[0] > 1:
        rel = np.swapaxes(rot[:-1], 1, 2) @ rot[1:]  # R_k^T R_{k+1}: rotation over one step, link frame
        cos = np.clip((rel[:, 0, 0] + rel[:, 1, 1] + rel[:, 2, 2] - 1.0) / 2.0, -1.0, 1.0)
        theta = np.arccos(cos)
        vee = np.stack(
            [rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], 1
        )
        sin = np.sin(theta)
        scale = np.where(
            theta > 1e-8, theta / (2.0 * np.where(sin > 1e-12, sin, 1.0)), 0.5
        )  # log map, steps << pi
        w[1:] = vee * scale[:, None] / dt
        w[0] = w[1]
    return np.stack([-w[:, 2], w[:, 0], w[:, 1]], axis=1)


def _log_tracker(position: np.ndarray, angles: np.ndarray, omega: np.ndarray) -> Tracker:
    return Tracker(position=to_log(position), angles=angles, angular_velocity=omega)


CLEARANCE_COLUMNS = ("min_clearance", "hand_enters_body")
"""Trial.extra columns of a simulated prosthetic trial: its minimum clearance (m) and 1.0 when
the hand entered the body (constant over the trial)."""


def motion_to_trial(
    arm: ArmModel, motion: Motion, subject: str = "", iteration: int = 0, session: int = SESSION
) -> Trial:
    """The :class:`~toolkit.recordings.trial.Trial` (log world frame, log conventions; module docstring) of a simulated
    ``motion`` of the model ``arm``."""
    q, dt = motion.q, float(motion.t[1] - motion.t[0]) if motion.t.shape[0] > 1 else DT
    g = geometry(arm)
    placed = arm.placements(q, ("shoulder", "elbow", "hand", "c7", "acromion"))
    left = arm.subject is not None and arm.subject.side == "left"
    if left:  # the right arm's motion; logged, then mirrored into the left-arm convention
        m = np.diag([1.0, 1.0, -1.0])
        placed = {f: (p * (1.0, 1.0, -1.0), m @ r @ m) for f, (p, r) in placed.items()}
    frames = {f: p for f, (p, _) in placed.items()}
    rots = {f: r for f, (_, r) in placed.items()}
    sh, el, hd = frames["shoulder"], frames["elbow"], frames["hand"]
    trunk_angles = np.stack([q[:, g.trunk[1]], q[:, g.trunk[2]], -q[:, g.trunk[0]]], axis=1)
    trunk_omega = _angular_velocity(rots["c7"], dt)
    ua_dir = el - sh
    trackers = {
        "upper_arm": _log_tracker(
            sh + UPPER_ARM_TRACKER * ua_dir,
            _segment_angles(ua_dir, rots["elbow"]),
            _angular_velocity(rots["elbow"], dt),
        ),
        "acromion": _log_tracker(frames["acromion"], trunk_angles, trunk_omega),
        "c7": _log_tracker(frames["c7"], trunk_angles, trunk_omega),
    }
    prosthetic = motion.modality != "AB"
    if not prosthetic:
        trackers["forearm"] = _log_tracker(
            0.5 * (el + hd), _segment_angles(hd - el, rots["hand"], math.pi), _angular_velocity(rots["hand"], dt)
        )
    rh = rots["hand"]  # roll-pitch-yaw of R = Rz(yaw) Ry(pitch) Rx(roll), as pinocchio.rpy
    orient = np.stack(
        [
            np.arctan2(rh[:, 2, 1], rh[:, 2, 2]),
            np.arctan2(-rh[:, 2, 0], np.hypot(rh[:, 0, 0], rh[:, 1, 0])),
            np.arctan2(rh[:, 1, 0], rh[:, 0, 0]),
        ],
        axis=1,
    ) % (2 * math.pi)
    q_e = q[:, g.elbow]
    enable = None
    if prosthetic:
        state = np.asarray(motion.enable, dtype=bool)
        enable = np.concatenate([[state[0]], state[:-1]])  # logged one step late
    # Per-trial clearance figures (with_clearance), as constant columns so they survive the log.
    extra = {k: np.full(q.shape[0], float(motion.info[k])) for k in CLEARANCE_COLUMNS if k in motion.info}
    extra[SIMULATED] = np.ones(q.shape[0])  # the marker that keeps it from the reconstruction
    trial = Trial(
        extra=extra,
        modality=motion.modality,
        target=motion.target_name,
        t=np.asarray(motion.t, dtype=float).copy(),
        hand=to_log(hd),
        hand_orientation=orient,
        trackers=trackers,
        elbow_angle=-q_e if prosthetic else None,
        elbow_velocity=-np.gradient(q_e, dt) if prosthetic else None,
        emg=None if motion.emg is None else np.asarray(motion.emg, dtype=float),
        enable=enable,
        subject=subject,
        session=session,
        iteration=iteration,
    )
    return trial.mirrored(z0=LOG_ORIGIN[2]) if left else trial


__all__ = ["CLEARANCE_COLUMNS", "from_log", "motion_to_trial", "to_log"]

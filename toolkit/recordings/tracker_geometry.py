"""Tracker geometry: the log world's frame and the trackers' orientation channels.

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
parametrised by ``qE`` to 1.0 mm RMS (with the tracker pose
:data:`~toolkit.recordings.reconstruct.HAND_LAG` samples earlier).

:data:`TRACKER_FRAMES` names the model frame each tracker is attached to.
"""

from __future__ import annotations

import math

import numpy as np

MIRROR = np.array([-1.0, 1.0, 1.0])
"""Axis signs of the log world -> right-handed ``L`` map (module docstring)."""
TRACKER_FRAMES = {"c7": "c7", "acromion": "acromion", "upper_arm": "upper_arm", "forearm": "forearm"}
"""Model frame each tracker is attached to."""
_M3 = np.diag(MIRROR)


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

"""The paper's closed form in the direction-of-motion frame {D} (method steps C and D).

Planar 2-link arm in the x-y plane of {D}: ``q_s`` upper-arm angle from ``x_D``, ``q_e`` elbow
angle (0 straight, positive flexion in the same rotational sense), ``l_u`` upper arm, ``l_l``
elbow to grasp point (m). Hand position ``x = l_u C_s + l_l C_se``, ``y = l_u S_s + l_l S_se``.
Keeping the hand on the line (``dy/dt = 0``) gives

    qd_e = -(l_u C_s + l_l C_se) / (l_l C_se) * qd_s

Degeneracies (``tests/test_planar.py``):

- ``l_l cos(q_s + q_e) = 0`` (forearm perpendicular to the line) is the singularity *of this
  formula*: elbow motion then moves the hand along the line only and cannot cancel the
  perpendicular velocity. The paper's ``q_s + q_e = n pi`` is not it: there the forearm is
  parallel to the line, ``C_se = +-1`` and the formula is regular. The command is limited to
  ``+-qd_max`` near this posture and the result says so (``limited``).
- ``det J = l_u l_l sin q_e = 0`` (arm straight or folded) makes the Jacobian singular (no hand
  velocity along the upper arm), but the closed form stays finite there
  (``qd_e = -(l_u + l_l)/l_l qd_s`` at ``q_e = 0``); the elbow's position range keeps the arm
  away from it (the paper's 5..140 deg).

Nothing is clamped silently: every limited command carries ``limited = True``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from toolkit.errors import SynergyInputError


class ElbowVelocity(NamedTuple):
    """Elbow velocity command (rad/s, positive flexion) and whether it was limited to ``qd_max``."""

    qd_e: float
    limited: bool


def planar_jacobian(q_s, q_e, l_u: float, l_l: float) -> np.ndarray:
    """Jacobian ``d(x, y)/d(q_s, q_e)`` of the hand in {D} (m/rad), shape ``(..., 2, 2)`` for
    array angles (broadcast), ``(2, 2)`` for scalars."""
    q_s = np.asarray(q_s, dtype=float)
    q_e = np.asarray(q_e, dtype=float)
    se = q_s + q_e
    s_s, c_s, s_se, c_se = np.sin(q_s), np.cos(q_s), np.sin(se), np.cos(se)
    J = np.empty((*se.shape, 2, 2))
    J[..., 0, 0] = -l_u * s_s - l_l * s_se
    J[..., 0, 1] = -l_l * s_se
    J[..., 1, 0] = l_u * c_s + l_l * c_se
    J[..., 1, 1] = l_l * c_se
    return J


def hand_position(q_s, q_e, l_u: float, l_l: float) -> np.ndarray:
    """Hand (grasp point) position ``(..., 2)`` in {D} (m)."""
    q_s = np.asarray(q_s, dtype=float)
    se = q_s + np.asarray(q_e, dtype=float)
    return np.stack((l_u * np.cos(q_s) + l_l * np.cos(se), l_u * np.sin(q_s) + l_l * np.sin(se)), axis=-1)


def elbow_velocity_scalar(q_s: float, q_e: float, qd_s: float, l_u: float, l_l: float,
                          qd_max: float) -> ElbowVelocity:
    """Closed-form ``qd_e`` for one sample, plain floats (the control-loop path; inputs are not
    validated). ``|qd_e| <= qd_max``; ``limited`` when the exact value exceeds it, including at
    ``l_l C_se = 0`` (sign taken as for ``C_se -> 0+``). ``qd_s = 0`` always gives 0."""
    c_se = math.cos(q_s + q_e)
    num = -(l_u * math.cos(q_s) + l_l * c_se) * qd_s
    den = l_l * c_se
    # Compare |num| with qd_max |den| before dividing: no division by (near) zero.
    if abs(num) <= qd_max * abs(den) and den != 0.0:
        return ElbowVelocity(num / den, False)
    if num == 0.0:  # num = 0 and den = 0: no shoulder motion or hand at the shoulder's foot
        return ElbowVelocity(0.0, False)
    return ElbowVelocity(math.copysign(qd_max, num) * (-1.0 if den < 0.0 else 1.0), True)


def elbow_velocity(q_s, q_e, qd_s, l_u: float, l_l: float, qd_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised closed form: ``(qd_e, limited)`` arrays broadcast from ``q_s, q_e, qd_s`` (rad,
    rad/s); same rule as :func:`elbow_velocity_scalar`. Non-finite input raises
    ``SynergyInputError``."""
    try:
        q_s, q_e, qd_s = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (q_s, q_e, qd_s)))
    except ValueError as exc:
        raise SynergyInputError(f"q_s, q_e, qd_s: shapes do not broadcast ({exc})") from None
    if not (l_u > 0 and l_l > 0 and qd_max > 0):
        raise SynergyInputError(f"l_u, l_l, qd_max must be positive, got {l_u!r}, {l_l!r}, {qd_max!r}")
    shape = q_s.shape
    q_s, q_e, qd_s = q_s.reshape(-1), q_e.reshape(-1), qd_s.reshape(-1)
    se = q_s + q_e
    if not (np.isfinite(se).all() and np.isfinite(qd_s).all()):
        for name, arr in (("q_s", q_s), ("q_e", q_e), ("qd_s", qd_s)):
            if not np.isfinite(arr).all():
                raise SynergyInputError(f"{name}: non-finite value(s); the synergy needs finite angles and rates")
    den = np.cos(se, out=se)
    den *= l_l  # l_l C_se
    num = np.cos(q_s)
    num *= l_u
    num += den
    num *= qd_s
    np.negative(num, out=num)  # -(l_u C_s + l_l C_se) qd_s
    ok = np.abs(num) <= qd_max * np.abs(den)
    ok &= den != 0.0
    qd_e = np.divide(num, den, out=np.zeros(num.shape), where=ok)
    limited = ~ok
    limited &= num != 0.0
    if limited.any():
        # Sign of the diverging exact value; den = 0 counts as 0+.
        qd_e[limited] = np.copysign(qd_max, np.where(den < 0.0, -num, num))[limited]
    return qd_e.reshape(shape), limited.reshape(shape)


def jacobian_determinant(q_e, l_u: float, l_l: float) -> np.ndarray:
    """``det J = l_u l_l sin q_e`` (m^2): zero when the arm is straight or folded."""
    return l_u * l_l * np.sin(np.asarray(q_e, dtype=float))

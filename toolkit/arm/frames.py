"""The direction-of-motion frame {D} (method step A) and the rotation ``R_D_R`` (step B).

``R_D_R`` is the 3x3 rotation taking {R} coordinates to {D} coordinates: ``v_D = R_D_R @ v_R``.
Its rows are the {D} axes written in {R}: ``x_D`` along the shoulder->hand vector, ``z_D`` normal
to the shoulder-elbow-hand plane (``r_SE x x_D`` normalised), ``y_D = z_D x x_D``. The axes
construction (:func:`direction_frame`) is the source of truth.

The paper's Y-X-Z Euler route (:func:`paper_euler_angles`, :func:`paper_rotation`), checked
against it (``tests/test_frames.py``):

- Read as an orientation, ``R_y(alpha) R_x(beta) R_z(gamma)`` with standard active rotations is
  ``R_D_R.T`` (columns = {D} axes); :func:`yxz_angles` is its exact inverse (``atan2``), valid
  everywhere except gimbal lock (``|z_D . y_R| = 1``).
- The paper's formulas taken literally reproduce ``R_D_R`` (or its transpose, with active or
  passive rotations, in either composition order) on **no** open set of rotations: only at
  isolated ones such as ``R_D_R = R_y(+-pi/4)``. Per angle:
  ``gamma = atan(x_D.y / x_D.x)`` is right when ``alpha = beta = 0`` (reach in the sagittal
  plane, the VR platform's case) and the reach points forward (``x_D.x > 0``); backwards the
  single-argument atan is off by pi (quadrant loss). ``beta = atan(z_D.y / z_D.z)`` is the
  *negative* of the rotation about x when ``alpha = 0`` (active/passive sign). ``alpha =
  atan(x_D.x / x_D.z)`` measures the heading of ``x_D`` from ``z_R`` (Unity's z-forward yaw
  formula), the complement of the rotation about y: for every reach in the sagittal plane its
  denominator is zero and it gives +-pi/2 instead of 0, so the composed rotation is wrong exactly
  in the platform's case. The toolkit therefore builds ``R_D_R`` from the axes.
"""

from __future__ import annotations

import math

import numpy as np

from toolkit.errors import FrameError

MIN_LENGTH = 1e-9
"""Shortest accepted shoulder->hand / shoulder->elbow vector, m."""
STRAIGHT_ARM_TOL = 1e-6
"""Straight-arm threshold: the plane is undefined when ``|r_SE x x_D| <= STRAIGHT_ARM_TOL * |r_SE|``,
i.e. when the sine of the angle between the upper arm and the reach line is below 1e-6 (0.2 arcsec)."""


def _vec3(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise FrameError(f"{name}: expected a 3-vector in {{R}} (m), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise FrameError(f"{name}: non-finite component in {v.tolist()}")
    return v


def direction_frame(p_SH, r_SE) -> np.ndarray:
    """``R_D_R`` (3x3, rows ``x_D, y_D, z_D`` in {R}) from the shoulder->hand vector ``p_SH`` and the
    shoulder->elbow vector ``r_SE``, both in {R} (m).

    Raises ``FrameError`` for a zero-length vector or a straight arm (``r_SE`` parallel to ``x_D``
    within ``STRAIGHT_ARM_TOL``): the shoulder-elbow-hand plane is then undefined.
    """
    p = _vec3("p_SH", p_SH)
    r = _vec3("r_SE", r_SE)
    n_p = math.sqrt(float(p @ p))
    if n_p < MIN_LENGTH:
        raise FrameError(f"p_SH: shoulder->hand vector has length {n_p:g} m; x_D needs at least {MIN_LENGTH:g} m")
    n_r = math.sqrt(float(r @ r))
    if n_r < MIN_LENGTH:
        raise FrameError(f"r_SE: shoulder->elbow vector has length {n_r:g} m; needs at least {MIN_LENGTH:g} m")
    x = p / n_p
    c = np.cross(r, x)
    n_c = math.sqrt(float(c @ c))
    if n_c <= STRAIGHT_ARM_TOL * n_r:
        raise FrameError(
            f"straight arm: r_SE is parallel to the reach line (sin of the angle {n_c / n_r:.3g} <= "
            f"{STRAIGHT_ARM_TOL:g}); the shoulder-elbow-hand plane and z_D are undefined"
        )
    z = c / n_c
    y = np.cross(z, x)
    return np.vstack((x, y, z))


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _atan_ratio(name: str, num: float, den: float) -> float:
    """Single-argument ``atan(num / den)`` as printed; a zero denominator gives +-pi/2."""
    if den == 0.0:
        if num == 0.0:
            raise FrameError(f"paper formula {name}: 0/0, the angle is undefined for this frame")
        return math.copysign(math.pi / 2, num)
    return math.atan(num / den)


def _check_rotation(R_D_R) -> np.ndarray:
    R = np.asarray(R_D_R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise FrameError(f"R_D_R: expected a finite 3x3 rotation, got shape {R.shape}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise FrameError("R_D_R: not a proper rotation (R R^T != I or det < 0)")
    return R


def paper_euler_angles(R_D_R) -> tuple[float, float, float]:
    """The paper's ``(alpha, beta, gamma)`` (rad) exactly as printed, from the {D} axes (rows of
    ``R_D_R``): ``alpha = atan(x_D.x/x_D.z)``, ``beta = atan(z_D.y/z_D.z)``,
    ``gamma = atan(x_D.y/x_D.x)``. Kept for comparison only; see the module docstring for where
    it is wrong."""
    R = _check_rotation(R_D_R)
    x, z = R[0], R[2]
    return (_atan_ratio("alpha", x[0], x[2]), _atan_ratio("beta", z[1], z[2]),
            _atan_ratio("gamma", x[1], x[0]))


def paper_rotation(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``R_y(alpha) R_x(beta) R_z(gamma)`` with standard (active) elementary rotations, as printed."""
    return _ry(alpha) @ _rx(beta) @ _rz(gamma)


def yxz_angles(R_D_R) -> tuple[float, float, float]:
    """Exact Y-X-Z angles (rad) with ``R_D_R.T = R_y(alpha) R_x(beta) R_z(gamma)`` (the orientation
    of {D} in {R}): ``alpha = atan2(z_D.x, z_D.z)``, ``beta = asin(-z_D.y)``,
    ``gamma = atan2(x_D.y, y_D.y)``. ``FrameError`` at gimbal lock (``|z_D.y| > 1 - 1e-12``)."""
    R = _check_rotation(R_D_R)
    x, y, z = R
    if abs(z[1]) > 1.0 - 1e-12:
        raise FrameError(f"gimbal lock: z_D.y = {z[1]:.12g}, alpha and gamma are not separable")
    return math.atan2(z[0], z[2]), math.asin(-z[1]), math.atan2(x[1], y[1])


def planar_angles(R_D_R, r_SE, r_EH) -> tuple[float, float]:
    """``(q_s, q_e)`` (rad) in the x-y plane of {D}: ``q_s`` the angle of the upper arm from
    ``x_D`` (positive about ``z_D``), ``q_e`` the elbow angle (0 straight, positive flexion in the
    same sense), wrapped to (-pi, pi]. ``r_SE`` shoulder->elbow, ``r_EH`` elbow->hand, in {R} (m).
    With ``z_D = r_SE x x_D`` the upper arm lies below the line (``q_s < 0``) and a flexed elbow
    gives ``q_e > 0``. ``FrameError`` for a vector shorter than ``MIN_LENGTH`` (no direction, no angle)."""
    R = _check_rotation(R_D_R)
    u = R @ _vec3("r_SE", r_SE)
    f = R @ _vec3("r_EH", r_EH)
    for name, v, what in (("r_SE", u, "shoulder->elbow"), ("r_EH", f, "elbow->hand")):
        n = math.sqrt(float(v @ v))
        if n < MIN_LENGTH:
            raise FrameError(f"{name}: {what} vector has length {n:g} m; an angle needs at least {MIN_LENGTH:g} m")
    q_s = math.atan2(u[1], u[0])
    q_e = math.atan2(f[1], f[0]) - q_s
    q_e = (q_e + math.pi) % (2.0 * math.pi) - math.pi
    if q_e == -math.pi:
        q_e = math.pi
    return q_s, q_e

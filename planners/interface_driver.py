"""The simulated user's side of the interface protocol: the planar measurement of the arm
(:class:`PlaneMeasure`), the driver that turns each sample's kinematics into a
:class:`~toolkit.synergy.interfaces.Measurement`, presses the button and returns the elbow reference
(:class:`InterfaceDriver`), and the upper-arm tracker's gyro reading (:func:`tracker_gyro`).

What is measured, and how it stands for the platform's trackers, is in :mod:`planners.users`.
"""

from __future__ import annotations

import math

import numpy as np

from planners.reach import geometry
from toolkit.arm.model import ArmModel
from toolkit.synergy.interfaces import EMGProportional, JointSpaceSynergy, Measurement


def unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v @ v))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (numpy.cross costs ~40 us per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class PlaneMeasure:
    """Planar measurement of the arm for the interfaces (:mod:`planners.users`): the plane of elbow
    motion frozen in {R} at :meth:`freeze` (``e1``, ``e2``, normal ``n``; None before), and the
    angles in it."""

    def __init__(self, arm: ArmModel) -> None:
        self.arm, self.g = arm, geometry(arm)
        self._ids = tuple(arm.frame_id(f) for f in ("shoulder", "elbow", "hand"))
        self.e1: np.ndarray | None = None
        self.e2: np.ndarray | None = None
        self.n: np.ndarray | None = None

    def elbow_axis(self) -> np.ndarray:
        """Elbow axis (world), from the elbow joint's frame (revolute axis in its own frame)."""
        return self.arm.axis(self.g.elbow)

    def freeze(self) -> None:
        """Fix the plane in {R} from the current kinematics (``arm.update`` called)."""
        r_r = self.arm.rotation("shoulder")
        n = r_r.T @ self.elbow_axis()
        e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if float(e1 @ e1) < 0.01:
            e1 = np.array([0.0, 1.0, 0.0]) - n[1] * n
        self.n, self.e1 = n, unit(e1)
        self.e2 = cross3(n, self.e1)

    def angles(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``q_s`` (rad), the upper-arm direction and the shoulder->hand vector in {R} (m), in the
        frozen plane (:meth:`freeze` first)."""
        arm, (i_s, i_e, i_h), e1, e2 = self.arm, self._ids, self.e1, self.e2
        assert e1 is not None and e2 is not None, "PlaneMeasure.angles before freeze"
        r_r, p_s = arm.rotation(i_s), arm.position(i_s)
        a = (arm.position(i_e) - p_s).dot(r_r)  # R^T (p_e - p_s)
        h = (arm.position(i_h) - p_s).dot(r_r)
        return math.atan2(a.dot(e2), a.dot(e1)), a, h


class InterfaceDriver:
    """The user's side of the interface protocol: builds each sample's measurement from the
    kinematics (``arm.update`` already called, or a ``jacobian_pass`` that placed the shoulder,
    elbow and hand frames, except on a step that freezes the plane, which reads the elbow axis;
    for a ``JointSpaceSynergy`` or ``EMGProportional``, which read no angle of the arm, ``q_s`` is
    0 and the arm is not read), presses the button
    (one-sample rising edge, the interface toggles), and returns the elbow reference (rad,
    flexion positive). ``reads_arm``: whether :meth:`step` reads the kinematics; samples that only
    feed the driver take its :meth:`update`, which skips the pass when it does not.

    ``fixed_plane``: freeze the measurement plane at each switch-on (TS) instead of taking the
    current plane of the arm every sample (JS, EP; they only use its angular velocity).
    ``sagittal``: feed ``q_s`` as the platform measured it, the upper arm's angle in the world's
    sagittal plane (``atan2(u_y, u_x)``, the log's ``gUA + pi/2``) whatever the arm's plane (the
    caller then passes the tracker's gyro reading as ``qd_s``, :func:`tracker_gyro`)."""

    def __init__(self, arm: ArmModel, iface, fixed_plane: bool = False, sagittal: bool = False) -> None:
        self.arm, self.iface, self.fixed_plane, self.sagittal = arm, iface, fixed_plane, sagittal
        self.g = geometry(arm)
        self.meas = PlaneMeasure(arm)
        self.enabled = False
        self._press = False
        # (the exact classes: a subclass may read more of the measurement)
        self.reads_arm = sagittal or fixed_plane or type(iface) not in (JointSpaceSynergy, EMGProportional)

    def update(self, q: np.ndarray) -> None:
        """The forward pass at ``q`` that :meth:`step` reads, if it reads the arm (else none)."""
        if self.reads_arm:
            self.arm.update(q)

    def press(self) -> None:
        self._press = True

    def step(self, q: np.ndarray, qd_s: float, emg: tuple[float, float] | None = None) -> float:
        """One sample: the measurement at ``q`` (joint positions, rad), the shoulder rate ``qd_s``
        (rad/s) and sEMG A/B (``emg``, EP), with the button if :meth:`press` came since the last
        step; returns the interface's elbow reference (rad)."""
        button, self._press = self._press, False
        if button and not self.enabled and self.fixed_plane:
            self.meas.freeze()
        arm, (i_s, i_e, _) = self.arm, self.meas._ids
        if self.sagittal:
            ex, ey, _ = arm.position(i_e).tolist()
            sx, sy, _ = arm.position(i_s).tolist()
            q_s = math.atan2(ey - sy, ex - sx)
        elif self.fixed_plane:
            if self.meas.n is None:
                self.meas.freeze()
            q_s = self.meas.angles()[0]
        elif not self.reads_arm:  # JS and EP do not read q_s
            q_s = 0.0
        else:  # another interface: the sagittal angle in {R}, as the platform measured it
            ex, ey, ez = arm.position(i_e).tolist()
            sx, sy, sz = arm.position(i_s).tolist()
            (r00, r01, _), (r10, r11, _), (r20, r21, _) = arm.rotation(i_s).tolist()
            dx, dy, dz = ex - sx, ey - sy, ez - sz  # R^T (p_e - p_s), its x and y
            q_s = math.atan2(dx * r01 + dy * r11 + dz * r21, dx * r00 + dy * r10 + dz * r20)
        iface = self.iface
        if emg is None:
            ref = iface.step(Measurement(button, q_s, qd_s, float(q[self.g.elbow])))
        else:
            ref = iface.step(Measurement(button, q_s, qd_s, float(q[self.g.elbow]), float(emg[0]), float(emg[1])))
        self.enabled = bool(iface.enabled)
        return ref


def tracker_gyro(arm: ArmModel, qd: np.ndarray) -> float:
    """What the upper-arm tracker's gyro gave the platform as ``qd_s`` (rad/s): the upper arm's
    world angular velocity (trunk and shoulder joints) about the upper-arm link's z axis (the
    elbow axis), ``-aDotUA`` of the simulated log (:func:`planners.log_frame.motion_to_trial`),
    at the last ``arm.update``."""
    omega = arm.jacobian("elbow")[3:].dot(qd)  # (ndarray.dot: the same product as @, at half its cost)
    # About the elbow joint's axis (the upper-arm link's z on a right arm, its mirror on a left
    # one: the platform mirrored a left arm's shoulder inputs).
    return float(omega.dot(arm.axis(geometry(arm).elbow)))


__all__ = ["InterfaceDriver", "PlaneMeasure", "cross3", "tracker_gyro", "unit"]

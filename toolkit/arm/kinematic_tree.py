"""The joint tree of a Pinocchio model as numpy tables, evaluated for every sample of a trajectory
at once: the world placements of frames and the world directions of joint axes along ``q``
(N, nq), the same recursion as Pinocchio's ``forwardKinematics`` (revolute joints).

:class:`KinematicTree` backs :meth:`ArmModel.placements <toolkit.arm.model.ArmModel.placements>`
and :meth:`ArmModel.joint_axes <toolkit.arm.model.ArmModel.joint_axes>`; :func:`joint_axis` reads
a revolute joint's axis for any kinematics built from a Pinocchio model (CasADi ones too).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pinocchio as pin

from toolkit.errors import ModelError, SynergyInputError

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def joint_axis(joint: pin.JointModel, name: str = "") -> np.ndarray:
    """Axis (3,) of a Pinocchio revolute joint model in its own frame; ``ModelError`` otherwise."""
    kind = joint.shortname()
    if kind in _AXES:
        return np.array(_AXES[kind])
    if kind == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, dtype=float)
    raise ModelError(f"joint {name!r}: type {kind} is not supported (revolute joints only)")


def _along(cols: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R v`` (3, n) for rotations given as columns ``cols`` (3, 3, n) and a fixed ``v`` (3,)
    (the zero components skipped)."""
    out = None
    for c in range(3):
        if v[c] != 0.0:
            out = cols[c] * v[c] if out is None else out + cols[c] * v[c]
    return np.zeros(cols.shape[1:]) if out is None else out


def _turned(cols: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``R m`` as columns (3, 3, n) for rotations given as columns ``cols`` and a fixed ``m`` (3, 3)."""
    return np.stack([_along(cols, m[:, c]) for c in range(3)])


class KinematicTree:
    """The tree of ``model`` (single-DOF joints, nq == nv): per joint its parent, fixed placement
    and axis; per frame its parent joint and fixed placement."""

    def __init__(self, model: pin.Model) -> None:
        self.nq = model.nq
        self.axis_local = np.zeros((model.nq, 3))
        """Axis (3,) of the joint at each q index, in the joint's own frame (NaN: not revolute)."""
        self.not_revolute: list[str] = []
        for jid in range(1, model.njoints):
            try:
                self.axis_local[model.joints[jid].idx_q] = joint_axis(model.joints[jid], model.names[jid])
            except ModelError:
                self.axis_local[model.joints[jid].idx_q] = np.nan
                self.not_revolute.append(model.names[jid])
        self.axis_local.flags.writeable = False
        # Per joint: its parent, fixed placement (rotation None when the identity), q index and
        # axis: (k, sign, None) when it is the frame axis k, else (-1, 0, skew of the axis).
        self._joints: list[tuple[int, np.ndarray | None, np.ndarray, int, int, float, np.ndarray | None]] = []
        for jid in range(1, model.njoints):
            m, i = model.jointPlacements[jid], model.joints[jid].idx_q
            axis = self.axis_local[i]
            k = int(np.argmax(np.abs(axis))) if np.count_nonzero(axis) == 1 and abs(axis).max() == 1.0 else -1
            sign, skew = (float(axis[k]), None) if k >= 0 else (0.0, pin.skew(axis))
            rot = None if np.array_equal(m.rotation, np.eye(3)) else m.rotation.copy()
            self._joints.append((model.parents[jid], rot, m.translation.copy(), i, k, sign, skew))
        # Per frame: its parent joint and fixed placement (rotation None when the identity).
        self._frames: list[tuple[int, np.ndarray, np.ndarray | None]] = []
        for fr in model.frames:
            m = fr.placement
            self._frames.append((fr.parentJoint, m.translation.copy(),
                                 None if np.array_equal(m.rotation, np.eye(3)) else m.rotation.copy()))

    def placements(self, q: np.ndarray, frames: Sequence[str],
                   frame_id: Callable[[str], int]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World positions (N, 3) m and rotations (N, 3, 3) of ``frames`` (ids from ``frame_id``)
        along a trajectory ``q`` (N, nq)."""
        rot, pos = self._columns(q, "placements")
        out = {}
        for f in frames:
            j, trans, turn = self._frames[frame_id(f)]
            r = rot[j] if turn is None else _turned(rot[j], turn)
            out[f] = ((pos[j] + _along(rot[j], trans)).T.copy(), r.transpose(2, 1, 0).copy())
        return out

    def joint_axes(self, q: np.ndarray, idx: Iterable[int]) -> np.ndarray:
        """World directions (N, 3, len(idx)) of the axes of the joints at q indices ``idx`` along a
        trajectory ``q`` (N, nq)."""
        rot, _ = self._columns(q, "axes")
        joint = {i: jid for jid, (_, _, _, i, _, _, _) in enumerate(self._joints, start=1)}
        axes = np.stack([_along(rot[joint[int(i)]], self.axis_local[int(i)]) for i in idx])  # (len, 3, N)
        return np.ascontiguousarray(axes.transpose(2, 1, 0))

    def _columns(self, q: np.ndarray, what: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """World rotations and positions of every joint (by joint id) along ``q`` (N, nq), as
        columns: ``rot[j][c]`` the (3, N) column c, ``pos[j]`` (3, N), so that every numpy
        operation runs on contiguous rows of N samples. ``what`` names the caller in errors."""
        if self.not_revolute:
            raise ModelError(f"joints {', '.join(self.not_revolute)}: trajectory {what} support revolute "
                             f"joints only")
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise SynergyInputError(f"q: expected shape (N, {self.nq}), got {q.shape}")
        n, qt = q.shape[0], np.ascontiguousarray(q.T)
        cos, sin = np.cos(qt), np.sin(qt)
        rot = [np.repeat(np.eye(3)[:, :, None], n, axis=2)]
        pos = [np.zeros((3, n))]
        for par, m_rot, m_trans, i, k, sign, skew in self._joints:
            base = rot[par] if m_rot is None else _turned(rot[par], m_rot)
            c, sn = cos[i], sin[i]
            r = np.empty((3, 3, n))
            if skew is None:  # about the frame axis k (sign s): two columns turn, base @ R_k(s q)
                if sign < 0:
                    sn = -sn
                a, b = (k + 1) % 3, (k + 2) % 3
                r[k] = base[k]
                r[a] = base[a] * c + base[b] * sn
                r[b] = base[b] * c - base[a] * sn
            else:  # Rodrigues about the unit axis: base @ (I + sin K + (1 - cos) K^2)
                turn = np.eye(3)[:, :, None] + skew[:, :, None] * sn + (skew @ skew)[:, :, None] * (1.0 - c)
                for col in range(3):
                    r[col] = base[0] * turn[0, col] + base[1] * turn[1, col] + base[2] * turn[2, col]
            rot.append(r)
            pos.append(pos[par] + _along(rot[par], m_trans))
        return rot, pos

"""The joints of an arm model by name: their q indices, the groups ``trunk``, ``shoulder`` and
``prosthesis``, the joint limits and the check of a configuration ``q``.

:class:`JointTable` is the base of :class:`~toolkit.arm.model.ArmModel`, which adds the frames
and the kinematics; :func:`default_groups` groups the toolkit's URDF joint names
(:mod:`toolkit.arm.urdf`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from toolkit.arm import urdf as _urdf
from toolkit.errors import ModelError, SynergyInputError

GROUPS = ("trunk", "shoulder", "prosthesis")
ANGLE_LIMIT = 2.0 * np.pi
"""Largest accepted ``|q|`` of a revolute joint (rad), in a configuration and in the interfaces'
measurements alike: a measured angle beyond one turn is a units or unwrapping error (degrees fed
as radians), not a posture."""
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def default_groups(joint_names: Sequence[str]) -> dict[str, list[str]]:
    """The groups of the toolkit's joint names among ``joint_names`` (those of :mod:`toolkit.arm.urdf`)."""
    return {
        "trunk": [j for j in joint_names if j in _urdf.TRUNK_JOINTS],
        "shoulder": [j for j in joint_names if j in _urdf.SHOULDER_JOINTS],
        "prosthesis": [j for j in joint_names if j in (_urdf.ELBOW_JOINT, _urdf.WRIST_JOINT)],
    }


class JointTable:
    """The joints of Pinocchio ``model`` (single-DOF only: nq == nv) with ``groups`` mapping
    ``trunk``/``shoulder``/``prosthesis`` to joint names (``shoulder`` and ``prosthesis`` each need
    one at least); position limits ``lower``/``upper`` (rad) and ``velocity_limit`` (rad/s) by q index."""

    def __init__(self, model: pin.Model, groups: Mapping[str, Sequence[str]]) -> None:
        if model.nq != model.nv:
            raise ModelError(f"model {model.name!r}: nq={model.nq} != nv={model.nv}; only 1-DOF joints are supported")
        self.model = model
        self.joint_names: list[str] = list(model.names)[1:]
        self._joint_q = {n: model.joints[model.getJointId(n)].idx_q for n in self.joint_names}
        unknown = set(groups) - set(GROUPS)
        if unknown:
            raise ModelError(f"groups: unknown group(s) {sorted(unknown)}; accepted: {', '.join(GROUPS)}")
        self.groups: dict[str, list[str]] = {}
        for g in GROUPS:
            names = list(groups.get(g, []))
            for n in names:
                if n not in self._joint_q:
                    raise ModelError(f"groups[{g!r}]: joint {n!r} is not in model {model.name!r} "
                                     f"(joints: {', '.join(self.joint_names)})")
            self.groups[g] = names
        if not self.groups["shoulder"] or not self.groups["prosthesis"]:
            raise ModelError("groups: 'shoulder' and 'prosthesis' each need at least one joint")
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        angles = [model.joints[model.getJointId(n)].idx_q for n in self.joint_names
                  if model.joints[model.getJointId(n)].shortname() in _REVOLUTE]
        self.angle_q = np.array(sorted(angles), dtype=int)
        """q indices of the revolute joints (angles, rad; the others are lengths)."""
        self.angle_q.flags.writeable = False
        self._group_q: dict[str, np.ndarray] = {}
        for g in GROUPS:
            idx = self.idx_q(g)
            idx.flags.writeable = False
            self._group_q[g] = idx

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def idx_q(self, joints: str | Iterable[str]) -> np.ndarray:
        """Indices in q (and v) of a group name or of a list of joint names, in q order (for a
        group name: a read-only array, shared)."""
        if isinstance(joints, str) and joints in getattr(self, "_group_q", ()):
            return self._group_q[joints]
        names = self.groups[joints] if isinstance(joints, str) and joints in self.groups else (
            [joints] if isinstance(joints, str) else list(joints))
        for n in names:
            if n not in self._joint_q:
                raise ModelError(f"joint {n!r} is not in model {self.model.name!r} "
                                 f"(joints: {', '.join(self.joint_names)})")
        return np.array(sorted(self._joint_q[n] for n in names), dtype=int)

    def neutral(self) -> np.ndarray:
        """Zero for every joint whose range contains zero, else its limit nearest zero (the
        paper's elbow, 5..140 deg, starts at 5 deg)."""
        return np.minimum(np.maximum(pin.neutral(self.model), self.lower), self.upper)

    def check_q(self, q) -> np.ndarray:
        """``q`` as a float array of shape (nq,), or :class:`SynergyInputError` (wrong shape, not
        numbers, non-finite, a revolute joint beyond +-:data:`ANGLE_LIMIT`)."""
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise SynergyInputError(f"q: expected {self.nq} joint angles (rad), got {q!r}") from None
        if q.shape != (self.nq,):
            raise SynergyInputError(f"q: expected shape ({self.nq},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise SynergyInputError(f"q: non-finite value for joint(s) {', '.join(bad)}")
        out = self.angle_q[np.abs(q[self.angle_q]) > ANGLE_LIMIT]
        if out.size:
            i = int(out[0])
            raise SynergyInputError(f"q: joint {self.joint_names[i]} at {q[i]:g} rad is outside the accepted range "
                                    f"[{-ANGLE_LIMIT:g}, {ANGLE_LIMIT:g}] rad (degrees given as radians?)")
        return q

    def within_limits(self, q, tol: float = 1e-12) -> bool:
        q = self.check_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits."""
        return rng.uniform(self.lower, self.upper)

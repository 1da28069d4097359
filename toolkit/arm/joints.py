"""The joints of an arm model by name: their q indices, the groups ``trunk``, ``girdle``,
``shoulder`` and ``prosthesis``, the joint limits and the check of a configuration ``q``.

:class:`JointTable` is the base of :class:`~toolkit.arm.model.ArmModel`, which adds the frames
and the kinematics; :func:`default_groups` groups the toolkit's URDF joint names
(:mod:`toolkit.arm.urdf`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from toolkit.arm import urdf as _urdf
from toolkit.arm.girdle import GIRDLE_JOINTS, LITERATURE, GirdleCoupling, glenohumeral_elevation
from toolkit.errors import ModelError, SynergyInputError

GROUPS = ("trunk", "girdle", "shoulder", "prosthesis")
"""Joint groups; ``girdle`` (the shoulder girdle, :mod:`toolkit.arm.girdle`) may be empty."""
ANGLE_LIMIT = 2.0 * np.pi
"""Largest accepted ``|q|`` of a revolute joint (rad), in a configuration and in the interfaces'
measurements alike: a measured angle beyond one turn is a units or unwrapping error (degrees fed
as radians), not a posture."""
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def default_groups(joint_names: Sequence[str]) -> dict[str, list[str]]:
    """The groups of the toolkit's joint names among ``joint_names`` (those of :mod:`toolkit.arm.urdf`)."""
    return {
        "trunk": [j for j in joint_names if j in _urdf.TRUNK_JOINTS],
        "girdle": [j for j in joint_names if j in GIRDLE_JOINTS],
        "shoulder": [j for j in joint_names if j in _urdf.SHOULDER_JOINTS],
        "prosthesis": [j for j in joint_names if j in (_urdf.ELBOW_JOINT, _urdf.WRIST_JOINT)],
    }


class JointTable:
    """The joints of Pinocchio ``model`` (single-DOF only: nq == nv) with ``groups`` mapping
    ``trunk``/``girdle``/``shoulder``/``prosthesis`` to joint names (``shoulder`` and ``prosthesis``
    each need one at least); position limits ``lower``/``upper`` (rad) and ``velocity_limit`` (rad/s)
    by q index.

    ``girdle``: the :class:`~toolkit.arm.girdle.GirdleCoupling` of the toolkit's girdle joints
    (when the ``girdle`` group holds them and the shoulder is the toolkit's; default
    :data:`~toolkit.arm.girdle.LITERATURE`); None for a model without them."""

    def __init__(self, model: pin.Model, groups: Mapping[str, Sequence[str]],
                 girdle: GirdleCoupling | None = None) -> None:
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
        # q indices (protraction, elevation, abduction, flexion) of a coupled girdle, else None.
        self.girdle_q: tuple[int, int, int, int] | None = None
        arm_joints = (*GIRDLE_JOINTS, _urdf.SHOULDER_JOINTS[1], _urdf.SHOULDER_JOINTS[2])
        if self.groups["girdle"] == list(GIRDLE_JOINTS) and all(n in self._joint_q for n in arm_joints):
            ip, ie, ia, i_f = (self._joint_q[n] for n in arm_joints)
            self.girdle_q = (ip, ie, ia, i_f)
        elif girdle is not None:
            raise ModelError(f"girdle: model {model.name!r} has no toolkit girdle ({', '.join(GIRDLE_JOINTS)} in "
                             f"group 'girdle' and {', '.join(arm_joints[2:])}) to couple")
        if girdle is not None and not isinstance(girdle, GirdleCoupling):
            raise ModelError(f"girdle: expected a toolkit GirdleCoupling, got {type(girdle).__name__}")
        self.girdle: GirdleCoupling | None = None if self.girdle_q is None else (girdle or LITERATURE)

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

    def girdle_angles(self, q) -> tuple[float, float, float]:
        """The coupled girdle's (protraction, elevation) rad for the shoulder angles of ``q`` and
        the glenohumeral elevation (rad) they follow (:mod:`toolkit.arm.girdle`); ``ModelError``
        for a model without a girdle."""
        if self.girdle_q is None or self.girdle is None:
            raise ModelError(f"model {self.model.name!r} has no shoulder girdle")
        _, _, ia, i_f = self.girdle_q
        e, _, _ = glenohumeral_elevation(float(q[ia]), float(q[i_f]))
        p, g = self.girdle.angles(e)
        return p, g, e

    def couple_girdle(self, q: np.ndarray) -> np.ndarray:
        """``q`` (nq,) with the girdle joints set from its shoulder angles by :attr:`girdle`, in
        place (returned); unchanged for a model without a girdle."""
        if self.girdle_q is not None:
            q[self.girdle_q[0]], q[self.girdle_q[1]], _ = self.girdle_angles(q)
        return q

    def girdle_slopes(self, q) -> tuple[float, float, float, float]:
        """Derivatives of the coupled girdle angles by the shoulder angles at ``q``:
        (d protraction / d abduction, d protraction / d flexion, d elevation / d abduction,
        d elevation / d flexion)."""
        if self.girdle_q is None or self.girdle is None:
            raise ModelError(f"model {self.model.name!r} has no shoulder girdle")
        _, _, ia, i_f = self.girdle_q
        e, de_a, de_f = glenohumeral_elevation(float(q[ia]), float(q[i_f]))
        sp, se = self.girdle.slopes(e)
        return sp * de_a, sp * de_f, se * de_a, se * de_f

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits."""
        return rng.uniform(self.lower, self.upper)

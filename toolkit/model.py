"""``ArmModel``: the Pinocchio model of a human-prosthetic arm, the only place that knows frame
and joint ids.

World frame: the model's root (for the toolkit's own URDF, the standing frame of
:mod:`toolkit.urdf`: x forward, y up, z right; gravity is set along -y). Jacobians are
6 x nv, rows 0:3 linear and 3:6 angular velocity; the ``reference`` argument says in which
frame they are expressed:

- ``"world"``: velocity of the frame origin in world axes (Pinocchio LOCAL_WORLD_ALIGNED);
- ``"local"``: spatial velocity in the frame's own axes (Pinocchio LOCAL);
- ``"shoulder"``: velocity of the frame *relative to* the reference frame {R} (the trunk-fixed
  ``shoulder`` frame), in {R} axes. Trunk joints move {R} and the frame together, so their
  columns are zero: the synergy's line is attached to the trunk.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from toolkit import urdf as _urdf
from toolkit.errors import ModelError, SynergyInputError
from toolkit.prosthesis import PAPER_ELBOW, Prosthesis
from toolkit.subject import DEFAULT_SUBJECT, Subject

GROUPS = ("trunk", "shoulder", "prosthesis")
ROLES = ("shoulder", "elbow", "hand")
REFERENCES = ("world", "local", "shoulder")


def _default_groups(joint_names: Sequence[str]) -> dict[str, list[str]]:
    return {
        "trunk": [j for j in joint_names if j in _urdf.TRUNK_JOINTS],
        "shoulder": [j for j in joint_names if j in _urdf.SHOULDER_JOINTS],
        "prosthesis": [j for j in joint_names if j in (_urdf.ELBOW_JOINT, _urdf.WRIST_JOINT)],
    }


class ArmModel:
    """Pinocchio ``Model`` (constant) and a preallocated ``Data`` (scratch), with the joint
    groups ``trunk``, ``shoulder`` and ``prosthesis`` and the frames ``shoulder`` ({R}),
    ``elbow`` and ``hand``.

    Build it with :meth:`from_subject` or :meth:`from_urdf`. Only single-DOF joints are
    supported (nq == nv), which covers revolute chains like the toolkit's and
    example-robot-data's ``human_description``.
    """

    def __init__(self, model: pin.Model, groups: Mapping[str, Sequence[str]],
                 frames: Mapping[str, str] | None = None, subject: Subject | None = None,
                 prosthesis: Prosthesis | None = None, urdf: str | None = None) -> None:
        if model.nq != model.nv:
            raise ModelError(f"model {model.name!r}: nq={model.nq} != nv={model.nv}; only 1-DOF joints are supported")
        self.model = model
        self.data = model.createData()
        self.subject = subject
        self.prosthesis = prosthesis
        self.urdf = urdf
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
        roles = {r: r for r in ROLES} | dict(frames or {})
        self.frame_names: dict[str, str] = {}
        for role in ROLES:
            self.frame_names[role] = roles[role]
            self._frame_id(roles[role])  # raises on unknown
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_subject(cls, subject: Subject = DEFAULT_SUBJECT, prosthesis: Prosthesis = PAPER_ELBOW) -> ArmModel:
        """Model of ``subject`` with ``prosthesis``, from :func:`toolkit.urdf.build_urdf`."""
        text = _urdf.build_urdf(subject, prosthesis)
        model = cls._load(text, source=f"subject {subject.name!r}")
        return cls(model, _default_groups(list(model.names)[1:]), subject=subject, prosthesis=prosthesis, urdf=text)

    @classmethod
    def from_urdf(cls, path: str | Path, groups: Mapping[str, Sequence[str]] | None = None,
                  frames: Mapping[str, str] | None = None) -> ArmModel:
        """Model from a URDF file, validated by :func:`toolkit.urdf.validate_urdf` first.

        ``groups`` maps ``trunk``/``shoulder``/``prosthesis`` to joint names (default: the
        toolkit's joint names); ``frames`` maps the roles ``shoulder`` ({R}), ``elbow`` and
        ``hand`` to frame names of the model (default: the same names). Geometry is not loaded.
        """
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ModelError(f"{path}: cannot read URDF ({exc.strerror})") from None
        model = cls._load(text, source=str(path))
        names = list(model.names)[1:]
        return cls(model, groups if groups is not None else _default_groups(names), frames=frames, urdf=text)

    @staticmethod
    def _load(text: str, source: str) -> pin.Model:
        _urdf.validate_urdf(text, source=source)
        try:
            model = pin.buildModelFromXML(text)
        except Exception as exc:  # Pinocchio raises plain ValueError/RuntimeError
            raise ModelError(f"{source}: Pinocchio could not build the model ({exc})") from None
        model.gravity.linear = np.array([0.0, -9.81, 0.0])  # y up
        return model

    # --- bookkeeping ------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def _frame_id(self, frame: str) -> int:
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            raise ModelError(f"frame {frame!r} is not in model {self.model.name!r}")
        return self.model.getFrameId(frame)

    def frame_id(self, frame: str) -> int:
        """Pinocchio id of a frame, given its name or role (``shoulder``/``elbow``/``hand``)."""
        return self._frame_id(self.frame_names.get(frame, frame))

    def idx_q(self, joints: str | Iterable[str]) -> np.ndarray:
        """Indices in q (and v) of a group name or of a list of joint names, in q order."""
        names = self.groups[joints] if isinstance(joints, str) and joints in self.groups else (
            [joints] if isinstance(joints, str) else list(joints))
        for n in names:
            if n not in self._joint_q:
                raise ModelError(f"joint {n!r} is not in model {self.model.name!r} "
                                 f"(joints: {', '.join(self.joint_names)})")
        return np.array(sorted(self._joint_q[n] for n in names), dtype=int)

    def supporting_joints(self, frame: str) -> np.ndarray:
        """Indices in v of the joints that move ``frame`` (name or role), root first."""
        joint = self.model.frames[self.frame_id(frame)].parentJoint
        return np.array([self.model.joints[j].idx_v for j in self.model.supports[joint][1:]], dtype=int)

    def neutral(self) -> np.ndarray:
        """Zero for every joint whose range contains zero, else its limit nearest zero (the
        paper's elbow, 5..140 deg, starts at 5 deg)."""
        return np.minimum(np.maximum(pin.neutral(self.model), self.lower), self.upper)

    def check_q(self, q) -> np.ndarray:
        """``q`` as a float array of shape (nq,), or :class:`SynergyInputError`."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise SynergyInputError(f"q: expected shape ({self.nq},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise SynergyInputError(f"q: non-finite value for joint(s) {', '.join(bad)}")
        return q

    def within_limits(self, q, tol: float = 1e-12) -> bool:
        q = self.check_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits."""
        return rng.uniform(self.lower, self.upper)

    # --- kinematics -------------------------------------------------------------------------
    def forward(self, q) -> None:
        """Run forward kinematics and frame placements for ``q`` into ``self.data``."""
        pin.framesForwardKinematics(self.model, self.data, self.check_q(q))

    def frame_placement(self, q, frame: str) -> pin.SE3:
        """World placement of ``frame`` (name or role)."""
        fid = self.frame_id(frame)
        self.forward(q)
        return pin.SE3(self.data.oMf[fid])

    def frame_position(self, q, frame: str) -> np.ndarray:
        """World position (3,) of ``frame``'s origin, m."""
        return self.frame_placement(q, frame).translation.copy()

    def hand_position(self, q) -> np.ndarray:
        """World position (3,) of the ``hand`` (grasp point), m."""
        return self.frame_position(q, "hand")

    def position_in_reference(self, q, frame: str) -> np.ndarray:
        """Position (3,) of ``frame`` relative to {R} (the ``shoulder`` frame), in {R} axes."""
        fid, rid = self.frame_id(frame), self.frame_id("shoulder")
        self.forward(q)
        o_r = self.data.oMf[rid]
        return o_r.rotation.T @ (self.data.oMf[fid].translation - o_r.translation)

    def frame_jacobian(self, q, frame: str, reference: str = "world") -> np.ndarray:
        """Jacobian (6, nv) of ``frame`` expressed as ``reference`` says (module docstring)."""
        if reference not in REFERENCES:
            raise ModelError(f"reference: {reference!r} is not one of {', '.join(REFERENCES)}")
        q = self.check_q(q)
        fid = self.frame_id(frame)
        if reference == "local":
            return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL)
        if reference == "world":
            return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        rid = self.frame_id("shoulder")
        # getFrameJacobian reads data.J, which only computeJointJacobians fills for every joint.
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        j_f = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        j_r = pin.getFrameJacobian(self.model, self.data, rid, pin.LOCAL_WORLD_ALIGNED)
        o_r, o_f = self.data.oMf[rid], self.data.oMf[fid]
        # Relative velocity of the point: v_f - v_r - w_r x (p_f - p_r), rotated into {R}.
        rel = np.empty_like(j_f)
        rel[:3] = j_f[:3] - j_r[:3] + pin.skew(o_f.translation - o_r.translation) @ j_r[3:]
        rel[3:] = j_f[3:] - j_r[3:]
        rot_t = o_r.rotation.T
        rel[:3] = rot_t @ rel[:3]
        rel[3:] = rot_t @ rel[3:]
        return rel

    def summary(self) -> str:
        """A few lines describing the model: joints with limits, segment lengths."""
        deg = 180.0 / np.pi
        lines = [f"model {self.model.name}: nq={self.nq}, {len(self.model.frames)} frames"]
        if self.subject is not None:
            s = self.subject
            lines.append(f"subject {s.name}: height {s.height:.3f} m, l_u {s.l_u:.4f} m, l_l {s.l_l:.4f} m, "
                         f"side {s.side}, body mass {s.body_mass:.1f} kg")
        for g in GROUPS:
            for n in self.groups[g]:
                i = self._joint_q[n]
                lines.append(f"  {g:<10} {n:<20} [{self.lower[i] * deg:7.1f}, {self.upper[i] * deg:7.1f}] deg, "
                             f"{self.velocity_limit[i]:.1f} rad/s")
        q0 = self.neutral()
        hand = self.hand_position(q0)
        lines.append(f"hand at neutral (world, m): [{hand[0]:.4f}, {hand[1]:.4f}, {hand[2]:.4f}]")
        return "\n".join(lines)

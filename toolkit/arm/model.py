"""``ArmModel``: the Pinocchio model of a human-prosthetic arm, the only place that knows frame
and joint ids.

World frame: the model's root (for the toolkit's own URDF, the standing frame of
:mod:`toolkit.arm.urdf`: x forward, y up, z right; gravity is set along -y). Jacobians are
6 x nv, rows 0:3 linear and 3:6 angular velocity; the ``reference`` argument says in which
frame they are expressed:

- ``"world"``: velocity of the frame origin in world axes (Pinocchio LOCAL_WORLD_ALIGNED);
- ``"local"``: spatial velocity in the frame's own axes (Pinocchio LOCAL);
- ``"shoulder"``: velocity of the frame *relative to* the reference frame {R} (the trunk-fixed
  ``shoulder`` frame), in {R} axes. Trunk joints move {R} and the frame together, so their
  columns are zero: the synergy's line is attached to the trunk.
"""

from __future__ import annotations

import math
import re
import sysconfig
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from toolkit.arm import urdf as _urdf
from toolkit.arm.prosthesis import PAPER_ELBOW, Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import ModelError, SynergyInputError
from toolkit.runtime import native_stderr

GROUPS = ("trunk", "shoulder", "prosthesis")
ROLES = ("shoulder", "elbow", "hand")
REFERENCES = ("world", "local", "shoulder")
GJK_TOLERANCE = 1e-9
"""Convergence tolerance (m) of coal's GJK in :meth:`ArmModel.clearance` (coal's default: 1e-6)."""
CLEARANCE_MARGIN = 1e-5
"""Distance (m) within which :meth:`ArmModel.min_clearance` treats a pair as the closest (well
above the computed distances' errors, ~1e-7 m for penetrating pairs), so that a pair is skipped
only where it is certain to be farther."""


_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def joint_axis(joint, name: str = "") -> np.ndarray:
    """Axis (3,) of a Pinocchio revolute joint model in its own frame; ``ModelError`` otherwise."""
    kind = joint.shortname()
    if kind in _AXES:
        return np.array(_AXES[kind])
    if kind == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, dtype=float)
    raise ModelError(f"joint {name!r}: type {kind} is not supported (revolute joints only)")


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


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
        self._fid: dict = {}  # frame name, role or id -> Pinocchio frame id (_init_kinematics)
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
        self._group_q = {g: _readonly(self.idx_q(g)) for g in GROUPS}
        self._init_kinematics()

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_subject(cls, subject: Subject = DEFAULT_SUBJECT, prosthesis: Prosthesis = PAPER_ELBOW) -> ArmModel:
        """Model of ``subject`` with ``prosthesis``, from :func:`toolkit.arm.urdf.build_urdf`."""
        text = _urdf.build_urdf(subject, prosthesis)
        model = cls._load(text, source=f"subject {subject.name!r}")
        return cls(model, _default_groups(list(model.names)[1:]), subject=subject, prosthesis=prosthesis, urdf=text)

    @classmethod
    def from_urdf(cls, path: str | Path, groups: Mapping[str, Sequence[str]] | None = None,
                  frames: Mapping[str, str] | None = None,
                  package_dirs: Sequence[str | Path] = ()) -> ArmModel:
        """Model from a URDF file, validated by :func:`toolkit.arm.urdf.validate_urdf` first.

        ``groups`` maps ``trunk``/``shoulder``/``prosthesis`` to joint names (default: the
        toolkit's joint names); ``frames`` maps the roles ``shoulder`` ({R}), ``elbow`` and
        ``hand`` to frame names of the model (default: the same names). Geometry is loaded on
        first use (:attr:`visual_model`), meshes resolved through ``package_dirs`` (geometry section).
        """
        path = Path(path)
        text = read_urdf(path)
        model = cls._load(text, source=str(path))
        names = list(model.names)[1:]
        arm = cls(model, groups if groups is not None else _default_groups(names), frames=frames, urdf=text)
        arm._geometry_source = GeometrySource(str(path), path.parent, tuple(package_dirs))
        return arm

    @staticmethod
    def _load(text: str, source: str) -> pin.Model:
        _urdf.validate_urdf(text, source=source)
        model = build_model(text, source)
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
        if type(frame) is str and frame in self._fid:  # names and roles, filled at construction
            return self._fid[frame]
        return self._frame_id(self.frame_names.get(frame, frame))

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
    # One forward pass per sample: ``update(q)`` fills ``self.data`` (joint placements, joint
    # Jacobians in the world frame, every frame placement); the readers below read that pass and
    # never recompute. The q-taking methods further down are the same pass plus a reader.
    # ``jacobian_pass`` is the one partial pass: one frame's chain, for per-sample loops;
    # ``relative_pass`` leaves ``self.data`` alone (a frame relative to another, on its own model).
    def _init_kinematics(self) -> None:
        model, data = self.model, self.data
        self.axis_local = np.zeros((model.nq, 3))
        """Axis (3,) of the joint at each q index, in the joint's own frame (revolute joints)."""
        self._not_revolute: list[str] = []
        for jid in range(1, model.njoints):
            try:
                self.axis_local[model.joints[jid].idx_q] = joint_axis(model.joints[jid], model.names[jid])
            except ModelError:
                self.axis_local[model.joints[jid].idx_q] = np.nan
                self._not_revolute.append(model.names[jid])
        self.axis_local.flags.writeable = False
        # The tree for placements(): per joint its parent, fixed placement (rotation None when the
        # identity) and axis as (k, sign) when it is a frame axis, else (-1, skew of the axis).
        self._tree = []
        for jid in range(1, model.njoints):
            m, i = model.jointPlacements[jid], model.joints[jid].idx_q
            axis = self.axis_local[i]
            k = int(np.argmax(np.abs(axis))) if np.count_nonzero(axis) == 1 and abs(axis).max() == 1.0 else -1
            how = (k, float(axis[k])) if k >= 0 else (-1, pin.skew(axis))
            rot = None if np.array_equal(m.rotation, np.eye(3)) else m.rotation.copy()
            self._tree.append((model.parents[jid], rot, m.translation.copy(), i, how))
        # Per frame: its parent joint and fixed placement (rotation None when the identity).
        self._frame_tree = []
        for fr in model.frames:
            m = fr.placement
            self._frame_tree.append((fr.parentJoint, m.translation.copy(),
                                     None if np.array_equal(m.rotation, np.eye(3)) else m.rotation.copy()))
        # Read-only views into self.data, created once: reading them costs no Pinocchio call.
        self._pos = [_readonly(data.oMf[i].translation) for i in range(len(model.frames))]
        self._rot = [_readonly(data.oMf[i].rotation) for i in range(len(model.frames))]
        self._J = _readonly(data.J)  # (6, nv) joint Jacobians, WORLD: column i = (v at origin, w)
        self._fid = {}
        for fid in range(len(model.frames)):
            self._fid[fid] = fid
            self._fid.setdefault(model.frames[fid].name, fid)
        for role, name in self.frame_names.items():
            self._fid[role] = self._fid[name]
        self._rid = self.frame_id("shoulder")
        self.update(self.neutral())

    # Pickling (process and Dask executors): the Pinocchio data, the reader views into it and the
    # geometry built on it are made anew; pickled views would come back as detached copies that no
    # update() writes, so every reader would return the unpickled state for ever.
    _DERIVED = ("data", "_pos", "_rot", "_J", "_fid", "_rid", "_tree", "_frame_tree", "axis_local", "_not_revolute",
                "_geometry_cache")

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._DERIVED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.data = self.model.createData()
        self._init_kinematics()

    def _fid_of(self, frame) -> int:
        try:
            return self._fid[frame]
        except (KeyError, TypeError):
            return self.frame_id(frame)  # raises ModelError naming the frame

    def update(self, q) -> None:
        """One forward pass for ``q`` (nq,) rad: joint placements, joint Jacobians (world) and all
        frame placements into ``self.data``. ``q`` is not validated (per-sample hot path; use
        :meth:`check_q` on untrusted input). The readers :meth:`position`, :meth:`rotation`,
        :meth:`jacobian`, :meth:`axis` and :meth:`reference_position` then read this pass."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self._partial = None

    def _stale(self, what: str) -> None:
        placed = ", ".join(sorted(self.model.frames[k].name for k in self._partial))
        raise ModelError(f"{what}: not computed by the last pass (a jacobian_pass places only {placed}); "
                         "call update(q) first")

    def position(self, frame) -> np.ndarray:
        """World position (3,) m of ``frame`` (name, role or Pinocchio id) at the last
        :meth:`update`: a read-only view into ``data``, overwritten by the next update
        (``.copy()`` to keep it). After a :meth:`jacobian_pass`, only its frames (``ModelError``
        for the others, which it left as they were)."""
        try:
            fid = self._fid[frame]
        except (KeyError, TypeError):
            fid = self.frame_id(frame)  # raises ModelError naming the frame
        if self._partial is not None and fid not in self._partial:
            self._stale(f"frame {self.model.frames[fid].name!r}")
        return self._pos[fid]

    def rotation(self, frame) -> np.ndarray:
        """World rotation (3, 3) of ``frame`` at the last :meth:`update` (frame axes in world
        coordinates): a read-only view, as :meth:`position`."""
        try:
            fid = self._fid[frame]
        except (KeyError, TypeError):
            fid = self.frame_id(frame)
        if self._partial is not None and fid not in self._partial:
            self._stale(f"frame {self.model.frames[fid].name!r}")
        return self._rot[fid]

    def axis(self, i) -> np.ndarray:
        """World direction (3,) of the axis of the joint at q index ``i`` at the last
        :meth:`update` (the angular part of its world Jacobian column): a read-only view. For an
        index array, the axes as columns (3, len(i)), a new array."""
        if self._partial is not None:
            self._stale("the joint axes")
        return self._J[3:, i]

    def reference_position(self, frame) -> np.ndarray:
        """Position (3,) m of ``frame`` relative to {R} (the ``shoulder`` frame), in {R} axes, at
        the last :meth:`update` (a new array)."""
        return self.rotation(self._rid).T @ (self.position(frame) - self.position(self._rid))

    def jacobian(self, frame, reference: str = "world") -> np.ndarray:
        """Jacobian (6, nv) of ``frame`` at the last :meth:`update`, expressed as ``reference``
        says (module docstring); a new array."""
        fid = self._fid_of(frame)
        if self._partial is not None:
            self._stale("the joint Jacobians")
        if reference == "world":
            return pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        if reference == "local":
            return pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL)
        if reference != "shoulder":
            raise ModelError(f"reference: {reference!r} is not one of {', '.join(REFERENCES)}")
        rid = self._rid
        j_f = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        j_r = pin.getFrameJacobian(self.model, self.data, rid, pin.LOCAL_WORLD_ALIGNED)
        # Relative velocity of the point: v_f - v_r - w_r x (p_f - p_r), rotated into {R}.
        rel = np.empty_like(j_f)
        rel[:3] = j_f[:3] - j_r[:3] + pin.skew(self._pos[fid] - self._pos[rid]) @ j_r[3:]
        rel[3:] = j_f[3:] - j_r[3:]
        rot_t = self._rot[rid].T
        return np.concatenate([rot_t @ rel[:3], rot_t @ rel[3:]])

    def jacobian_pass(self, frame, also: Sequence = ()):
        """A function ``f(q)`` for per-sample loops that need one frame's Jacobian, cheaper than
        :meth:`update` + :meth:`jacobian`: it returns the world Jacobian (6, nv) of ``frame`` at
        ``q`` (a new array, as :meth:`jacobian` gives) from one Pinocchio ``computeFrameJacobian``
        call, whose forward pass covers only the joints that move ``frame``, then places the
        frames ``also`` (each must be moved by those joints only, else ``ModelError``).

        Afterwards :meth:`position` and :meth:`rotation` are current for ``frame`` and ``also``
        only: until the next :meth:`update` they raise ``ModelError`` for the other frames, as do
        :meth:`axis` and :meth:`jacobian` (the joint Jacobians are not computed), rather than
        return the earlier pass's values. ``q`` (nq,) is not validated, as in :meth:`update`."""
        model, data = self.model, self.data
        fid = self._fid_of(frame)
        support = set(model.supports[model.frames[fid].parentJoint])
        rest = []
        for f in also:
            k = self._fid_of(f)
            if model.frames[k].parentJoint not in support:
                raise ModelError(f"frame {model.frames[k].name!r} is not on the kinematic chain of frame "
                                 f"{model.frames[fid].name!r}")
            rest.append(k)
        jac, place, lwa = pin.computeFrameJacobian, pin.updateFramePlacement, pin.LOCAL_WORLD_ALIGNED
        valid, arm = frozenset([fid, *rest]), self
        if len(rest) == 1:
            (k,) = rest

            def one(q) -> np.ndarray:
                j = jac(model, data, q, fid, lwa)
                place(model, data, k)
                arm._partial = valid
                return j
            return one

        def run(q) -> np.ndarray:
            j = jac(model, data, q, fid, lwa)
            for k in rest:
                place(model, data, k)
            arm._partial = valid
            return j
        return run

    def relative_pass(self, frame, base="shoulder") -> RelativePass:
        """The kinematics of ``frame`` relative to ``base`` alone, for per-sample loops that work in
        the base frame (the general synergy in {R}): a :class:`RelativePass` over a Pinocchio model
        of only the joints between the two frames, rooted at ``base``.

        Its ``run(q[idx])`` returns the Jacobian (6, len(idx)) of ``frame`` relative to ``base`` in
        base axes, the columns ``idx`` of :meth:`frame_jacobian` with ``reference="shoulder"``
        (the other columns are zero: joints that move both frames, or neither), and makes its
        ``position`` and ``rotation`` (``frame`` in base coordinates, read-only views) current.
        One Pinocchio call on the shorter chain, no rotation into {R} afterwards, and this model's
        own ``data`` is left untouched. ``ModelError`` if ``base`` is not on ``frame``'s chain."""
        model = self.model
        fid, bid = self._fid_of(frame), self._fid_of(base)
        chain = set(model.supports[model.frames[fid].parentJoint])
        below = set(model.supports[model.frames[bid].parentJoint])
        if not below <= chain:
            raise ModelError(f"frame {model.frames[bid].name!r} is not on the kinematic chain of frame "
                             f"{model.frames[fid].name!r}")
        keep = sorted(chain - below)
        lock = [j for j in range(1, model.njoints) if j not in keep]
        # Joints that move both frames (below the base) or neither are locked at neutral: they
        # cannot change the relative placement. The reduced model's root is then moved to the base
        # frame, so its "world" is the base frame and its Jacobians need no rotation afterwards.
        red = pin.buildReducedModel(model, lock, pin.neutral(model)) if lock else model.copy()
        scratch = red.createData()
        pin.framesForwardKinematics(red, scratch, pin.neutral(red))
        f_red = red.getFrameId(model.frames[fid].name, model.frames[fid].type)
        b_red = red.getFrameId(model.frames[bid].name, model.frames[bid].type)
        to_base = scratch.oMf[b_red].inverse()
        for j in range(1, red.njoints):
            if red.parents[j] == 0:
                red.jointPlacements[j] = to_base * red.jointPlacements[j]
        for k in range(len(red.frames)):
            if red.frames[k].parentJoint == 0:
                fr = red.frames[k]
                fr.placement = to_base * fr.placement
                red.frames[k] = fr
        data = red.createData()
        idx = np.array([model.joints[j].idx_q for j in keep], dtype=int)
        jac, lwa = pin.computeFrameJacobian, pin.LOCAL_WORLD_ALIGNED

        def run(q_chain: np.ndarray) -> np.ndarray:
            return jac(red, data, q_chain, f_red, lwa)
        contiguous = len(idx) > 0 and bool(np.all(np.diff(idx) == 1))
        return RelativePass(idx, slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx, run,
                            _readonly(data.oMf[f_red].translation), _readonly(data.oMf[f_red].rotation))

    def placements(self, q, frames: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World positions (N, 3) m and rotations (N, 3, 3) of ``frames`` along a trajectory ``q``
        (N, nq): the kinematic tree evaluated for all samples at once (numpy), the same
        recursion as Pinocchio's ``forwardKinematics`` (tests compare them). Revolute joints."""
        rot, pos = self._tree_columns(q, "placements")
        out = {}
        for f in frames:
            j, trans, turn = self._frame_tree[self._fid_of(f)]
            r = rot[j] if turn is None else _turned(rot[j], turn)
            out[f] = ((pos[j] + _along(rot[j], trans)).T.copy(), r.transpose(2, 1, 0).copy())
        return out

    def joint_axes(self, q, idx) -> np.ndarray:
        """World directions (N, 3, len(idx)) of the axes of the joints at q indices ``idx`` along a
        trajectory ``q`` (N, nq), at once: what :meth:`axis` gives after an :meth:`update` at each
        sample (to round-off). Revolute joints."""
        rot, _ = self._tree_columns(q, "axes")
        joint = {i: jid for jid, (_, _, _, i, _) in enumerate(self._tree, start=1)}
        axes = np.stack([_along(rot[joint[int(i)]], self.axis_local[int(i)]) for i in idx])  # (len, 3, N)
        return np.ascontiguousarray(axes.transpose(2, 1, 0))

    def _tree_columns(self, q, what: str) -> tuple[list, list]:
        """World rotations and positions of every joint (by joint id) along ``q`` (N, nq), as
        columns: ``rot[j][c]`` the (3, N) column c, ``pos[j]`` (3, N), so that every numpy
        operation runs on contiguous rows of N samples. ``what`` names the caller in errors."""
        if self._not_revolute:
            raise ModelError(f"joints {', '.join(self._not_revolute)}: trajectory {what} support revolute "
                             f"joints only")
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise SynergyInputError(f"q: expected shape (N, {self.nq}), got {q.shape}")
        n, qt = q.shape[0], np.ascontiguousarray(q.T)
        cos, sin = np.cos(qt), np.sin(qt)
        rot: list = [np.repeat(np.eye(3)[:, :, None], n, axis=2)]
        pos: list = [np.zeros((3, n))]
        for par, m_rot, m_trans, i, (k, how) in self._tree:
            base = rot[par] if m_rot is None else _turned(rot[par], m_rot)
            c, sn = cos[i], sin[i]
            r = np.empty((3, 3, n))
            if k >= 0:  # about a frame axis (sign s): two columns turn, base @ R_k(s q)
                if how < 0:
                    sn = -sn
                a, b = (k + 1) % 3, (k + 2) % 3
                r[k] = base[k]
                r[a] = base[a] * c + base[b] * sn
                r[b] = base[b] * c - base[a] * sn
            else:  # Rodrigues about the unit axis: base @ (I + sin K + (1 - cos) K^2)
                turn = np.eye(3)[:, :, None] + how[:, :, None] * sn + (how @ how)[:, :, None] * (1.0 - c)
                for col in range(3):
                    r[col] = base[0] * turn[0, col] + base[1] * turn[1, col] + base[2] * turn[2, col]
            rot.append(r)
            pos.append(pos[par] + _along(rot[par], m_trans))
        return rot, pos

    def forward(self, q) -> None:
        """Validate ``q`` and run :meth:`update` (the one forward pass) into ``self.data``."""
        self.update(self.check_q(q))

    def frame_placement(self, q, frame: str) -> pin.SE3:
        """World placement of ``frame`` (name or role)."""
        fid = self.frame_id(frame)
        self.forward(q)
        return pin.SE3(self.data.oMf[fid])

    def frame_position(self, q, frame: str) -> np.ndarray:
        """World position (3,) of ``frame``'s origin, m."""
        fid = self.frame_id(frame)
        self.forward(q)
        return self._pos[fid].copy()

    def hand_position(self, q) -> np.ndarray:
        """World position (3,) of the ``hand`` (grasp point), m."""
        return self.frame_position(q, "hand")

    def position_in_reference(self, q, frame: str) -> np.ndarray:
        """Position (3,) of ``frame`` relative to {R} (the ``shoulder`` frame), in {R} axes."""
        self.frame_id(frame)
        self.forward(q)
        return self.reference_position(frame)

    def frame_jacobian(self, q, frame: str, reference: str = "world") -> np.ndarray:
        """Jacobian (6, nv) of ``frame`` expressed as ``reference`` says (module docstring)."""
        if reference not in REFERENCES:
            raise ModelError(f"reference: {reference!r} is not one of {', '.join(REFERENCES)}")
        self.frame_id(frame)
        self.forward(q)
        return self.jacobian(frame, reference)

    def summary(self) -> str:
        """A few lines describing the model: joints with limits, segment lengths."""
        deg = 180.0 / np.pi
        lines = [f"model {self.model.name}: nq={self.nq}, {len(self.model.frames)} frames"]
        if self.subject is not None:
            s = self.subject
            lines.append(f"subject {s.name!r}: height {s.height:.3f} m, l_u {s.l_u:.4f} m, l_l {s.l_l:.4f} m, "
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

    # --- geometry ---------------------------------------------------------------------------
    # Visual and collision GeometryModels (Pinocchio, coal shapes), built on first use from the
    # URDF text, and the clearance of the prosthesis from the rest of the body.

    def _geometry(self, kind: str) -> pin.GeometryModel:
        cache = self.__dict__.setdefault("_geometry_cache", {})
        if kind not in cache:
            if self.urdf is None:
                raise ModelError(f"model {self.model.name!r}: no URDF text to read geometry from")
            src = self.__dict__.get("_geometry_source") or GeometrySource(f"model {self.model.name!r}")
            cache[kind] = load_geometry(self.model, self.urdf, kind, src)
            if kind == "collision_raw" and cache[kind].ngeoms == 0:  # no <collision>: the visuals stand in
                cache[kind] = load_geometry(self.model, self.urdf, "visual", src)
        return cache[kind]

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Pinocchio visual ``GeometryModel`` of the URDF (primitives and meshes)."""
        return self._geometry("visual")

    @property
    def collision_model(self) -> pin.GeometryModel:
        """Pinocchio collision ``GeometryModel`` (the visual geometry when the URDF has no
        ``<collision>``, as example-robot-data's human), with the pairs of :meth:`clearance`."""
        cache = self.__dict__.setdefault("_geometry_cache", {})
        if "collision" not in cache:
            geom = self._geometry("collision_raw")
            prosthetic, others = self.clearance_bodies(geom)
            if not prosthetic or not others:
                raise ModelError(f"model {self.model.name!r}: no collision geometry on the prosthesis "
                                 f"({len(prosthetic)} object(s)) or on the rest of the body ({len(others)})")
            for a in prosthetic:
                for b in others:
                    geom.addCollisionPair(pin.CollisionPair(a, b))
            cache["collision"] = geom
            cache["collision_data"] = _distance_data(geom)
            cache["collision_pin_data"] = self.model.createData()
        return cache["collision"]

    def clearance_bodies(self, geom: pin.GeometryModel | None = None) -> tuple[list[int], list[int]]:
        """Geometry ids (prosthetic, rest of the body) that :meth:`clearance` pairs up.

        Prosthetic: objects moved by a joint of the ``prosthesis`` group (its subtree). Rest:
        every other object except those on the joint the prosthesis hangs from (the residual
        upper arm, which touches the prosthesis at the elbow by construction).
        """
        geom = geom if geom is not None else self.collision_model
        pros_joints = [self.model.getJointId(n) for n in self.groups["prosthesis"]]
        moved = {j for pj in pros_joints for j in self.model.subtrees[pj]}
        residual = {self.model.parents[pj] for pj in pros_joints} - moved
        prosthetic, others = [], []
        for k, obj in enumerate(geom.geometryObjects):
            if obj.parentJoint in moved:
                prosthetic.append(k)
            elif obj.parentJoint not in residual:
                others.append(k)
        return prosthetic, others

    def clearance(self, q) -> Clearance:
        """Smallest distance (m) between the prosthetic bodies and the rest of the body at ``q``
        (pairs of :meth:`clearance_bodies`, Pinocchio ``computeDistances`` on coal shapes), and
        the pair. Negative when the two penetrate (coal's signed distance for primitives)."""
        q = self.check_q(q)
        geom = self.collision_model
        cache = self._geometry_cache
        gdata, pdata = cache["collision_data"], cache["collision_pin_data"]
        k = int(pin.computeDistances(self.model, pdata, geom, gdata, q))
        results = gdata.distanceResults  # a live reference; indexing is cheap, iterating copies
        hand = [results[i].min_distance for i in self._hand_pairs()]
        return _clearance_of(geom, k, results[k], min(hand) if hand else math.inf)

    def _hand_pairs(self) -> list[int]:
        """Indices of the collision pairs whose prosthetic object hangs on the hand: the nearest
        link, from the ``hand`` frame up, that carries prosthetic geometry."""
        geom = self.collision_model
        cache = self._geometry_cache
        if "hand_pairs" not in cache:
            prosthetic, _ = self.clearance_bodies(geom)
            carriers = {geom.geometryObjects[k].parentFrame for k in prosthetic}
            f = self.frame_id("hand")
            while f not in carriers and f != 0:
                f = self.model.frames[f].parentFrame
            cache["hand_pairs"] = [k for k, p in enumerate(geom.collisionPairs)
                                   if geom.geometryObjects[p.first].parentFrame == f]
        return cache["hand_pairs"]

    def _pair_weights(self) -> np.ndarray:
        """(n_pairs, nv) m/rad: for each collision pair and joint, an upper bound on how fast the
        pair's distance changes per rad of that joint: how far from the joint the object it moves
        reaches (the chain from the joint to the object plus the object's bounding radius), zero
        when the joint moves both objects or neither (a common rigid motion keeps the distance)."""
        geom = self.collision_model
        cache = self._geometry_cache
        if "pair_weights" not in cache:
            m = self.model
            offset = [float(np.linalg.norm(p.translation)) for p in m.jointPlacements]
            reach = {}  # geometry id -> {joint id: farthest point of the object from that joint}
            for k in set(p.first for p in geom.collisionPairs) | set(p.second for p in geom.collisionPairs):
                obj = geom.geometryObjects[k]
                obj.geometry.computeLocalAABB()
                r = (float(np.linalg.norm(obj.placement.translation))
                     + float(np.linalg.norm(obj.geometry.aabb_center)) + obj.geometry.aabb_radius)
                reach[k], j = {}, obj.parentJoint
                while j > 0:  # joint j moves the object at distance <= r
                    reach[k][j] = r
                    r += offset[j]
                    j = m.parents[j]
            w = np.zeros((len(geom.collisionPairs), self.nv))
            for row, pair in zip(w, geom.collisionPairs, strict=True):
                a, b = reach[pair.first], reach[pair.second]
                for j in a.keys() ^ b.keys():
                    row[m.joints[j].idx_v] = a.get(j, 0.0) + b.get(j, 0.0)
            cache["pair_weights"] = w
        return cache["pair_weights"]

    def min_clearance(self, q) -> tuple[int, Clearance]:
        """Sample index and :class:`Clearance` of the smallest clearance along a trajectory ``q``
        (N, nq) rad; its ``hand_distance`` is the smallest over the trajectory.

        Exact at the samples, without computing every pair at every sample: from sample i to j a
        pair's distance changes by at most ``b_j - b_i``, ``b`` the running sum of
        ``|q_k+1 - q_k| . w`` (:meth:`_pair_weights`), so between two samples where it is known
        it is at least the mean of the two minus half that change. Every pair is computed at the
        first and last samples; a stretch is then halved, computing the pairs at its middle sample,
        as long as one of its pairs could come within :data:`CLEARANCE_MARGIN` of the smallest
        distance found so far (of the smallest hand distance, for the hand's pairs). A run of
        equal samples counts as its first (it has its distances): ties go to the first sample,
        then the first pair.
        """
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != self.nq or not np.all(np.isfinite(q)):
            raise SynergyInputError(f"q: expected finite joint positions of shape (N, {self.nq}), got {q.shape}")
        step = np.abs(np.diff(q, axis=0))
        moved = np.count_nonzero(step, axis=1) > 0
        first = np.concatenate([[0], np.flatnonzero(moved) + 1])  # of each run of equal samples
        q, step = q[first], step[moved]  # (the steps between runs: those between their first samples)
        geom = self.collision_model
        cache = self._geometry_cache
        if "pair_weight_rows" not in cache:  # pairs share a few weight rows
            rows, row_of = np.unique(self._pair_weights(), axis=0, return_inverse=True)
            cache["pair_weight_rows"] = rows, row_of.ravel().tolist()
        rows, row_of = cache["pair_weight_rows"]
        cumulative = np.zeros((rows.shape[0], q.shape[0]))
        np.cumsum(rows.dot(step.T), axis=1, out=cumulative[:, 1:])
        cumulative = cumulative.tolist()
        bounds = [cumulative[r] for r in row_of]
        gdata, pdata = cache["collision_data"], cache["collision_pin_data"]
        model, place, distance = self.model, pin.updateGeometryPlacements, pin.computeDistance
        hand = set(self._hand_pairs())
        n, n_pairs = q.shape[0], len(bounds)
        on_hand = [k in hand for k in range(n_pairs)]
        known: dict[int, dict[int, float]] = {}  # sample -> {pair: distance} where computed
        # The smallest distance so far, its sample and pair (the first sample, then the first
        # pair, on a tie), and the smallest hand distance so far.
        found = [math.inf, 0, 0, math.inf]

        def compute(i: int, pairs: list[int]) -> None:
            place(model, pdata, geom, gdata, q[i])
            row = known.setdefault(i, {})
            for k in pairs:
                row[k] = x = distance(geom, gdata, k).min_distance
                if x < found[0] or x == found[0] and (i, k) < (found[1], found[2]):
                    found[:3] = x, i, k
                if on_hand[k] and x < found[3]:
                    found[3] = x

        everything = list(range(n_pairs))
        compute(0, everything)
        stretches = []
        if n > 1:
            compute(n - 1, everything)
            stretches.append((0, n - 1, everything))
        margin = CLEARANCE_MARGIN
        while stretches:
            halves = []
            for i, j, pairs in stretches:
                if j - i < 2:  # no sample inside
                    continue
                di, dj, best, best_hand = known[i], known[j], found[0] + margin, found[3] + margin
                keep = [k for k in pairs if 0.5 * (di[k] + dj[k] - (bounds[k][j] - bounds[k][i]))
                        <= (best_hand if on_hand[k] else best)]
                if keep:
                    m = (i + j) // 2
                    compute(m, keep)
                    halves += [(i, m, keep), (m, j, keep)]
            stretches = halves
        _, best_i, best_k, best_hand = found
        # The pair and its nearest points where the smallest distance was found (computed again there).
        place(model, pdata, geom, gdata, q[best_i])
        return int(first[best_i]), _clearance_of(geom, best_k, distance(geom, gdata, best_k), best_hand)


class RelativePass(NamedTuple):
    """What :meth:`ArmModel.relative_pass` returns: ``idx``, the q indices (and Jacobian columns) of
    the joints between the two frames; ``columns``, what to index ``q`` with for ``run``: the same
    as a slice when they are contiguous (``q[columns]`` is cheaper than ``q[idx]``), else ``idx``;
    ``run(q_chain)``, the Jacobian
    (6, len(idx)) relative to the base in base axes, a new array; ``position`` (3,) and
    ``rotation`` (3, 3), the frame in base coordinates at the last ``run`` (read-only views into
    the pass's own data)."""

    idx: np.ndarray
    columns: slice | np.ndarray
    run: Callable[[np.ndarray], np.ndarray]
    position: np.ndarray
    rotation: np.ndarray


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


def _clearance_of(geom: pin.GeometryModel, k: int, res, hand: float) -> Clearance:
    """The :class:`Clearance` of collision pair ``k`` from its distance result ``res``, with the
    hand distance ``hand`` (inf: no hand pairs, reported as NaN)."""
    pair = geom.collisionPairs[k]
    return Clearance(float(res.min_distance), geom.geometryObjects[pair.first].name,
                     geom.geometryObjects[pair.second].name, np.array(res.getNearestPoint1()),
                     np.array(res.getNearestPoint2()), float(hand) if hand < math.inf else float("nan"))


def _distance_data(geom: pin.GeometryModel) -> pin.GeometryData:
    """``GeometryData`` for distance queries at :data:`GJK_TOLERANCE` (coal's default 1e-6 m left
    repeated queries of a cylinder pair 5e-7 m apart), with coal's GJK warm start off: Pinocchio's
    ``GeometryData`` starts each query from the previous query's separating direction, so a
    distance (to ~1e-8 m for penetrating pairs) depended on which configurations were queried
    before on that model. Off, a clearance depends on ``q`` alone."""
    data = pin.GeometryData(geom)
    requests = data.distanceRequests  # index it: iterating the binding yields copies
    with warnings.catch_warnings():  # coal 3 marks the flag deprecated; it is still what it reads
        warnings.simplefilter("ignore", DeprecationWarning)
        for k in range(len(requests)):
            requests[k].gjk_tolerance = GJK_TOLERANCE
            requests[k].enable_cached_gjk_guess = False
            requests[k].gjk_initial_guess = type(requests[k].gjk_initial_guess).DefaultGuess
    return data


@dataclass(frozen=True)
class Clearance:
    """Result of :meth:`ArmModel.clearance`: ``distance`` (m, < 0 when penetrating), the two
    geometry objects (``prosthetic``, ``body``), their nearest points (world frame, m) and the
    hand's own distance."""

    distance: float
    prosthetic: str
    body: str
    point_prosthetic: np.ndarray
    point_body: np.ndarray
    hand_distance: float = float("nan")
    """Smallest distance of the hand's own geometry (the body carrying the ``hand`` frame) from
    the rest of the body, m; negative: the hand is inside the body. NaN when it has none."""

    @property
    def hand_enters_body(self) -> bool:
        return bool(self.hand_distance < 0.0)

    @property
    def pair(self) -> tuple[str, str]:
        return self.prosthetic, self.body


@dataclass(frozen=True)
class GeometrySource:
    """Where a URDF came from, to resolve its meshes: ``name`` for messages, ``base_dir`` for
    relative file names, ``package_dirs`` for ``package://`` URIs (each holds package folders)."""

    name: str
    base_dir: Path | None = None
    package_dirs: tuple[str | Path, ...] = ()


def example_robot_data_dir() -> Path:
    """The folder that holds the ``example-robot-data`` package of the installed wheel (its
    URDFs name meshes ``package://example-robot-data/robots/...``)."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"


_KINDS = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION,
          "collision_raw": pin.GeometryType.COLLISION}


def _package_dirs(src: GeometrySource) -> list[str]:
    dirs = [str(Path(d)) for d in src.package_dirs]
    for d in dirs:
        if not Path(d).is_dir():
            raise ModelError(f"package dir {d}: not a folder")
    return [*dirs, str(example_robot_data_dir())]


def resolve_mesh(filename: str, src: GeometrySource) -> Path | None:
    """Path of a URDF mesh file name (``package://pkg/rel``, ``file://abs`` or a path relative to
    the URDF's folder), or None when no candidate exists."""
    m = re.match(r"^package://([^/]+)/(.*)$", filename)
    if m:
        candidates = [Path(d) / m.group(1) / m.group(2) for d in _package_dirs(src)]
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    else:
        p = Path(filename)
        candidates = [p] if p.is_absolute() else ([src.base_dir / p] if src.base_dir is not None else [])
    return next((c for c in candidates if c.is_file()), None)


def load_geometry(model: pin.Model, urdf: str, kind: str, src: GeometrySource) -> pin.GeometryModel:
    """Visual or collision ``GeometryModel`` of ``urdf`` for ``model`` (Pinocchio
    ``buildGeomFromUrdfString``). A mesh that cannot be found raises :class:`ModelError` naming
    the file and the link, before Pinocchio is asked; one that Pinocchio cannot load (not a mesh
    format it reads) names them too, and what urdfdom prints is folded into the error (:func:`_native`)."""
    tag = "visual" if kind == "visual" else "collision"
    root = ET.fromstring(urdf)
    meshes = []
    for link in root.findall("link"):
        for el in link.findall(f"{tag}/geometry/mesh"):
            name = el.get("filename") or ""
            found = resolve_mesh(name, src)
            if found is None:
                dirs = ", ".join(_package_dirs(src))
                raise ModelError(f"{src.name}: link {link.get('name')!r} {tag} mesh {name!r} not found "
                                 f"(package dirs: {dirs}; pass --package-dir DIR)")
            meshes.append((link.get("name"), name, str(found)))
    try:
        return _native(src.name, f"the {tag} geometry", pin.buildGeomFromUrdfString, model, urdf, _KINDS[kind],
                       package_dirs=_package_dirs(src))
    except _NativeError as exc:
        # Every mesh was found above: a load failure is the file's content, not the package dirs.
        detail = exc.detail.replace("; Hint: the mesh directory may be wrong.", "")
        for link_name, name, found in meshes:
            if found in detail or (name and name in detail):
                raise ModelError(f"{src.name}: link {link_name!r} {tag} mesh {name!r}: cannot be loaded "
                                 f"({detail})") from None
        raise ModelError(f"{src.name}: Pinocchio could not build the {tag} geometry ({detail})") from None


def read_urdf(path: Path) -> str:
    """The text of a URDF file (UTF-8, a byte-order mark allowed); ``ModelError`` naming the path
    if it cannot be read or is not UTF-8 text."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start}); a URDF is "
                         "UTF-8 XML") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot read URDF ({exc.strerror})") from None


def build_model(text: str, source: str) -> pin.Model:
    """Pinocchio's model of the URDF ``text`` (``pin.buildModelFromXML``), what urdfdom prints
    folded into one :class:`ModelError` naming ``source`` (:func:`_native`)."""
    return _native(source, "the model", pin.buildModelFromXML, text)


class _NativeError(ModelError):
    """A Pinocchio URDF parse failed; ``detail``: urdfdom's and Pinocchio's messages on one line."""

    def __init__(self, message: str, detail: str) -> None:
        super().__init__(message)
        self.detail = detail


def _native(source: str, what: str, build: Callable, *args, **kwargs):
    """``build(*args, **kwargs)`` (a Pinocchio URDF parse) with fd 2 captured
    (:mod:`toolkit.runtime.native_stderr`): a failure, or an ``Error:`` urdfdom printed while going on
    (it drops what it cannot parse, e.g. a ``<visual>`` with a NaN size), is one
    :class:`ModelError` naming ``source`` with urdfdom's and Pinocchio's messages on one line;
    anything else captured is passed on to stderr."""
    out = None
    try:
        with native_stderr.capture() as out:
            result = build(*args, **kwargs)
    except Exception as exc:  # Pinocchio raises plain ValueError/RuntimeError
        detail = native_stderr.one_line("\n".join([*(out.errors if out is not None else []), str(exc)]))
        raise _NativeError(f"{source}: Pinocchio could not build {what} ({detail})", detail) from None
    except BaseException:  # Ctrl-C: what was captured still goes where it was going
        if out is not None:
            native_stderr.pass_on(out)
        raise
    if out.errors:
        detail = native_stderr.one_line("\n".join(out.errors))
        raise ModelError(f"{source}: urdfdom could not parse part of the URDF, building {what} ({detail})")
    native_stderr.pass_on(out)
    return result


def load_urdf_geometry(path: str | Path, package_dirs: Sequence[str | Path] = ()
                       ) -> tuple[pin.Model, pin.GeometryModel]:
    """Any URDF (no joint groups needed, e.g. a robot arm): its Pinocchio model and visual
    ``GeometryModel``. Only parsed (XML, then Pinocchio), not held to :func:`toolkit.arm.urdf.validate_urdf`:
    drawing needs no dynamics (a UR5's massless ``ee_link`` is fine here)."""
    path = Path(path)
    text = read_urdf(path)
    try:
        ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not well-formed XML ({exc})") from None
    model = build_model(text, str(path))
    return model, load_geometry(model, text, "visual", GeometrySource(str(path), path.parent, tuple(package_dirs)))

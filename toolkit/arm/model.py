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

Beside it: :mod:`~toolkit.arm.joints` (its base: joint names, groups, limits),
:mod:`~toolkit.arm.loading` (URDF to Pinocchio), :mod:`~toolkit.arm.kinematic_tree` (whole
trajectories at once), :mod:`~toolkit.arm.relative_pass` (one frame relative to another) and
:mod:`~toolkit.arm.clearance` (distances of the prosthesis from the body).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np
import pinocchio as pin

from toolkit.arm import urdf as _urdf
from toolkit.arm.clearance import Clearance, ClearanceQueries
from toolkit.arm.girdle import LITERATURE, GirdleCoupling
from toolkit.arm.joints import GROUPS, JointTable, default_groups
from toolkit.arm.kinematic_tree import KinematicTree
from toolkit.arm.loading import GeometrySource, build_model, load_geometry, read_urdf
from toolkit.arm.prosthesis import PAPER_ELBOW, Prosthesis
from toolkit.arm.relative_pass import RelativePass, relative_pass
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import ModelError, SynergyInputError

ROLES = ("shoulder", "elbow", "hand")
REFERENCES = ("world", "local", "shoulder")


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class ArmModel(JointTable):
    """Pinocchio ``Model`` (constant) and a preallocated ``Data`` (scratch), with the joint
    groups ``trunk``, ``girdle``, ``shoulder`` and ``prosthesis`` and the frames ``shoulder`` ({R}),
    ``elbow`` and ``hand``.

    Build it with :meth:`from_subject` or :meth:`from_urdf`. Only single-DOF joints are
    supported (nq == nv), which covers revolute chains like the toolkit's and
    example-robot-data's ``human_description``.
    """

    def __init__(self, model: pin.Model, groups: Mapping[str, Sequence[str]],
                 frames: Mapping[str, str] | None = None, subject: Subject | None = None,
                 prosthesis: Prosthesis | None = None, urdf: str | None = None,
                 girdle: GirdleCoupling | None = None) -> None:
        super().__init__(model, groups, girdle)
        self.data = model.createData()
        self._fid: dict = {}  # frame name, role or id -> Pinocchio frame id (_init_kinematics)
        self.subject = subject
        self.prosthesis = prosthesis
        self.urdf = urdf
        roles = {r: r for r in ROLES} | dict(frames or {})
        self.frame_names: dict[str, str] = {}
        for role in ROLES:
            self.frame_names[role] = roles[role]
            self._frame_id(roles[role])  # raises on unknown
        self._geometry_source: GeometrySource | None = None  # where from_urdf read the URDF
        self._partial: frozenset[int] | None = None  # the frames a jacobian_pass placed; None: update
        self._init_kinematics()

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_subject(cls, subject: Subject = DEFAULT_SUBJECT, prosthesis: Prosthesis = PAPER_ELBOW,
                     girdle: GirdleCoupling = LITERATURE) -> ArmModel:
        """Model of ``subject`` with ``prosthesis``, from :func:`toolkit.arm.urdf.build_urdf`, its
        shoulder girdle coupled by ``girdle`` (:data:`toolkit.arm.girdle.FIXED`: held at zero)."""
        text = _urdf.build_urdf(subject, prosthesis)
        model = cls._load(text, source=f"subject {subject.name!r}")
        return cls(model, default_groups(list(model.names)[1:]), subject=subject, prosthesis=prosthesis, urdf=text,
                   girdle=girdle)

    @classmethod
    def from_urdf(cls, path: str | Path, groups: Mapping[str, Sequence[str]] | None = None,
                  frames: Mapping[str, str] | None = None,
                  package_dirs: Sequence[str | Path] = ()) -> ArmModel:
        """Model from a URDF file, validated by :func:`toolkit.arm.urdf.validate_urdf` first.

        ``groups`` maps ``trunk``/``girdle``/``shoulder``/``prosthesis`` to joint names (default: the
        toolkit's joint names); ``frames`` maps the roles ``shoulder`` ({R}), ``elbow`` and
        ``hand`` to frame names of the model (default: the same names). Geometry is loaded on
        first use (:attr:`visual_model`), meshes resolved through ``package_dirs`` (geometry section).
        """
        path = Path(path)
        text = read_urdf(path)
        model = cls._load(text, source=str(path))
        names = list(model.names)[1:]
        arm = cls(model, groups if groups is not None else default_groups(names), frames=frames, urdf=text)
        arm._geometry_source = GeometrySource(str(path), path.parent, tuple(package_dirs))
        return arm

    @staticmethod
    def _load(text: str, source: str) -> pin.Model:
        _urdf.validate_urdf(text, source=source)
        model = build_model(text, source)
        model.gravity.linear = np.array([0.0, -9.81, 0.0])  # y up
        return model

    # --- bookkeeping ------------------------------------------------------------------------
    def _frame_id(self, frame: str) -> int:
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            raise ModelError(f"frame {frame!r} is not in model {self.model.name!r}")
        return self.model.getFrameId(frame)

    def frame_id(self, frame: str) -> int:
        """Pinocchio id of a frame, given its name or role (``shoulder``/``elbow``/``hand``)."""
        if type(frame) is str and frame in self._fid:  # names and roles, filled at construction
            return self._fid[frame]
        return self._frame_id(self.frame_names.get(frame, frame))

    def supporting_joints(self, frame: str) -> np.ndarray:
        """Indices in v of the joints that move ``frame`` (name or role), root first."""
        joint = self.model.frames[self.frame_id(frame)].parentJoint
        return np.array([self.model.joints[j].idx_v for j in self.model.supports[joint][1:]], dtype=int)

    # --- kinematics -------------------------------------------------------------------------
    # One forward pass per sample: ``update(q)`` fills ``self.data`` (joint placements, joint
    # Jacobians in the world frame, every frame placement); the readers below read that pass and
    # never recompute. The q-taking methods further down are the same pass plus a reader.
    # ``jacobian_pass`` is the one partial pass: one frame's chain, for per-sample loops;
    # ``relative_pass`` leaves ``self.data`` alone (a frame relative to another, on its own model).
    def _init_kinematics(self) -> None:
        model, data = self.model, self.data
        self._kinematic_tree = KinematicTree(model)
        self.axis_local = self._kinematic_tree.axis_local
        """Axis (3,) of the joint at each q index, in the joint's own frame (revolute joints)."""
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
    _DERIVED = ("data", "_pos", "_rot", "_J", "_fid", "_rid", "_kinematic_tree", "axis_local", "_geometry_cache")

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

    def _stale(self, what: str, partial: frozenset[int]) -> NoReturn:
        placed = ", ".join(sorted(self.model.frames[k].name for k in partial))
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
            self._stale(f"frame {self.model.frames[fid].name!r}", self._partial)
        return self._pos[fid]

    def rotation(self, frame) -> np.ndarray:
        """World rotation (3, 3) of ``frame`` at the last :meth:`update` (frame axes in world
        coordinates): a read-only view, as :meth:`position`."""
        try:
            fid = self._fid[frame]
        except (KeyError, TypeError):
            fid = self.frame_id(frame)
        if self._partial is not None and fid not in self._partial:
            self._stale(f"frame {self.model.frames[fid].name!r}", self._partial)
        return self._rot[fid]

    def axis(self, i) -> np.ndarray:
        """World direction (3,) of the axis of the joint at q index ``i`` at the last
        :meth:`update` (the angular part of its world Jacobian column): a read-only view. For an
        index array, the axes as columns (3, len(i)), a new array."""
        if self._partial is not None:
            self._stale("the joint axes", self._partial)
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
            self._stale("the joint Jacobians", self._partial)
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
        return relative_pass(self.model, self._fid_of(frame), self._fid_of(base))

    def placements(self, q, frames: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World positions (N, 3) m and rotations (N, 3, 3) of ``frames`` along a trajectory ``q``
        (N, nq): the kinematic tree evaluated for all samples at once (numpy), the same
        recursion as Pinocchio's ``forwardKinematics`` (tests compare them). Revolute joints."""
        return self._kinematic_tree.placements(q, frames, self._fid_of)

    def joint_axes(self, q, idx) -> np.ndarray:
        """World directions (N, 3, len(idx)) of the axes of the joints at q indices ``idx`` along a
        trajectory ``q`` (N, nq), at once: what :meth:`axis` gives after an :meth:`update` at each
        sample (to round-off). Revolute joints."""
        return self._kinematic_tree.joint_axes(q, idx)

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
        if self.girdle is not None:
            lines.append(f"girdle coupling: protraction {self.girdle.protraction:.3f}, elevation "
                         f"{self.girdle.elevation:.3f} rad/rad past 30 deg of glenohumeral elevation "
                         f"({self.girdle.source})")
        q0 = self.neutral()
        hand = self.hand_position(q0)
        lines.append(f"hand at neutral (world, m): [{hand[0]:.4f}, {hand[1]:.4f}, {hand[2]:.4f}]")
        return "\n".join(lines)

    # --- geometry ---------------------------------------------------------------------------
    # Visual and collision GeometryModels (Pinocchio, coal shapes), built on first use from the
    # URDF text, and the clearance of the prosthesis from the rest of the body (clearance module).

    def _geometry(self, kind: str) -> pin.GeometryModel:
        cache = self.__dict__.setdefault("_geometry_cache", {})
        if kind not in cache:
            if self.urdf is None:
                raise ModelError(f"model {self.model.name!r}: no URDF text to read geometry from")
            src = self._geometry_source or GeometrySource(f"model {self.model.name!r}")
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
        return self._clearances().geom

    def _clearances(self) -> ClearanceQueries:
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
            cache["collision"] = ClearanceQueries(self.model, geom, prosthetic, self.frame_id("hand"))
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
        return self._clearances().at(q)

    def min_clearance(self, q) -> tuple[int, Clearance]:
        """Sample index and :class:`~toolkit.arm.clearance.Clearance` of the smallest clearance
        along a trajectory ``q`` (N, nq) rad; its ``hand_distance`` is the smallest over the
        trajectory. Exact at the samples, without computing every pair at every sample
        (:meth:`ClearanceQueries.smallest_along <toolkit.arm.clearance.ClearanceQueries.smallest_along>`)."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != self.nq or not np.all(np.isfinite(q)):
            raise SynergyInputError(f"q: expected finite joint positions of shape (N, {self.nq}), got {q.shape}")
        return self._clearances().smallest_along(q)

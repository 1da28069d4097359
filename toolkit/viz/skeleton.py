"""What a preview scene shows, as moving points and bodies: :class:`Skeleton` (points sampled over
time, the :class:`Segment` cylinders and :class:`Marker` spheres between them, the model's visual
geometry as :class:`Body` objects), built from an :class:`~toolkit.arm.model.ArmModel` moving along
joint angles (:func:`model_skeleton`: its own visual ``GeometryModel``, primitives and STL/OBJ/DAE
meshes placed by forward kinematics at every sample, or a stick figure for a model without
geometry), from a recorded :class:`~toolkit.recordings.trial.Trial` (:func:`trial_skeleton`:
tracker markers) or from any URDF through a joint sweep (:func:`urdf_skeleton`: a robot arm, a
humanoid). :mod:`toolkit.viz.meshcat_commands` turns a skeleton into meshcat commands.

Frames. Skeleton points are given in the *standing frame* (x forward, y up, z to the subject's
right; the world frame of :class:`toolkit.arm.model.ArmModel`). meshcat's viewer is z up, so the
display frame is ``(x, -z, y)`` of the standing frame. VRProEP logs (y up, subject faces -x) are
recorded by Unity in a left-handed frame: on the published data the prosthetic (right) side has
the larger z, so the standing frame is ``(-x, y, z)`` of the log frame (a mirror, which turns the
left-handed log into a right-handed frame).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from toolkit.arm.model import ArmModel
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.recordings.tracker_quality import bridged, warn
from toolkit.recordings.trial import Trial

with warnings.catch_warnings():
    # meshcat's package import loads its (unused) ZMQ server module, which warns about pyzmq.
    warnings.simplefilter("ignore", DeprecationWarning)
    from pinocchio.visualize import meshcat_visualizer as pin_meshcat

HUMAN_COLOR = 0x4F7CC0
"""Human segments (trunk, legs, upper arm, sound arm): muted blue."""
PROSTHESIS_COLOR = 0xFF7F0E
"""Prosthetic segments (forearm, hand): orange."""
TARGET_COLOR = 0x2CA02C
AIM_COLOR = 0xD62728
TRACE_COLOR = 0x6A3D9A
TRACKER_COLOR = 0xE6C229
JOINT_COLOR = 0x303030
FLOOR_COLOR = 0xDADDE2

# Standing frame -> meshcat display frame (z up): a rotation of +90 deg about x.
_STANDING_TO_DISPLAY = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# VRProEP log frame -> standing frame: the left-handed Unity log mirrored on x (module docstring).
LOG_TO_STANDING = np.diag([-1.0, 1.0, 1.0])


@dataclass(frozen=True)
class Segment:
    """A cylinder between two skeleton points (names), radius in m, colour 0xRRGGBB."""

    name: str
    a: str
    b: str
    radius: float
    color: int


@dataclass(frozen=True)
class Marker:
    """A sphere following one skeleton point."""

    name: str
    point: str
    radius: float
    color: int


@dataclass
class Body:
    """One visual geometry object of a model: its meshcat geometry (a primitive, a mesh file's
    content or coal's triangles), colour 0xRRGGBB and opacity, mesh ``scale`` (3,) applied by the
    node, and its world placements (N, 4, 4) over the motion."""

    name: str
    geometry: object
    color: int
    opacity: float
    scale: np.ndarray
    placements: np.ndarray


@dataclass
class Skeleton:
    """Moving points of a reach, standing frame (x fwd, y up, z right), m, sampled at ``t`` (s).

    ``points[name]`` is (N, 3). ``appear[name]`` is the time (s) from which the segment or marker
    ``name`` is shown (the aim line exists only from switch-on); others are always shown.
    ``floor``: height (y, m) of the floor slab drawn under the subject, or None for none.
    ``side``: +1 when the prosthesis is on the subject's right (+z), -1 on the left; the camera
    looks from that side. ``bodies``: geometry objects of a model (:func:`geometry_bodies`), placed
    in the same frame as the points. ``to_display``: rotation from that frame to meshcat's z-up
    display frame (default: the standing frame, y up; the identity for a z-up robot).
    """

    t: np.ndarray
    points: dict[str, np.ndarray]
    segments: list[Segment] = field(default_factory=list)
    markers: list[Marker] = field(default_factory=list)
    trace: str | None = "hand"
    appear: dict[str, float] = field(default_factory=dict)
    floor: float | None = 0.0
    label: str = ""
    side: float = 1.0
    bodies: list[Body] = field(default_factory=list)
    to_display: np.ndarray = field(default_factory=lambda: _STANDING_TO_DISPLAY.copy())

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = self.t.shape[0]
        if self.t.ndim != 1 or n < 1 or not np.all(np.isfinite(self.t)) or np.any(np.diff(self.t) <= 0):
            raise SynergyInputError(f"t: expected a finite, increasing (N,) time vector, got shape {self.t.shape}")
        for name, p in list(self.points.items()):
            p = np.asarray(p, dtype=float)
            if p.shape != (n, 3) or not np.all(np.isfinite(p)):
                raise SynergyInputError(f"points[{name!r}]: expected finite ({n}, 3) positions, got shape {p.shape}")
            self.points[name] = p
        items: list[Segment | Marker] = [*self.segments, *self.markers]
        for item in items:
            for pt in (item.a, item.b) if isinstance(item, Segment) else (item.point,):
                if pt not in self.points:
                    raise SynergyInputError(f"{item.name}: point {pt!r} is not one of {sorted(self.points)}")


def _frame_of(arm: ArmModel, name: str) -> int | None:
    return arm.model.getFrameId(name) if arm.model.existFrame(name) else None


def _rgb(rgba) -> int:
    r, g, b = (int(round(float(c) * 255)) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _meshcat_geometry(obj: pin.GeometryObject):
    """meshcat geometry of a Pinocchio geometry object, and whether its mesh scale is already in
    it: a primitive (coal shape, as Pinocchio's ``MeshcatVisualizer`` converts it) or, for a mesh
    (STL, DAE, OBJ...), the triangles coal loaded with assimp, scale applied. Not the mesh file
    itself: three.js's ColladaLoader as bundled with meshcat misdraws parts of multi-node DAE files
    (the UR5's), and STL files with zero facet normals render black."""
    if isinstance(obj.geometry, coal.BVHModelBase):
        return pin_meshcat.loadMesh(obj.geometry), True
    geom = pin_meshcat.loadPrimitive(obj)
    if geom is None:
        raise SynergyInputError(f"geometry {obj.name!r}: {type(obj.geometry).__name__} cannot be drawn")
    return geom, False


def geometry_bodies(model: pin.Model, visual_model: pin.GeometryModel, q: np.ndarray,
                    prosthetic_color: bool = True) -> list[Body]:
    """Every object of ``visual_model`` as a :class:`Body`, placed by Pinocchio forward
    kinematics (``updateGeometryPlacements``) at each row of ``q`` (N, nq), world frame.
    ``prosthetic_color=False`` draws prosthesis-coloured objects in the human colour (an
    able-bodied reach on the same model)."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != model.nq or not np.all(np.isfinite(q)):
        raise SynergyInputError(f"q: expected finite (N, {model.nq}) joint positions, got shape {q.shape}")
    data, gdata = model.createData(), pin.GeometryData(visual_model)
    n, ng = q.shape[0], visual_model.ngeoms
    placements = np.empty((ng, n, 4, 4))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateGeometryPlacements(model, data, visual_model, gdata)
        for g in range(ng):
            placements[g, k] = gdata.oMg[g].homogeneous
    bodies = []
    for g, obj in enumerate(visual_model.geometryObjects):
        geom, scaled = _meshcat_geometry(obj)
        color = _rgb(obj.meshColor)
        if color == PROSTHESIS_COLOR and not prosthetic_color:
            color = HUMAN_COLOR
        scale = np.ones(3) if scaled else np.array(obj.meshScale, dtype=float)
        bodies.append(Body(obj.name, geom, color, float(obj.meshColor[3]), scale, placements[g]))
    return bodies


def _sweep(model: pin.Model, duration: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """A joint sweep to show a model move: every 1-DOF joint swings smoothly about its neutral
    value (Pinocchio ``neutral``, brought within the limits) by up to 0.4 rad (a quarter of its
    range when that is smaller), all in phase, clipped to the limits."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    q0 = np.clip(pin.neutral(model), lo, hi)
    amp = np.minimum(0.25 * np.where(np.isfinite(hi - lo), hi - lo, np.inf), 0.4)
    idx = [model.joints[j].idx_q for j in range(1, model.njoints) if model.joints[j].nq == 1]
    q = np.tile(q0, (t.size, 1))
    q[:, idx] = np.clip(q0[idx] + np.outer(np.sin(2 * np.pi * t / duration), amp[idx]), lo[idx], hi[idx])
    return t, q


def urdf_skeleton(model: pin.Model, visual_model: pin.GeometryModel, t=None, q=None, up: str = "z",
                  label: str = "", duration: float = 4.0, rate: float = 30.0) -> Skeleton:
    """Scene of any URDF model: its visual geometry along ``q`` (N, nq) at ``t`` (N,) s, or, when
    both are None, along a joint sweep (:func:`_sweep`, ``duration`` s at ``rate`` Hz). ``up``:
    the model's vertical axis, ``"z"`` (ROS convention) or ``"y"`` (the toolkit's and
    example-robot-data's human)."""
    if up not in ("y", "z"):
        raise SynergyInputError(f"up: {up!r} is not one of y, z")
    if visual_model.ngeoms == 0:
        raise SynergyInputError(f"model {model.name!r}: the URDF has no <visual> geometry to draw")
    if t is None and q is None:
        t, q = _sweep(model, duration, rate)
    t = np.asarray(t, dtype=float)
    bodies = geometry_bodies(model, visual_model, q)
    origins = np.stack([b.placements[:, :3, 3] for b in bodies], axis=1).reshape(-1, 3)
    # One point so the scene bounds and centre include every object's origin, and a trace-free scene.
    lo, hi = origins.min(axis=0), origins.max(axis=0)
    pts = {"bounds_lo": np.tile(lo, (t.size, 1)), "bounds_hi": np.tile(hi, (t.size, 1))}
    return Skeleton(t, pts, trace=None, floor=None, label=label or f"model {model.name}", bodies=bodies,
                    to_display=_STANDING_TO_DISPLAY.copy() if up == "y" else np.eye(3))


def model_skeleton(arm: ArmModel, t, q, aim_index: int | None = None, prosthetic: bool = True) -> Skeleton:
    """Skeleton of an :class:`ArmModel` moving along ``q`` (N, nq) at times ``t`` (N,), s.

    When the model has visual geometry (the toolkit's URDF does), its objects are drawn placed by
    forward kinematics (:func:`geometry_bodies`) with the hand point, the trace and the aim line;
    otherwise a stick figure. Points come from the model's frame placements (world = standing frame): shoulder, elbow,
    wrist (``prosthetic_hand`` link, if present), hand, plus trunk-fixed points (hip, neck,
    head, the sound-side arm hanging down) placed once at neutral in the frame of the joint
    that carries ``shoulder`` and moved with it. If ``aim_index`` is given, the aim line (from
    the shoulder through the hand at that sample, fixed in {R} = ``shoulder`` as the synergy's
    line is, extended to twice the shoulder-hand distance) appears from ``t[aim_index]``.
    ``prosthetic=False`` (an able-bodied reach) draws the forearm and hand in the human colour.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != arm.nq or q.shape[0] != t.shape[0]:
        raise SynergyInputError(f"q: expected shape ({t.shape[0]}, {arm.nq}) matching t, got {q.shape}")
    n = t.shape[0]
    if aim_index is not None and not 0 <= aim_index < n:
        raise SynergyInputError(f"aim_index: {aim_index} is outside 0..{n - 1}")
    fid = {r: arm.frame_id(r) for r in ("shoulder", "elbow", "hand")}
    wrist_id = _frame_of(arm, "prosthetic_hand")
    # The joint that carries {R}: Pinocchio names each joint's frame after the joint.
    trunk_frame = arm.model.names[arm.model.frames[fid["shoulder"]].parentJoint]

    # Trunk-fixed points, from the neutral posture (world z = 0 is the body's midline), kept in
    # {R} (rigid on the trunk) and carried with it.
    arm.forward(arm.neutral())
    s0, e0, h0 = (arm.position(fid[r]).copy() for r in ("shoulder", "elbow", "hand"))
    r0 = arm.rotation(fid["shoulder"]).copy()
    l_u, l_l = float(np.linalg.norm(e0 - s0)), float(np.linalg.norm(h0 - e0))
    scale = arm.subject.height / 1.75 if arm.subject is not None else l_u / 0.283
    trunk_y = float(arm.position(trunk_frame)[1])
    hip_y = trunk_y if trunk_y < s0[1] - 0.2 * scale else s0[1] - 0.5 * scale
    fixed_world = {
        "hip": np.array([s0[0], hip_y, 0.0]),
        "neck": np.array([s0[0], s0[1], 0.0]),
        "head": np.array([s0[0], s0[1] + 0.19 * scale, 0.0]),
        "sound_shoulder": np.array([s0[0], s0[1], -s0[2]]),
        "sound_elbow": np.array([s0[0], s0[1] - l_u, -s0[2]]),
        "sound_hand": np.array([s0[0], s0[1] - l_u - l_l, -s0[2]]),
    }
    fixed_local = {k: r0.T @ (v - s0) for k, v in fixed_world.items()}

    names = ["shoulder", "elbow", "hand", *fixed_local] + (["wrist"] if wrist_id is not None else [])
    pts = {k: np.empty((n, 3)) for k in names}
    rot_r = np.empty((n, 3, 3))
    for k in range(n):
        arm.forward(q[k])
        for role in ("shoulder", "elbow", "hand"):
            pts[role][k] = arm.position(fid[role])
        if wrist_id is not None:
            pts["wrist"][k] = arm.position(wrist_id)
        p_r, rot_r[k] = arm.position(fid["shoulder"]), arm.rotation(fid["shoulder"])
        for key, loc in fixed_local.items():
            pts[key][k] = p_r + rot_r[k] @ loc
    hip_local = fixed_local["hip"]
    pts["floor_l"] = np.tile([s0[0], 0.0, -0.09 * scale], (n, 1))
    pts["floor_r"] = np.tile([s0[0], 0.0, 0.09 * scale], (n, 1))
    pts["hip_l"] = np.tile(s0 + r0 @ hip_local + [0.0, 0.0, -0.09 * scale], (n, 1))
    pts["hip_r"] = np.tile(s0 + r0 @ hip_local + [0.0, 0.0, 0.09 * scale], (n, 1))

    r = 0.01 * scale
    fore = PROSTHESIS_COLOR if prosthetic else HUMAN_COLOR
    segments = [
        Segment("leg_left", "floor_l", "hip_l", 6 * r, HUMAN_COLOR),
        Segment("leg_right", "floor_r", "hip_r", 6 * r, HUMAN_COLOR),
        Segment("trunk", "hip", "neck", 12 * r, HUMAN_COLOR),
        Segment("shoulders", "sound_shoulder", "shoulder", 4 * r, HUMAN_COLOR),
        Segment("sound_upper_arm", "sound_shoulder", "sound_elbow", 4 * r, HUMAN_COLOR),
        Segment("sound_forearm", "sound_elbow", "sound_hand", 3.5 * r, HUMAN_COLOR),
        Segment("upper_arm", "shoulder", "elbow", 4.5 * r, HUMAN_COLOR),
    ]
    if wrist_id is not None:
        segments += [Segment("prosthetic_forearm", "elbow", "wrist", 4 * r, fore),
                     Segment("prosthetic_hand", "wrist", "hand", 3.5 * r, fore)]
    else:
        segments.append(Segment("prosthetic_forearm", "elbow", "hand", 4 * r, fore))
    markers = [Marker("head", "head", 10 * r, HUMAN_COLOR),
               Marker("shoulder_joint", "shoulder", 5 * r, JOINT_COLOR),
               Marker("elbow_joint", "elbow", 4.8 * r, fore),
               Marker("hand_point", "hand", 4 * r, fore)]
    appear = {}
    if aim_index is not None:
        # The line is fixed in {R}: store its end points in {R} and move them with the trunk.
        s_k, h_k, rr = pts["shoulder"][aim_index], pts["hand"][aim_index], rot_r[aim_index]
        end_local = rr.T @ (2.0 * (h_k - s_k))
        pts["aim_start"] = pts["shoulder"].copy()
        pts["aim_end"] = pts["shoulder"] + np.einsum("kij,j->ki", rot_r, end_local)
        segments.append(Segment("aim_line", "aim_start", "aim_end", 0.4 * r, AIM_COLOR))
        appear["aim_line"] = float(t[aim_index])
    bodies = _model_bodies(arm, q, prosthetic)
    if bodies:  # the model's own geometry replaces the stick figure
        segments = [seg for seg in segments if seg.name == "aim_line"]
        markers = [Marker("hand_point", "hand", 1.5 * r, AIM_COLOR if aim_index is not None else fore)]
    label = f"model {arm.model.name}" + (f", subject {arm.subject.name}" if arm.subject is not None else "")
    return Skeleton(t, pts, segments, markers, trace="hand", appear=appear, floor=0.0, label=label,
                    side=1.0 if s0[2] >= 0 else -1.0, bodies=bodies)


def _model_bodies(arm: ArmModel, q: np.ndarray, prosthetic: bool) -> list[Body]:
    """The model's visual geometry (none without URDF text or when it has no ``<visual>``)."""
    if arm.urdf is None:
        return []
    visual = arm.visual_model
    return geometry_bodies(arm.model, visual, q, prosthetic_color=prosthetic) if visual.ngeoms else []


def _elbow_from_qe(acromion: np.ndarray, upper_arm: np.ndarray, hand: np.ndarray, q_e: np.ndarray,
                   l_l: float) -> np.ndarray:
    """Elbow (N,3) for a recorded prosthetic trial, in the plane of acromion A, upper-arm tracker
    U and hand H, on U's side of the line A-H, with |EH| = l_l and the elbow angle q_e
    (0 = straight; interior angle AEH = pi - q_e). The shoulder is approximated by A.

    Law of sines in triangle A-E-H: sin(angle at A) = l_l sin(q_e) / |AH|; the angle at H is
    q_e - angle at A. Where no triangle exists (|AH| too short for l_l and q_e), E is placed at
    that limit, angle at A = 90 deg.
    """
    ah = hand - acromion
    d = np.linalg.norm(ah, axis=1, keepdims=True)
    u_ha = -ah / d  # from H towards A
    au = upper_arm - acromion
    side = au - np.sum(au * -u_ha, axis=1, keepdims=True) * -u_ha  # part of A->U normal to A->H
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-12)
    sin_a = np.minimum(l_l * np.abs(np.sin(q_e))[:, None] / d, 1.0)
    ang_h = np.maximum(np.abs(q_e)[:, None] - np.arcsin(sin_a), 0.0)
    return hand + l_l * (np.cos(ang_h) * u_ha + np.sin(ang_h) * side)


def trial_skeleton(trial: Trial, subject: Subject | None = None) -> Skeleton:
    """Skeleton of a recorded (or simulated) :class:`Trial`, from its log-frame tracker points.

    Markers: hand, C7, acromion and upper-arm trackers (and the forearm tracker of AB trials).
    Segments: C7-acromion (shoulder girdle), acromion-elbow (upper arm; the acromion stands in
    for the shoulder joint centre, a few cm above it) and elbow-hand (prosthesis colour in
    prosthetic trials). The elbow is rebuilt from the logged elbow angle (``-qE``) and the
    subject's ``l_l`` (:func:`_elbow_from_qe`); in AB trials, which have no qE, it is placed
    ``l_u`` from the acromion along the acromion->upper-arm-tracker direction. Without a subject
    no elbow is drawn. The aim line (acromion through hand at the first enabled sample) appears at
    switch-on. Points are converted to the standing frame (``LOG_TO_STANDING``). Tracker dropouts
    and absurd coordinates are bridged first (:func:`toolkit.recordings.tracker_quality.bridged`,
    with a warning): the viewer never receives them.
    """
    trial, quality = bridged(trial)
    warn(trial, quality)
    to_std = lambda p: np.asarray(p, dtype=float) @ LOG_TO_STANDING.T  # noqa: E731
    pts = {"hand": to_std(trial.hand), "c7": to_std(trial.c7), "acromion": to_std(trial.acromion),
           "upper_arm_tracker": to_std(trial.upper_arm.position)}
    markers = [Marker("hand_point", "hand", 0.03, PROSTHESIS_COLOR if trial.is_prosthetic else HUMAN_COLOR),
               Marker("c7_tracker", "c7", 0.03, TRACKER_COLOR),
               Marker("acromion_tracker", "acromion", 0.03, TRACKER_COLOR),
               Marker("upper_arm_tracker", "upper_arm_tracker", 0.03, TRACKER_COLOR)]
    if "forearm" in trial.trackers:
        pts["forearm_tracker"] = to_std(trial.trackers["forearm"].position)
        markers.append(Marker("forearm_tracker", "forearm_tracker", 0.03, TRACKER_COLOR))
    # Sticks thinner than the tracker markers, which sit on the skin.
    segments = [Segment("shoulders", "c7", "acromion", 0.015, HUMAN_COLOR)]
    if subject is not None:
        if trial.elbow_angle is not None:
            pts["elbow"] = _elbow_from_qe(pts["acromion"], pts["upper_arm_tracker"], pts["hand"],
                                          -np.asarray(trial.elbow_angle, dtype=float), subject.l_l)
        else:
            au = pts["upper_arm_tracker"] - pts["acromion"]
            pts["elbow"] = pts["acromion"] + subject.l_u * au / np.linalg.norm(au, axis=1, keepdims=True)
        fore = PROSTHESIS_COLOR if trial.is_prosthetic else HUMAN_COLOR
        segments += [Segment("upper_arm", "acromion", "elbow", 0.02, HUMAN_COLOR),
                     Segment("forearm", "elbow", "hand", 0.025, fore)]
        markers.append(Marker("elbow_joint", "elbow", 0.032, fore))
    appear = {}
    if trial.enable is not None and np.any(trial.enable):
        k = int(np.argmax(trial.enable))
        direction = pts["hand"][k] - pts["acromion"][k]
        pts["aim_start"] = np.tile(pts["acromion"][k], (trial.n, 1))
        pts["aim_end"] = np.tile(pts["acromion"][k] + 2.0 * direction, (trial.n, 1))
        segments.append(Segment("aim_line", "aim_start", "aim_end", 0.004, AIM_COLOR))
        appear["aim_line"] = float(trial.t[k])
    label = f"{trial.subject or 'trial'} {trial.modality} {trial.target}"
    if trial.source is not None:
        label += f" ({Path(trial.source).name})"
    side = 1.0 if np.mean(pts["acromion"][:, 2] - pts["c7"][:, 2]) >= 0 else -1.0
    return Skeleton(trial.t, pts, segments, markers, trace="hand", appear=appear, floor=None, label=label,
                    side=side)

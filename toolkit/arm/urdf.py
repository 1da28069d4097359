"""Per-subject URDF of a standing human with a transhumeral prosthesis, and URDF validation.

Frame convention (world = "standing frame"): origin on the floor below the hip joint centre,
x forward, y up, z to the subject's right. At q = 0 the trunk is upright and the arm hangs
straight down (-y); every link frame is then aligned with the world.

Chain (joint -> child link):

    base --trunk_flexion--> trunk_flexion_link --trunk_lateral_bend--> trunk_lateral_bend_link
         --trunk_rotation--> trunk  (fixed frame: c7)
    trunk --girdle_protraction (y)--> clavicle --girdle_elevation (x)--> scapula
         (fixed frames: shoulder = {R}, acromion)
    scapula --shoulder_rotation (y)--> --shoulder_abduction (x)--> --shoulder_flexion (z)--> upper_arm
    upper_arm (fixed frame: elbow) --elbow_flexion--> forearm --wrist_rotation | wrist (fixed)-->
         prosthetic_hand (fixed frame: hand = grasp point)

The shoulder girdle (:mod:`toolkit.arm.girdle`) turns at the sternoclavicular centre and
carries the shoulder centre, {R} and the acromion; at q = 0 it is where the trunk-fixed shoulder
was. The shoulder follows the paper's Y-X-Z sequence in {R}: the last joint (``shoulder_flexion``)
turns about the upper arm's own z axis, the same axis as ``elbow_flexion``, so together they
move the hand in the shoulder-elbow-hand plane: the plane of the planar synergy.

Signs: positive trunk_flexion leans forward, positive trunk_lateral_bend bends towards the
prosthetic side, positive trunk_rotation brings the prosthetic shoulder forward, positive
shoulder_rotation is internal rotation, positive shoulder_abduction lifts the arm sideways,
positive shoulder_flexion lifts it forwards, positive elbow_flexion flexes (0 = straight).
A left-side model is the mirror image (z -> -z) of the right-side one at the same q.

Geometry: every body has the same primitives as ``<visual>`` and ``<collision>`` (cylinders,
boxes, spheres), sized from the subject: the trunk (a box between two vertical cylinders: a
rounded cross-section), pelvis and legs, head and neck, the sound arm
(fixed, hanging), the upper arm and the prosthetic forearm and hand. Segment diameters are the
subject's ``upper_arm_width``/``forearm_width`` where measured (VRProEP ``userInfo.json``), else
the ratios of :data:`GEOMETRY_RATIOS`. Material ``human`` (blue) and ``prosthesis`` (orange) tell
the two apart. Bodies without joints of their own hang on fixed joints: ``pelvis`` (legs) on
``base``, ``head`` and ``sound_arm`` on ``trunk``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from toolkit.arm import anthropometry as anth
from toolkit.arm.girdle import GIRDLE_JOINTS, GIRDLE_LIMITS
from toolkit.arm.prosthesis import PAPER_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import ModelError
from toolkit.io.atomic import write_atomic

_DEG = math.pi / 180.0

# Human ranges of motion, rad (lower, upper). Shoulder: AAOS values in method.md section 7
# (flexion 180 / extension 60, abduction 180, internal 70 / external 90 rotation); the 30 deg
# of adduction is not in that table and lets the arm cross in front of the body.
# Trunk (thoracolumbar, Norkin & White): flexion 80 / extension 25, lateral bend 35, rotation 45.
HUMAN_LIMITS = {
    "trunk_flexion": (-25.0 * _DEG, 80.0 * _DEG),
    "trunk_lateral_bend": (-35.0 * _DEG, 35.0 * _DEG),
    "trunk_rotation": (-45.0 * _DEG, 45.0 * _DEG),
    "shoulder_rotation": (-90.0 * _DEG, 70.0 * _DEG),
    "shoulder_abduction": (-30.0 * _DEG, 180.0 * _DEG),
    "shoulder_flexion": (-60.0 * _DEG, 180.0 * _DEG),
} | GIRDLE_LIMITS  # the girdle's: toolkit.arm.girdle (Neumann 2010)
HUMAN_VELOCITY_LIMIT = 10.0  # rad/s, above the peak joint speeds of reaching
EFFORT = {"trunk": 300.0, "girdle": 120.0, "shoulder": 120.0, "prosthesis": 40.0}  # N m

TRUNK_JOINTS = ("trunk_flexion", "trunk_lateral_bend", "trunk_rotation")
SHOULDER_JOINTS = ("shoulder_rotation", "shoulder_abduction", "shoulder_flexion")
ELBOW_JOINT = "elbow_flexion"
WRIST_JOINT = "wrist_rotation"
FRAMES = ("shoulder", "elbow", "hand", "c7", "acromion")

# Geometry, as fractions of height. Chest and hip breadth: Drillis & Contini (1966). Chest depth
# (spine to sternum at nipple level): 0.11, the ratio to stature in the body-dimension data of
# Heinz et al. (2003, J. Stat. Educ. 11(2), "bdims", 507 adults; 0.09-0.12 in the men's rows,
# e.g. 17.7 cm at 1.74 m, 0.108 averaged over the first ten); the 0.14 used before put the
# trunk's front 5 cm ahead of a real one at 1.75 m. The trunk's cross-section is a stadium of that
# depth and breadth (:func:`_stadium`): a torso is rounded at the sides, and a box's front corners
# stood where the forearm lies at Start. The rest are approximations for display and clearance
# (not measurements): head radius, neck and leg radii, and the segment diameters used when the
# subject gives none.
GEOMETRY_RATIOS = {
    "chest_breadth": 0.174, "hip_breadth": 0.191, "chest_depth": 0.11, "head_radius": 0.045,
    "neck_radius": 0.03, "leg_radius": 0.04, "pelvis_below_hip": 0.08, "pelvis_above_hip": 0.04,
    "upper_arm_diameter": 0.055, "forearm_diameter": 0.05, "hand_breadth": 0.05, "hand_thickness": 0.015,
}
HUMAN_RGBA = (79 / 255, 124 / 255, 192 / 255, 1.0)  # 0x4F7CC0
PROSTHESIS_RGBA = (1.0, 127 / 255, 14 / 255, 1.0)  # 0xFF7F0E
PROSTHETIC_LINKS = ("forearm", "prosthetic_hand")
"""Links that carry prosthesis geometry (material ``prosthesis``)."""

# Right-side axes. A left model mirrors the geometry with M = diag(1, 1, -1); a rotation about
# axis a then becomes a rotation about -M a by the same angle, which keeps every sign above.
_AXES = {
    "trunk_flexion": (0.0, 0.0, -1.0),
    "trunk_lateral_bend": (1.0, 0.0, 0.0),
    "trunk_rotation": (0.0, 1.0, 0.0),
    "girdle_protraction": (0.0, 1.0, 0.0),
    "girdle_elevation": (-1.0, 0.0, 0.0),
    "shoulder_rotation": (0.0, 1.0, 0.0),
    "shoulder_abduction": (-1.0, 0.0, 0.0),
    "shoulder_flexion": (0.0, 0.0, 1.0),
    "elbow_flexion": (0.0, 0.0, 1.0),
    "wrist_rotation": (0.0, -1.0, 0.0),  # about the forearm axis, pointing distally
}


def _num(x: float) -> str:
    """Deterministic text for a float: 15 significant digits, no negative zero."""
    s = format(float(x), ".15g")
    return "0" if s in ("-0", "0") else s


def _vec(v) -> str:
    return " ".join(_num(c) for c in v)


@dataclass(frozen=True)
class _Shape:
    """One primitive in its link frame (before mirroring): ``box`` (size x y z), ``cylinder``
    (radius, length; axis along the link's y), or ``sphere`` (radius); ``at`` its centre, m."""

    kind: str
    dims: tuple[float, ...]
    at: tuple[float, float, float]
    material: str = "human"


def _rod(radius: float, top: float, bottom: float, x: float = 0.0, z: float = 0.0, material: str = "human") -> _Shape:
    """Cylinder along y from ``top`` down to ``bottom`` (link-frame y, m)."""
    return _Shape("cylinder", (radius, top - bottom), (x, 0.5 * (top + bottom), z), material)


def _stadium(depth: float, breadth: float, height: float, x: float) -> tuple[_Shape, ...]:
    """Vertical prism from y = 0 up to ``height`` whose cross-section is a stadium ``depth`` (x) by
    ``breadth`` (z) centred on (``x``, z = 0): a box of the full depth between two cylinders of
    radius ``depth / 2``, so the sides are rounded as a torso's are (no front corners)."""
    r = 0.5 * depth
    half = 0.5 * breadth - r
    y = 0.5 * height
    return (_Shape("box", (depth, height, 2.0 * half), (x, y, 0.0)),
            _Shape("cylinder", (r, height), (x, y, half)), _Shape("cylinder", (r, height), (x, y, -half)))


@dataclass(frozen=True)
class _Inertial:
    mass: float
    com: tuple[float, float, float]
    diag: tuple[float, float, float]  # Ixx, Iyy, Izz about the CoM, link axes


def _segment(ratios: anth.SegmentRatios, mass: float, length: float, com_down: float) -> _Inertial:
    """Segment along -y of its link: CoM ``com_down`` below the link origin, de Leva radii.

    Sagittal radius about x (antero-posterior axis), longitudinal about y, transverse about z.
    """
    return _Inertial(
        mass=mass,
        com=(0.0, -com_down, 0.0),
        diag=(
            mass * (ratios.r_sagittal * length) ** 2,
            mass * (ratios.r_longitudinal * length) ** 2,
            mass * (ratios.r_transverse * length) ** 2,
        ),
    )


class _Writer:
    """Accumulates URDF elements for one side; mirrors positions and axes for the left side."""

    def __init__(self, name: str, left: bool) -> None:
        self.left = left
        self.lines = [
            '<?xml version="1.0"?>',
            "<!-- Generated by synergy-toolkit (toolkit.arm.urdf.build_urdf); do not edit by hand. -->",
            f"<robot name={quoteattr(name)}>",  # the subject's name may hold quotes or '&'
            f'  <material name="human"><color rgba="{_vec(HUMAN_RGBA)}"/></material>',
            f'  <material name="prosthesis"><color rgba="{_vec(PROSTHESIS_RGBA)}"/></material>',
        ]

    def pos(self, p) -> tuple:
        return (p[0], p[1], -p[2]) if self.left else tuple(p)

    def axis(self, a) -> tuple:
        return (-a[0], -a[1], a[2]) if self.left else tuple(a)

    def link(self, name: str, inertial: _Inertial | None = None, shapes: tuple[_Shape, ...] = ()) -> None:
        if inertial is None and not shapes:
            self.lines.append(f'  <link name="{name}"/>')
            return
        self.lines.append(f'  <link name="{name}">')
        if inertial is not None:
            ixx, iyy, izz = inertial.diag
            self.lines += [
                "    <inertial>",
                f'      <origin xyz="{_vec(self.pos(inertial.com))}" rpy="0 0 0"/>',
                f'      <mass value="{_num(inertial.mass)}"/>',
                f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" izz="{_num(izz)}"/>',
                "    </inertial>",
            ]
        for k, shape in enumerate(shapes):
            if shape.kind == "box":
                geom, rpy = f'<box size="{_vec(shape.dims)}"/>', "0 0 0"
            elif shape.kind == "cylinder":  # URDF cylinders lie along z: a quarter turn about x
                geom, rpy = f'<cylinder radius="{_num(shape.dims[0])}" length="{_num(shape.dims[1])}"/>', (
                    f"{_num(math.pi / 2)} 0 0")
            else:
                geom, rpy = f'<sphere radius="{_num(shape.dims[0])}"/>', "0 0 0"
            origin = f'<origin xyz="{_vec(self.pos(shape.at))}" rpy="{rpy}"/>'
            for element in ("visual", "collision"):
                self.lines += [
                    f'    <{element} name="{name}_{k}">',
                    f"      {origin}",
                    f"      <geometry>{geom}</geometry>",
                ]
                if element == "visual":
                    self.lines.append(f'      <material name="{shape.material}"/>')
                self.lines.append(f"    </{element}>")
        self.lines.append("  </link>")

    def joint(self, name, kind, parent, child, xyz, axis=None, limits=None, effort=0.0) -> None:
        self.lines += [
            f'  <joint name="{name}" type="{kind}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_vec(self.pos(xyz))}" rpy="0 0 0"/>',
        ]
        if axis is not None:
            lower, upper, velocity = limits
            self.lines += [
                f'    <axis xyz="{_vec(self.axis(axis))}"/>',
                f'    <limit lower="{_num(lower)}" upper="{_num(upper)}" velocity="{_num(velocity)}"'
                f' effort="{_num(effort)}"/>',
            ]
        self.lines.append("  </joint>")

    def text(self) -> str:
        return "\n".join([*self.lines, "</robot>", ""])


def build_urdf(subject: Subject, prosthesis: Prosthesis = PAPER_ELBOW) -> str:
    """URDF text of ``subject`` standing, with ``prosthesis`` on ``subject.side``.

    Deterministic: identical input gives identical text. The result is validated with
    :func:`validate_urdf` before it is returned.
    """
    if not isinstance(subject, Subject):
        raise ModelError(f"subject: expected a toolkit Subject, got {type(subject).__name__}")
    if not isinstance(prosthesis, Prosthesis):
        raise ModelError(f"prosthesis: expected a toolkit Prosthesis, got {type(prosthesis).__name__}")
    h, mass, table = subject.height, subject.body_mass, subject.table
    l_u, l_f, l_h = subject.upper_arm_length, subject.forearm_length, subject.hand_length
    hip_y = anth.HIP_HEIGHT * h
    # Shoulder joint centre relative to the hip pivot; the prosthetic side is +z before mirroring.
    shoulder = (0.0, (anth.ACROMION_HEIGHT - anth.SHOULDER_BELOW_ACROMION) * h - hip_y,
                0.5 * anth.BIACROMIAL_WIDTH * h)
    acromion = (0.0, anth.ACROMION_HEIGHT * h - hip_y, shoulder[2])
    c7 = (-anth.C7_BEHIND_SHOULDER * h, anth.C7_HEIGHT * h - hip_y, 0.0)

    g = {k: v * h for k, v in GEOMETRY_RATIOS.items()}
    r_u = 0.5 * (subject.upper_arm_width or g["upper_arm_diameter"])
    r_f = 0.5 * (subject.forearm_width or g["forearm_diameter"])
    # Trunk and pelvis boxes: the back face passes through C7, the trunk reaches up to C7's height.
    body_x = c7[0] + 0.5 * g["chest_depth"]
    hand_box = (g["hand_breadth"], l_h, g["hand_thickness"])  # palm facing the body when hanging

    w = _Writer(f"synergy_{subject.name}_{subject.side}", left=subject.side == "left")
    w.link("base")
    w.joint("pelvis_frame", "fixed", "base", "pelvis", (0.0, hip_y, 0.0))
    leg_z = 0.25 * g["hip_breadth"]
    w.link("pelvis", shapes=(
        _Shape("box", (g["chest_depth"], g["pelvis_below_hip"] + g["pelvis_above_hip"], g["hip_breadth"]),
               (body_x, 0.5 * (g["pelvis_above_hip"] - g["pelvis_below_hip"]), 0.0)),
        _rod(g["leg_radius"], 0.0, -hip_y, body_x, leg_z),
        _rod(g["leg_radius"], 0.0, -hip_y, body_x, -leg_z),
    ))
    human = lambda j: (*HUMAN_LIMITS[j], HUMAN_VELOCITY_LIMIT)  # noqa: E731
    w.joint("trunk_flexion", "revolute", "base", "trunk_flexion_link", (0.0, hip_y, 0.0),
            _AXES["trunk_flexion"], human("trunk_flexion"), EFFORT["trunk"])
    w.link("trunk_flexion_link")
    w.joint("trunk_lateral_bend", "revolute", "trunk_flexion_link", "trunk_lateral_bend_link", (0, 0, 0),
            _AXES["trunk_lateral_bend"], human("trunk_lateral_bend"), EFFORT["trunk"])
    w.link("trunk_lateral_bend_link")
    w.joint("trunk_rotation", "revolute", "trunk_lateral_bend_link", "trunk", (0, 0, 0),
            _AXES["trunk_rotation"], human("trunk_rotation"), EFFORT["trunk"])
    trunk_len = table["trunk"].length * h
    # de Leva's trunk CoM is measured from cervicale (top) towards the hips.
    trunk = _segment(table["trunk"], table["trunk"].mass * mass, trunk_len, 0.0)
    w.link("trunk", _Inertial(trunk.mass, (0.0, (1.0 - table["trunk"].com) * trunk_len, 0.0), trunk.diag),
           _stadium(g["chest_depth"], g["chest_breadth"], c7[1], body_x))
    w.joint("c7_frame", "fixed", "trunk", "c7", c7)
    w.link("c7")
    # The girdle's pivot: the sternoclavicular centre; the shoulder and acromion hang on the scapula.
    sc = (shoulder[0] + anth.SC_IN_FRONT_OF_SHOULDER * h, acromion[1] - anth.SC_BELOW_ACROMION * h,
          anth.SC_FROM_MIDLINE * h)
    w.joint(GIRDLE_JOINTS[0], "revolute", "trunk", "clavicle", sc, _AXES[GIRDLE_JOINTS[0]], human(GIRDLE_JOINTS[0]),
            EFFORT["girdle"])
    w.link("clavicle")
    w.joint(GIRDLE_JOINTS[1], "revolute", "clavicle", "scapula", (0, 0, 0), _AXES[GIRDLE_JOINTS[1]],
            human(GIRDLE_JOINTS[1]), EFFORT["girdle"])
    w.link("scapula")
    on_scapula = (shoulder[0] - sc[0], shoulder[1] - sc[1], shoulder[2] - sc[2])  # the shoulder from the pivot
    for name, xyz in (("shoulder", on_scapula), ("acromion", (on_scapula[0], acromion[1] - sc[1], on_scapula[2]))):
        w.joint(f"{name}_frame", "fixed", "scapula", name, xyz)
        w.link(name)
    head_y = h - hip_y - g["head_radius"] - c7[1]  # head centre above the top of the trunk
    w.joint("head_frame", "fixed", "trunk", "head", (0.0, c7[1], 0.0))
    w.link("head", shapes=(_rod(g["neck_radius"], head_y, 0.0), _Shape("sphere", (g["head_radius"],), (0, head_y, 0))))
    w.joint("sound_arm_frame", "fixed", "trunk", "sound_arm", (shoulder[0], shoulder[1], -shoulder[2]))
    w.link("sound_arm", shapes=(
        _rod(r_u, 0.0, -l_u), _rod(r_f, -l_u, -l_u - l_f),
        _Shape("box", hand_box, (0.0, -l_u - l_f - 0.5 * l_h, 0.0)),
    ))

    parent, xyz = "scapula", on_scapula
    for joint in SHOULDER_JOINTS:
        child = "upper_arm" if joint == "shoulder_flexion" else f"{joint}_link"
        w.joint(joint, "revolute", parent, child, xyz, _AXES[joint], human(joint), EFFORT["shoulder"])
        if child != "upper_arm":
            w.link(child)
        parent, xyz = child, (0.0, 0.0, 0.0)
    ua = table["upper_arm"]
    w.link("upper_arm", _segment(ua, ua.mass * mass, l_u, ua.com * l_u), (_rod(r_u, 0.0, -l_u),))
    w.joint("elbow_frame", "fixed", "upper_arm", "elbow", (0.0, -l_u, 0.0))
    w.link("elbow")

    w.joint(ELBOW_JOINT, "revolute", "upper_arm", "forearm", (0.0, -l_u, 0.0), _AXES[ELBOW_JOINT],
            (prosthesis.elbow_min, prosthesis.elbow_max, prosthesis.elbow_velocity_limit),
            EFFORT["prosthesis"])
    fa, hd = table["forearm"], table["hand"]
    w.link("forearm", _segment(fa, prosthesis.forearm_mass, l_f, fa.com * l_f),
           (_rod(r_f, 0.0, -l_f, material="prosthesis"),))
    if prosthesis.wrist:
        w.joint(WRIST_JOINT, "revolute", "forearm", "prosthetic_hand", (0.0, -l_f, 0.0), _AXES[WRIST_JOINT],
                (prosthesis.wrist_min, prosthesis.wrist_max, prosthesis.wrist_velocity_limit),
                EFFORT["prosthesis"])
    else:
        w.joint("wrist", "fixed", "forearm", "prosthetic_hand", (0.0, -l_f, 0.0))
    w.link("prosthetic_hand", _segment(hd, prosthesis.hand_mass, l_h, hd.com * l_h),
           (_Shape("box", hand_box, (0.0, -0.5 * l_h, 0.0), "prosthesis"),))
    # Grasp point: half the hand length beyond the wrist, as the VR platform placed it.
    w.joint("hand_frame", "fixed", "prosthetic_hand", "hand", (0.0, -0.5 * l_h, 0.0))
    w.link("hand")
    text = w.text()
    validate_urdf(text, source="build_urdf")
    return text


def write_urdf(subject: Subject, path: str | Path, prosthesis: Prosthesis = PAPER_ELBOW,
               force: bool = False) -> Path:
    """Write :func:`build_urdf` to ``path`` atomically; an existing file needs ``force``."""
    return write_atomic(path, build_urdf(subject, prosthesis), force=force)


# --- validation -------------------------------------------------------------------------------

_MOVING = ("revolute", "continuous", "prismatic")
_KINDS = (*_MOVING, "fixed", "floating", "planar")


def _floats(text: str | None, n: int, where: str, default: str) -> list[float]:
    parts = (text if text is not None else default).split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ModelError(f"{where}: {text!r} is not {n} numbers") from None
    if len(values) != n or not all(map(math.isfinite, values)):
        raise ModelError(f"{where}: {text!r} must be {n} finite numbers")
    return values


def validate_urdf(text: str, source: str = "URDF") -> ET.Element:
    """Check a URDF the way neither yourdfpy nor Pinocchio does, and return its XML root.

    Raises :class:`ModelError` naming the element for: duplicate link/joint names, joints whose
    parent or child link is missing, a child with two parents, no ``<link>`` at all, more than
    one root or none (a cycle), a moving joint whose axis is not a finite unit vector, limits
    that are not ordered or a non-positive velocity limit, an ``<inertial>`` without
    ``<origin>``, a non-positive or non-finite mass, and an inertia that is not positive
    definite or violates the triangle inequality (Ixx + Iyy >= Izz and permutations, principal
    moments). Time linear in the number of links and joints.
    """
    if not isinstance(text, (str, bytes)):
        raise ModelError(f"{source}: expected the URDF text (str), got {type(text).__name__}")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{source}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise ModelError(f"{source}: root element is <{root.tag}>, expected <robot>")
    links = [link.get("name") or "" for link in root.findall("link")]  # "": no name, rejected next
    joints = [joint.get("name") or "" for joint in root.findall("joint")]
    for tag, names in (("link", links), ("joint", joints)):
        if any(not n for n in names):
            raise ModelError(f"{source}: a <{tag}> has no name")
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise ModelError(f"{source}: duplicate {tag} name {n!r}")
            seen.add(n)
    link_set = set(links)
    for link_el in root.findall("link"):
        _check_inertial(link_el, source)
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name, kind = joint.get("name"), joint.get("type")
        where = f"{source}: joint {name!r}"
        if kind not in _KINDS:
            raise ModelError(f"{where}: type {kind!r} is not one of {', '.join(_KINDS)}")
        ends = {}
        for role in ("parent", "child"):
            end = joint.find(role)
            ln = end.get("link") if end is not None else None
            if ln is None or ln not in link_set:
                raise ModelError(f"{where}: {role} link {ln!r} does not exist")
            ends[role] = ln
        p, c = ends["parent"], ends["child"]
        if c in parent_of:
            raise ModelError(f"{where}: link {c!r} already has parent joint to {parent_of[c]!r}")
        parent_of[c] = p
        origin = joint.find("origin")
        if origin is not None:
            _floats(origin.get("xyz"), 3, f"{where} origin xyz", "0 0 0")
            _floats(origin.get("rpy"), 3, f"{where} origin rpy", "0 0 0")
        if kind in _MOVING:
            axis_el = joint.find("axis")
            axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, f"{where} axis", "1 0 0")
            norm = math.sqrt(sum(a * a for a in axis))
            if abs(norm - 1.0) > 1e-6:
                raise ModelError(f"{where}: axis {axis} has norm {norm:.6g}, expected 1")
        if kind in ("revolute", "prismatic"):
            limit = joint.find("limit")
            if limit is None:
                raise ModelError(f"{where}: a {kind} joint needs a <limit>")
            lo, hi, vel = (_floats(limit.get(k), 1, f"{where} limit {k}", d)[0]
                           for k, d in (("lower", "0"), ("upper", "0"), ("velocity", "nan")))
            if not lo < hi:
                raise ModelError(f"{where}: limit lower ({lo:g}) must be below upper ({hi:g})")
            if not vel > 0:
                raise ModelError(f"{where}: limit velocity {vel:g} must be positive")
    if not link_set:
        tags = sorted({f"<{el.tag}>" for el in root if isinstance(el.tag, str)})
        found = f" (it holds {', '.join(tags)})" if tags else " (it is empty)"
        raise ModelError(f"{source}: no <link> element directly under <robot>{found}; a URDF needs at least one")
    roots = link_set - set(parent_of)
    if not roots:  # every link is some joint's child: walking up from any link comes round again
        at, seen = links[0], set()
        while at not in seen:
            seen.add(at)
            at = parent_of[at]
        raise ModelError(f"{source}: expected one root link, found none: every link is a joint's child "
                         f"(a kinematic cycle through link {at!r})")
    if len(roots) != 1:
        raise ModelError(f"{source}: expected one root link, found {sorted(roots)}")
    # Every link must reach the root; each walk stops at a link already known to, so the whole
    # check visits each link once (a cycle never reaches the root).
    reaches_root = set(roots)
    for link in link_set:
        path, on_path, at = [], set(), link
        while at not in reaches_root:
            if at in on_path or at not in parent_of:
                raise ModelError(f"{source}: kinematic cycle through link {at!r}")
            path.append(at)
            on_path.add(at)
            at = parent_of[at]
        reaches_root.update(path)
    return root


def _check_inertial(link: ET.Element, source: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"{source}: link {link.get('name')!r} inertial"
    if inertial.find("origin") is None:
        raise ModelError(f"{where}: no <origin> (write one; adam-robotics needs it)")
    mass_el = inertial.find("mass")
    mass = _floats(mass_el.get("value") if mass_el is not None else None, 1, f"{where} mass", "nan")[0]
    if not mass > 0:
        raise ModelError(f"{where}: mass {mass:g} kg must be positive")
    el = inertial.find("inertia")
    if el is None:
        raise ModelError(f"{where}: no <inertia>")
    v = {k: _floats(el.get(k), 1, f"{where} {k}", "0")[0] for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0:
        raise ModelError(f"{where}: inertia is not positive definite (principal moments {moments.tolist()})")
    if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
        raise ModelError(f"{where}: principal moments {moments.tolist()} violate the triangle inequality")

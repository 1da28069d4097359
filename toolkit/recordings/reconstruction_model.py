"""The reconstruction's model: a subject's ``ArmModel`` whose base is carried by three pelvis
translations (:data:`PELVIS_JOINTS`), and the human elbow of able-bodied (AB) trials."""

from __future__ import annotations

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError

PELVIS_JOINTS = ("pelvis_x", "pelvis_y", "pelvis_z")
"""Prismatic joints (m, standing-frame axes) that carry the model's base in the reconstruction:
standing subjects shift their hips and bend their knees when they reach, and the platform's arm
followed the upper-arm tracker wherever the shoulder went."""
PELVIS_RANGE = 1.0
"""Pelvis translation range (m, each axis)."""


def _with_pelvis(text: str) -> str:
    """URDF ``text`` with the root link ``base`` carried by :data:`PELVIS_JOINTS` from a new root."""
    head, sep, tail = text.partition('  <link name="base"/>')
    if not sep:
        raise SynergyInputError("model: the toolkit URDF's root link 'base' was not found")
    lines = ['  <link name="floor"/>']
    parent = "floor"
    for name, axis in zip(PELVIS_JOINTS, ("1 0 0", "0 1 0", "0 0 1"), strict=True):
        child = "base" if name == PELVIS_JOINTS[-1] else f"{name}_link"
        lines += [f'  <joint name="{name}" type="prismatic">', f'    <parent link="{parent}"/>',
                  f'    <child link="{child}"/>', '    <origin xyz="0 0 0" rpy="0 0 0"/>',
                  f'    <axis xyz="{axis}"/>',
                  f'    <limit lower="{-PELVIS_RANGE:g}" upper="{PELVIS_RANGE:g}" velocity="10" effort="1000"/>',
                  "  </joint>"]
        if child != "base":
            lines.append(f'  <link name="{child}"/>')
        parent = child
    return head + "\n".join(lines) + "\n" + sep + tail


def reconstruction_model(subject: Subject, prosthesis: Prosthesis = VRPROEP_ELBOW) -> ArmModel:
    """``subject``'s model with ``prosthesis`` on ``subject.side``, its base carried by
    :data:`PELVIS_JOINTS` (in no joint group: they move {R} and the hand together, so the
    synergies ignore them)."""
    from toolkit.arm import urdf as _urdf
    from toolkit.arm.joints import default_groups
    text = _with_pelvis(_urdf.build_urdf(subject, prosthesis))
    model = ArmModel._load(text, source=f"subject {subject.name!r} (reconstruction)")
    return ArmModel(model, default_groups(list(model.names)[1:]), subject=subject, prosthesis=prosthesis,
                    urdf=text)



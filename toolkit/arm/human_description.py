"""example-robot-data's ``human_description`` as an :class:`~toolkit.arm.model.ArmModel`: where the
URDF is, which of its joints are trunk, shoulder and prosthesis, and which frames play {R}, elbow
and hand. One description for the tests, benchmarks and examples that run the toolkit on a model
it did not build.

The model is y-up with the arms hanging along -y at zero. Joint groups: ``trunk`` the lumbar and
thoracic joints (by default all five), ``shoulder`` the three ``<side>_shoulder_{Z,X,Y}`` joints,
``prosthesis`` the given distal joints (default the elbow flexion ``<side>_elbow_Z``); frames:
{R} = ``<side>_clavicle`` (moved by the trunk only: the clavicle joint stays at zero unless it
is put in a group), elbow = ``<side>_elbow_Z``, hand = ``<side>_hand``.
"""

from __future__ import annotations

import sysconfig
from collections.abc import Sequence
from pathlib import Path

from toolkit.arm.model import ArmModel
from toolkit.errors import ModelError

HUMAN_URDF = Path(sysconfig.get_paths()["purelib"]) / (
    "cmeel.prefix/share/example-robot-data/robots/human_description/robots/human.urdf")
"""The URDF installed by the ``example-robot-data`` wheel."""
TRUNK_JOINTS = ("middle_lumbar_Z", "middle_lumbar_X", "middle_thoracic_Z", "middle_thoracic_X", "middle_thoracic_Y")
"""All trunk joints between the pelvis and the clavicles, in q order."""
DISTAL_JOINTS = ("elbow_Z", "elbow_Y", "wrist_Z", "wrist_X")
"""Joints below the shoulder, without the side prefix: elbow flexion, forearm rotation, wrist."""
SIDES = ("left", "right")


def human_description_arm(prosthesis: Sequence[str] = ("elbow_Z",), trunk: Sequence[str] = TRUNK_JOINTS,
                          side: str = "left", urdf: str | Path = HUMAN_URDF) -> ArmModel:
    """ArmModel of one arm of example-robot-data's human (module docstring).

    ``prosthesis``: prosthetic joints among :data:`DISTAL_JOINTS` (side prefix added), e.g.
    ``("elbow_Z", "elbow_Y")`` for elbow + forearm rotation; ``trunk``: trunk joint names (full
    names, a subset of :data:`TRUNK_JOINTS`); ``side``: ``"left"`` or ``"right"``.
    """
    if side not in SIDES:
        raise ModelError(f"side: {side!r} is not one of {', '.join(SIDES)}")
    if isinstance(prosthesis, str) or not prosthesis:
        raise ModelError(f"prosthesis: expected a list of joints among {', '.join(DISTAL_JOINTS)}, got {prosthesis!r}")
    for j in prosthesis:
        if j not in DISTAL_JOINTS:
            raise ModelError(f"prosthesis: joint {j!r} is not one of {', '.join(DISTAL_JOINTS)}")
    if isinstance(trunk, str):
        raise ModelError(f"trunk: expected a list of joints among {', '.join(TRUNK_JOINTS)}, got {trunk!r}")
    for j in trunk:
        if j not in TRUNK_JOINTS:
            raise ModelError(f"trunk: joint {j!r} is not one of {', '.join(TRUNK_JOINTS)}")
    urdf = Path(urdf)
    if not urdf.is_file():
        raise ModelError(f"{urdf}: human_description URDF not found; it comes with the example-robot-data "
                         f"package (pip install example-robot-data)")
    groups = {"trunk": list(trunk), "shoulder": [f"{side}_shoulder_{a}" for a in "ZXY"],
              "prosthesis": [f"{side}_{j}" for j in prosthesis]}
    frames = {"shoulder": f"{side}_clavicle", "elbow": f"{side}_elbow_Z", "hand": f"{side}_hand"}
    return ArmModel.from_urdf(urdf, groups=groups, frames=frames)


__all__ = ["DISTAL_JOINTS", "HUMAN_URDF", "SIDES", "TRUNK_JOINTS", "human_description_arm"]

"""Description of the prosthesis attached to the upper arm: joint limits and masses.

Angles in radians, speeds in rad/s, masses in kg. The elbow angle is 0 at full extension and
positive in flexion. The optional wrist is a rotation (pronation/supination) about the forearm
axis; the grasp point lies on that axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from toolkit.arm.validation import finite_in_range
from toolkit.errors import ProsthesisError

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Prosthesis:
    """Prosthetic elbow (and optional wrist rotator) limits and segment masses.

    Defaults are the paper's elbow: range 5..140 deg (keeps away from the straight-arm
    singularity), 3 rad/s. ``VRPROEP_ELBOW`` is the VR platform's 0..145 deg elbow.
    """

    elbow_min: float = 5.0 * _DEG
    elbow_max: float = 140.0 * _DEG
    elbow_velocity_limit: float = 3.0
    wrist: bool = False
    wrist_min: float = -80.0 * _DEG
    wrist_max: float = 80.0 * _DEG
    wrist_velocity_limit: float = 3.0
    forearm_mass: float = 1.0
    hand_mass: float = 0.5
    name: str = "paper-elbow"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(
            self,
            "elbow_min",
            finite_in_range(ProsthesisError, "elbow_min", self.elbow_min, 0.0, math.pi, " rad"),
        )
        set_(
            self,
            "elbow_max",
            finite_in_range(ProsthesisError, "elbow_max", self.elbow_max, 0.0, math.pi, " rad"),
        )
        if not self.elbow_min < self.elbow_max:
            raise ProsthesisError(
                f"elbow_min ({self.elbow_min:g} rad) must be below elbow_max ({self.elbow_max:g} rad)"
            )
        set_(
            self,
            "wrist_min",
            finite_in_range(ProsthesisError, "wrist_min", self.wrist_min, -math.pi, math.pi, " rad"),
        )
        set_(
            self,
            "wrist_max",
            finite_in_range(ProsthesisError, "wrist_max", self.wrist_max, -math.pi, math.pi, " rad"),
        )
        if not self.wrist_min < self.wrist_max:
            raise ProsthesisError(
                f"wrist_min ({self.wrist_min:g} rad) must be below wrist_max ({self.wrist_max:g} rad)"
            )
        for field in ("elbow_velocity_limit", "wrist_velocity_limit"):
            set_(
                self,
                field,
                finite_in_range(ProsthesisError, field, getattr(self, field), 1e-3, 100.0, " rad/s"),
            )
        for field in ("forearm_mass", "hand_mass"):
            set_(
                self, field, finite_in_range(ProsthesisError, field, getattr(self, field), 1e-3, 20.0, " kg")
            )
        if not isinstance(self.wrist, bool):
            raise ProsthesisError(f"wrist: expected True or False, got {self.wrist!r}")


PAPER_ELBOW = Prosthesis()
# The VR platform's elbow (data README): reference saturated to 0..145 deg flexion. Its logs show
# elbow speeds up to about 4 rad/s, so the platform's velocity limit is set well above that.
VRPROEP_ELBOW = Prosthesis(
    elbow_min=0.0, elbow_max=145.0 * _DEG, elbow_velocity_limit=20.0, name="vrproep-elbow"
)
# An able-bodied subject's elbow as a joint of the same model (AB reaches, AB reconstructions):
# 0..150 deg, the AAOS range of active flexion.
HUMAN_ELBOW = Prosthesis(
    elbow_min=0.0, elbow_max=150.0 * _DEG, elbow_velocity_limit=10.0, name="human-elbow"
)

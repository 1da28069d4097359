"""The experiment's target positions (method.md section 5) for a subject, in the standing frame.

Standing frame (the model world of :mod:`toolkit.arm.urdf`): origin on the floor below the hip joint
centre, x forward, y up, z to the subject's right (prosthetic side). The table gives each
position relative to the *initial standing position*, with ``h`` the height and ``l`` the arm
length::

    target   x        y        z (m)
    start    0.5 l    0.5 h    0
    close    0.75 l   0.65 h   +0.12
    mid      1.0 l    0.65 h   -0.12
    far      1.5 l    0.65 h   0
    high     1.0 l    0.9 h    0

What the recorded data (subject S1 of the shared VRProEP logs, h = 1.65 m) says, measured with
the hand positions at release of the 40 AB trials (log world: y up, subject faces -x):

- **Arm length.** A least-squares fit of ``x_log = X0 - a_i l`` over the four targets gives
  ``l = 0.5915 m`` (residual 5 mm). ``l_u + l_l = 0.28 + 0.23 + 0.165 / 2 = 0.5925 m`` (shoulder to
  grasp point, :func:`arm_length`); ``l_u + forearm = 0.51`` and ``l_u + forearm + hand = 0.675``
  do not fit.
- **Origin.** Not the shoulder: the Far and High targets lie 0.175 m medial of the acromion
  tracker, Close and Mid +/-0.12 m about that same mid-line (``z`` of the table = the subject's
  right). The origin is a mid-line point ``X0`` 0.145 m behind the acromion tracker (0.088 h) and
  0.04 m behind the C7 tracker at the start of the trial: the standing position (feet), not
  a trunk landmark. In the toolkit's model the acromion and the hip lie on one vertical, so the
  table's origin is placed :data:`ORIGIN_BEHIND_ACROMION` ``* h`` behind it (``origin="vrproep"``,
  the default); ``origin="hip"`` uses the standing-frame origin itself.
- **Heights.** Hand heights at release are ``0.65 h + 0.030 m`` (Close/Mid/Far) and
  ``0.9 h + 0.026 m`` (High): the grasp point sits about 3 cm above the table's height (the
  object's half size). The table's values are used unchanged.
- **Start.** The grasp position of S1 is 0.59 l forward and 0.59 h high, 0.03 m right of the
  mid-line, not (0.5 l, 0.5 h, 0): the table's note ("upper arm down, elbow at 90 deg")
  describes the data better than its numbers. Simulated reaches therefore start from that
  posture (upper arm tilted as S1-S3's reconstructed grasps) with the forearm turned in to the
  mid-line (:func:`planners.reach.start_posture`; for S1's lengths: 0.300 m forward, 0.984 m
  high, z = 0, against 0.351, 0.975 and 0.03 m measured); :func:`target_position` still returns the table's Start.
"""

from __future__ import annotations

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError
from toolkit.protocol import TARGET_TABLE, TARGETS

TARGET_NAMES = TARGETS
"""The four reach targets, in the log's ``loc`` order (0 close, 1 mid, 2 far, 3 high)."""
ORIGIN_BEHIND_ACROMION = 0.088
"""Distance of the table's origin behind the acromion, as a fraction of height (S1 data: 0.145 m
for h = 1.65 m; module docstring)."""
ORIGINS = ("vrproep", "hip")


def arm_length(subject: Subject) -> float:
    """The table's arm length ``l`` (m): shoulder joint centre to grasp point with the arm
    straight, ``l_u + l_l`` (S1 data fit: 0.5915 m vs 0.5925 m)."""
    return subject.l_u + subject.l_l


def parse_targets(spec: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Target names from ``"far"``, ``"far,close"``, ``"all"`` or a sequence; ``PlannerError`` on
    an unknown name or an empty list."""
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    names = [str(n).strip().lower() for n in names if str(n).strip()]
    if not names:
        raise PlannerError(
            f"target: expected one or more of {', '.join(TARGET_NAMES)} or 'all', got {spec!r}"
        )
    if names == ["all"]:
        return TARGET_NAMES
    for n in names:
        if n not in TARGET_NAMES:
            raise PlannerError(f"target: {n!r} is not one of {', '.join(TARGET_NAMES)} (or 'all')")
    return tuple(dict.fromkeys(names))


def target_origin(subject: Subject, origin: str = "vrproep") -> np.ndarray:
    """Standing-frame position (3,) m of the table's origin (the initial standing position)."""
    if origin not in ORIGINS:
        raise PlannerError(f"origin: {origin!r} is not one of {', '.join(ORIGINS)}")
    x0 = -ORIGIN_BEHIND_ACROMION * subject.height if origin == "vrproep" else 0.0
    return np.array([x0, 0.0, 0.0])


def target_position(subject: Subject, name: str, origin: str = "vrproep") -> np.ndarray:
    """Standing-frame position (3,) m of target ``name`` (``start`` or a reach target) for
    ``subject``. A left-side subject gets the mirror image (z -> -z), as the model does."""
    if not isinstance(subject, Subject):
        raise PlannerError(f"subject: expected a toolkit Subject, got {type(subject).__name__}")
    if name not in TARGET_TABLE:
        raise PlannerError(f"target: {name!r} is not one of {', '.join(TARGET_TABLE)}")
    fx, fy, z = TARGET_TABLE[name]
    side = -1.0 if subject.side == "left" else 1.0
    return target_origin(subject, origin) + np.array(
        [fx * arm_length(subject), fy * subject.height, side * z]
    )


def targets(subject: Subject, origin: str = "vrproep") -> dict[str, np.ndarray]:
    """All table positions (start and the four targets) in the standing frame, m."""
    return {name: target_position(subject, name, origin) for name in TARGET_TABLE}


def in_reference(model, q, point) -> np.ndarray:
    """A standing-frame point (3,) expressed in the model's {R} (``shoulder``) frame at ``q``:
    position relative to the shoulder joint centre, in {R} axes (m)."""
    o_r = model.frame_placement(q, "shoulder")
    return o_r.rotation.T @ (np.asarray(point, dtype=float) - o_r.translation)

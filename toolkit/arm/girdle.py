"""The shoulder girdle of the toolkit's human model: two joints at the sternoclavicular (SC) centre
that move the shoulder (glenohumeral) centre relative to the trunk, their limits, and their
coupling to the elevation of the upper arm.

Joints (the equivalent of a clavicle-scapula pair, as biomechanical shoulder models reduce it to
rotations at the SC joint): ``girdle_protraction`` about the trunk's vertical axis (positive: the
shoulder forwards; negative: retraction), then ``girdle_elevation`` about the clavicle's
antero-posterior axis (positive: the shoulder up; negative: depression). Both rotate everything
distal, so the shoulder frame {R}, the acromion and the arm move with them; C7 stays on the trunk.

Limits (:data:`GIRDLE_LIMITS`): SC protraction and retraction ~15-30 deg each, elevation ~45 deg,
depression ~10 deg (Neumann 2010, *Kinesiology of the Musculoskeletal System*, 2nd ed., ch. 5).

Coupling (:class:`GirdleCoupling`): the girdle follows the glenohumeral elevation ``e`` (the
angle of the upper arm from the girdle's down axis: ``cos e = cos(abduction) cos(flexion)`` for
the toolkit's Y-X-Z shoulder) past Inman's setting phase: ``angle = gain * ramp(e - ONSET)``,
clipped to the limits. Inman, Saunders & Abbott (1944, J. Bone Joint Surg. 26(1)) found little
scapular motion in the first ~30 deg of elevation and a 2:1 glenohumeral:scapulothoracic rhythm
beyond (a scapulothoracic gain of 0.5 per unit of glenohumeral elevation). Of that rotation,
the clavicle takes ~10-15 deg of elevation and ~15-30 deg of protraction/retraction over full arm
elevation (Ludewig et al. 2009, J. Bone Joint Surg. Am. 91(2)), i.e. over ~60 deg of
glenohumeral elevation past the onset (120 deg of arm elevation at 2:1): the bounds of
:data:`GAIN_RANGE`, and :data:`LITERATURE` uses 0.2 for both (12 deg there; Ludewig measured
retraction for elevation in the scapular plane, the default takes the protraction of a forward
reach). The gains are fitted per subject from the recordings by :mod:`planners.girdle`;
:data:`FIXED` (gains 0) keeps the shoulder fixed to the trunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from toolkit.errors import ModelError

_DEG = math.pi / 180.0

GIRDLE_JOINTS = ("girdle_protraction", "girdle_elevation")
"""The girdle's joints, in chain order (q order)."""
GIRDLE_LIMITS = {
    "girdle_protraction": (-30.0 * _DEG, 30.0 * _DEG),
    "girdle_elevation": (-10.0 * _DEG, 45.0 * _DEG),
}
"""Joint limits (rad): Neumann (2010), ch. 5 (module docstring)."""
ONSET = 30.0 * _DEG
"""Glenohumeral elevation (rad) before which the girdle stays put (Inman's setting phase)."""
BLEND = 10.0 * _DEG
"""Width (rad) over which the ramp's slope rises from 0 to 1 past :data:`ONSET` (a C1 ramp)."""
GAIN_RANGE = {"protraction": (-0.5, 0.5), "elevation": (0.0, 0.25)}
"""Accepted gains (rad of girdle per rad of glenohumeral elevation past the onset): the clavicle's
motion over full arm elevation (~60 deg of glenohumeral elevation past the onset), Ludewig et al.
(2009): protraction or retraction up to 30 deg (0.5), elevation up to 15 deg (0.25). Both are
within Inman's scapulothoracic share (0.5, the 2:1 rhythm)."""


def ramp(e: float) -> tuple[float, float]:
    """``ramp(e - ONSET)`` and its derivative: 0 below :data:`ONSET`, a parabola over
    :data:`BLEND`, then slope 1 (continuous with its derivative)."""
    x = e - ONSET
    if x <= 0.0:
        return 0.0, 0.0
    if x < BLEND:
        return 0.5 * x * x / BLEND, x / BLEND
    return x - 0.5 * BLEND, 1.0


def glenohumeral_elevation(abduction: float, flexion: float) -> tuple[float, float, float]:
    """Elevation ``e`` (rad) of the upper arm from the girdle's down axis for the toolkit's
    shoulder angles (``shoulder_rotation`` does not change it), and ``de/d abduction``,
    ``de/d flexion`` (0 where ``e`` is 0)."""
    cb, cc = math.cos(abduction), math.cos(flexion)
    c = cb * cc
    c = -1.0 if c < -1.0 else (1.0 if c > 1.0 else c)
    s = math.sqrt(1.0 - c * c)  # sin e, e in [0, pi]
    e = math.acos(c)
    if s < 1e-12:
        return e, 0.0, 0.0
    return e, math.sin(abduction) * cc / s, cb * math.sin(flexion) / s


@dataclass(frozen=True)
class GirdleCoupling:
    """The girdle's angles as gains times the ramp of the glenohumeral elevation (module
    docstring): ``protraction`` and ``elevation`` (rad per rad, within :data:`GAIN_RANGE`);
    ``source`` says where the gains come from (a fit, the literature, or fixed)."""

    protraction: float
    elevation: float
    source: str = "literature"

    def __post_init__(self) -> None:
        for name in ("protraction", "elevation"):
            v = getattr(self, name)
            lo, hi = GAIN_RANGE[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ModelError(f"girdle coupling {name}: {v!r} is not accepted; expected a gain in "
                                 f"[{lo:g}, {hi:g}] rad per rad of glenohumeral elevation")
        if not isinstance(self.source, str) or not self.source.strip():
            raise ModelError(f"girdle coupling source: expected a non-empty string, got {self.source!r}")

    @property
    def fixed(self) -> bool:
        """True when the girdle never moves (both gains 0)."""
        return self.protraction == 0.0 and self.elevation == 0.0

    def angles(self, e: float) -> tuple[float, float]:
        """(protraction, elevation) rad at glenohumeral elevation ``e`` rad, within the limits."""
        r, _ = ramp(e)
        return _clip("girdle_protraction", self.protraction * r), _clip("girdle_elevation", self.elevation * r)

    def slopes(self, e: float) -> tuple[float, float]:
        """d(protraction)/de and d(elevation)/de at ``e`` (0 where an angle is at its limit)."""
        r, dr = ramp(e)
        out = []
        for name, gain in (("girdle_protraction", self.protraction), ("girdle_elevation", self.elevation)):
            lo, hi = GIRDLE_LIMITS[name]
            out.append(gain * dr if lo < gain * r < hi else 0.0)
        return out[0], out[1]


def _clip(name: str, x: float) -> float:
    lo, hi = GIRDLE_LIMITS[name]
    return lo if x < lo else (hi if x > hi else x)


LITERATURE = GirdleCoupling(0.2, 0.2, "literature (Inman 1944, Ludewig et al. 2009)")
"""The literature's coupling (module docstring): the default of every toolkit model."""
FIXED = GirdleCoupling(0.0, 0.0, "fixed (shoulder centre fixed to the trunk)")
"""No girdle motion: the shoulder stays where the trunk holds it (the model before the girdle)."""

__all__ = ["BLEND", "FIXED", "GAIN_RANGE", "GIRDLE_JOINTS", "GIRDLE_LIMITS", "LITERATURE", "ONSET",
           "GirdleCoupling", "glenohumeral_elevation", "ramp"]

"""The general synergy's reach line in {R}: unit directions, targets given in {R} or in the world
seen from {R}, and the checks of the vectors that define a line
(:meth:`GeneralSynergy.engage <toolkit.synergy.general.GeneralSynergy.engage>`).
"""

from __future__ import annotations

import numpy as np

from toolkit.errors import FrameError, SynergyInputError

TARGET_FRAMES = ("shoulder", "world")
MIN_NORM = 1e-9  # m: shorter direction vectors are "zero length"
NO_ERROR = (0.0, 0.0, 0.0)  # the error term's scalars when there is none


def unit(v: np.ndarray, what: str) -> np.ndarray:
    """``v`` normalised; ``FrameError`` naming ``what`` if it is shorter than :data:`MIN_NORM`."""
    n = float(np.linalg.norm(v))
    if not n > MIN_NORM:
        raise FrameError(f"{what}: zero-length direction (|v| = {n:.3g} m); a reach line needs two distinct "
                         f"points or a non-zero direction vector")
    return v / n


def in_reference(target: np.ndarray, frame: str, rt: np.ndarray, p_r: np.ndarray) -> np.ndarray:
    """``target`` (given in ``frame``, one of :data:`TARGET_FRAMES`) in {R}: ``R^T (t - p_R)`` for a
    world target, as given for one in {R} (it moves with the trunk)."""
    return rt @ (target - p_r) if frame == "world" else target


def vector3(value, field: str) -> np.ndarray:
    """``value`` as 3 finite floats, or ``SynergyInputError`` naming ``field``."""
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SynergyInputError(f"{field}: expected 3 finite numbers, got {value!r}")
    return v

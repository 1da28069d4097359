"""The prosthetic joints' bounds over one control step of the general synergy, and the step's
result that names the binding ones.

A step's velocities ``qd_p`` are held to ``max(-v_max, (q_min - q_p)/dt) <= qd_p <= min(v_max,
(q_max - q_p)/dt)`` (:func:`velocity_bounds`), so that neither a velocity limit nor a position
limit is passed within the step; a bound that changes the solution is reported as ``(joint,
kind)``, kind one of :data:`LIMIT_KINDS` (:func:`active_bounds`), in :class:`SynergyStep`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple

import numpy as np

from toolkit.errors import SynergyInputError

LIMIT_KINDS = ("lower", "upper", "velocity_min", "velocity_max")
LIMIT_TOL = 1e-9  # rad: a measured prosthetic angle may sit this far outside its range


class SynergyStep(NamedTuple):
    """Result of one :meth:`GeneralSynergy.step <toolkit.synergy.general.GeneralSynergy.step>`.

    ``qd_p``: prosthetic joint velocities (rad/s), in ``GeneralSynergy.prosthetic_joints`` order.
    ``at_limit``: whether a bound changed the solution (then the hand leaves the line).
    ``active``: the binding bounds as ``(joint, kind)``, kind one of :data:`LIMIT_KINDS`
    (``lower``/``upper``: position limit reached within this step; ``velocity_min``/``velocity_max``).
    ``v_perp``: predicted perpendicular hand velocity ``P (J_u qd_u + J_p qd_p)`` in {R}, m/s.
    ``e_perp``: perpendicular hand position error from the line in {R}, m (zero for a target line).
    ``d``: the unit reach direction used, in {R}.
    ``e_perp`` and ``d`` may be read-only arrays shared between steps (a zero error, the engaged line).
    """

    qd_p: np.ndarray
    at_limit: bool
    active: tuple[tuple[str, str], ...]
    v_perp: np.ndarray
    e_perp: np.ndarray
    d: np.ndarray


def velocity_bounds(q_p: np.ndarray, lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray, inv_dt: float,
                    names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(lo, hi, lo_pos, hi_pos)``: the velocity bounds (rad/s) of prosthetic joints ``names`` at
    ``q_p`` (rad) with position limits ``lower``/``upper`` and velocity limits ``vmax``, and the
    position-limit parts alone; ``SynergyInputError`` naming the joint if ``q_p`` is more than
    :data:`LIMIT_TOL` outside its range."""
    out = (q_p < lower - LIMIT_TOL) | (q_p > upper + LIMIT_TOL)
    if np.any(out):
        i = int(np.flatnonzero(out)[0])
        raise SynergyInputError(f"q: prosthetic joint {names[i]!r} at {q_p[i]:.6g} rad is "
                                f"outside its range [{lower[i]:.6g}, {upper[i]:.6g}] rad")
    lo_pos = (lower - q_p) * inv_dt
    hi_pos = (upper - q_p) * inv_dt
    lo = np.maximum(-vmax, lo_pos)
    # hi < lo only for a joint up to LIMIT_TOL beyond its upper limit with v_max dt < LIMIT_TOL:
    # then it returns at the velocity limit.
    hi = np.maximum(np.minimum(vmax, hi_pos), lo)
    return lo, hi, lo_pos, hi_pos


def active_bounds(rows: Iterable[int], lo: np.ndarray, hi: np.ndarray, lo_pos: np.ndarray, hi_pos: np.ndarray,
                  names: Sequence[str]) -> tuple[tuple[str, str], ...]:
    """The bounds ``rows`` (as :func:`~toolkit.synergy.bounded_qp.box_least_squares` numbers them:
    ``i`` upper, ``n + i`` lower) as ``(joint, kind)``: a position limit where it is the tighter."""
    n = len(names)
    out = []
    for r in rows:
        i = r % n
        if r < n:
            kind = "upper" if hi[i] >= hi_pos[i] else "velocity_max"
        else:
            kind = "lower" if lo[i] <= lo_pos[i] else "velocity_min"
        out.append((names[i], kind))
    return tuple(out)

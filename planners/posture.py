"""The final posture the JS and EP users aim for (:func:`final_posture`), by static inverse
kinematics of the hand (:func:`solve_ik`); the elbow stays ``REACH_MARGIN`` inside its limits
(:mod:`planners.users`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from planners.behaviour import ReachPlan
from planners.reach import DT, dls_step, geometry, planned_trunk
from planners.users import REACH_MARGIN, TRUNK_W
from toolkit.arm.model import ArmModel


def solve_ik(
    arm: ArmModel, q0: np.ndarray, target: np.ndarray, weights: Callable[[ArmModel], np.ndarray], iterations: int = 40,
    tol: float = 1e-4, lower: np.ndarray | None = None, upper: np.ndarray | None = None,
) -> np.ndarray:
    """Static inverse kinematics of the hand to ``target`` by damped least-squares iterations from
    ``q0`` (joint limits ``lower``/``upper`` kept, default the model's); ``weights(arm) -> (nq,)``
    evaluated each iteration (after ``arm.update``)."""
    q = q0.copy()
    hand = arm.frame_id("hand")
    tx, ty, tz = np.asarray(target, dtype=float).tolist()
    for _ in range(iterations):
        arm.update(q)
        hx, hy, hz = arm.position(hand).tolist()
        ex, ey, ez = tx - hx, ty - hy, tz - hz
        if math.sqrt(ex * ex + ey * ey + ez * ez) < tol:  # (numpy.linalg.norm's float arithmetic)
            break
        # the error clipped to 5 cm per axis, as a velocity over one step
        v = np.array((min(max(ex, -0.05), 0.05) / DT, min(max(ey, -0.05), 0.05) / DT, min(max(ez, -0.05), 0.05) / DT))
        q = dls_step(arm, q, arm.jacobian(hand)[:3], v, weights(arm), dt=DT, lower=lower, upper=upper, advance=True)
    return q


def _ik_posture(arm: ArmModel, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The final posture from ``q0``: inverse kinematics of the hand to the target with the
    elbow kept ``REACH_MARGIN`` inside its limits; the arm alone first, then, if the target is
    still out of reach, the trunk joins (it covers only what the arm cannot)."""
    g = geometry(arm)
    lo, hi = arm.lower.copy(), arm.upper.copy()
    lo[g.elbow] += REACH_MARGIN
    hi[g.elbow] -= REACH_MARGIN
    w_arm = np.zeros(q0.shape[0])
    w_arm[g.shoulder] = 1.0
    w_arm[g.elbow] = 1.0
    w_all = w_arm.copy()
    w_all[g.trunk] = TRUNK_W
    q = solve_ik(arm, q0, target, lambda _k: w_arm, lower=lo, upper=hi)
    if np.linalg.norm(target - arm.frame_position(q, "hand")) > 1e-3:
        q = solve_ik(arm, q, target, lambda _k: w_all, lower=lo, upper=hi)
    return q


def final_posture(arm: ArmModel, q0: np.ndarray, target: np.ndarray, plan: ReachPlan | None) -> np.ndarray:
    """Final posture the JS/EP users aim for, from the Start posture ``q0``: the hand at ``target``
    with the elbow kept ``REACH_MARGIN`` inside its limits, the arm alone first, then, if the target
    is still out of reach, the trunk joins (it covers only what the arm cannot). A calibrated
    ``plan`` flexes the trunk by its planned C7 displacement first."""
    q = q0
    if plan is not None:
        q = q0.copy()
        q[geometry(arm).trunk[0]] += planned_trunk(arm, q0, plan.trunk_c7)
    return _ik_posture(arm, q, target)


__all__ = ["final_posture", "solve_ik"]

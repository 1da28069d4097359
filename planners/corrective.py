"""The corrective phase that ends every prosthetic user's reach: the interface off, the elbow
fixed, trunk and shoulder bring the hand to the target (the calibrated user within its fitted
terminal scatter, for its fitted duration), then the hand holds (:mod:`planners.users`)."""

from __future__ import annotations

import numpy as np

from planners.behaviour import ReachPlan
from planners.reach import HOLD, geometry, minimum_jerk
from planners.users import CORRECTION_SHOULDER_W, MAX_CORRECTION, TOLERANCE, TRUNK_W, Recorder, Timing, follow_path
from toolkit.arm.model import ArmModel

CALIBRATED_SHOULDER_W = 3.0
"""Shoulder weight relative to the trunk in the calibrated users' correction: their trunk already
made its planned (fitted) motion, and the correction adds to it only what the hand needs (with
the idealised users' weight the correction added 2-4 cm of C7 on Mid)."""


def corrective_phase(arm: ArmModel, rec: Recorder, q: np.ndarray, plan: ReachPlan | None, target: np.ndarray,
                     rng: np.random.Generator | None, timing: Timing, enable: bool, dt: float) -> np.ndarray:
    """The corrective phase from ``q`` (recorded in ``rec``, the interface state ``enable`` on every
    sample) and the final joint positions: to ``target`` (idealised user, ``plan`` None) or to the
    calibrated user's aim point, for its fitted duration."""
    return _correct(arm, rec, q, *_finish(plan, target, rng), timing, enable, dt)


def _finish(plan: ReachPlan | None, target: np.ndarray, rng: np.random.Generator | None
            ) -> tuple[np.ndarray, float | None]:
    """Aim point (3,) m and duration (s; None: idealised) of the corrective phase. Calibrated
    users aim at the target plus normal scatter of ``aim_sd`` per axis (their fitted terminal
    scatter), for the fitted duration; idealised users aim at the target."""
    if plan is None:
        return target, None
    aim = target if rng is None else target + rng.normal(0.0, plan.aim_sd, 3)
    return aim, plan.correction


def _correct(
    arm: ArmModel,
    rec: Recorder,
    q: np.ndarray,
    target: np.ndarray,
    duration: float | None,
    timing: Timing,
    enable: bool,
    dt: float,
) -> np.ndarray:
    """Final correction with the elbow fixed: trunk (weight 1) and shoulder (CORRECTION_SHOULDER_W;
    calibrated users CALIBRATED_SHOULDER_W) move the hand along a minimum-jerk straight line to the
    target, then hold. ``duration`` (s, calibrated users) replaces the idealised
    ``0.35 + 2 * error`` s."""
    g = geometry(arm)
    p0 = arm.frame_position(q, "hand")
    err = float(np.linalg.norm(target - p0))
    w = np.zeros(q.shape[0])
    w[g.trunk] = TRUNK_W
    w[g.shoulder] = CORRECTION_SHOULDER_W if duration is None else CALIBRATED_SHOULDER_W
    if err > TOLERANCE * 0.5:
        n = max(int(round(min((0.35 + 2.0 * err) * timing.factor, MAX_CORRECTION) / dt)), 2)
        if duration is not None:
            n = max(int(round(duration / dt)), 2)
        span = target - p0
        s, ds = minimum_jerk(np.arange(1, n + 1) / n)
        p_path, v_path = p0 + span * s[:, None], span * (ds / (n * dt))[:, None]
        q = follow_path(arm, rec, q, p_path, v_path, w, enable, dt)
    elif duration is not None:  # already there: the calibrated user still takes its time
        rec.hold(q, enable, int(round(duration / dt)))
    rec.hold(q, enable, int(round(HOLD / dt)))
    return q


__all__ = ["corrective_phase"]

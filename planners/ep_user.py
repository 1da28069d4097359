"""The sEMG proportional (EP) user, one of the simulated prosthesis users of :mod:`planners.users`.

The EP user is sequential: shoulder joints to the planned posture with the elbow fixed (the shoulder
girdle following by its coupling, ``ArmModel.couple_girdle``); press the
button; contract the extensor (site B) or flexor (site A) at a random level with noise until
the elbow is within the distance the user expects the filtered command to still carry it,
relax; press the button again; then the trunk (and, less, the shoulder) correct the hand.
sEMG is simulated as the platform's processed signal (0..100): a baseline, the contraction
with a 0.1 s onset, multiplicative and additive noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from planners.corrective import corrective_phase
from planners.interface_driver import InterfaceDriver
from planners.posture import final_posture
from planners.reach import DT, HOLD, Motion, geometry, minimum_jerk
from planners.user_parameters import UserParameters
from planners.users import begin, idle, reaction_samples
from toolkit.arm.model import ArmModel

EMG_BASE = (2.0, 6.0)
EMG_LEVEL = (45.0, 75.0)
"""Ranges (uniform) of the simulated sEMG baseline and contraction level (processed, 0..100)."""


class _Normals:
    """``rng.standard_normal(4)`` call after call, drawn in blocks: the same numbers (a block of
    n normals is the n draws in sequence) and, after :meth:`sync`, the same generator state.
    No other draw from ``rng`` may come between the first :meth:`four` and :meth:`sync`."""

    BLOCK = 512

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._buf: list[float] = []
        self._i = 0
        self._used = 0  # normals handed out since _state
        self._state: Mapping[str, Any] | None = None

    def four(self) -> list[float]:
        if self._state is None:
            self._state = self.rng.bit_generator.state
        i = self._i
        if i + 4 > len(self._buf):
            self._buf, i = self.rng.standard_normal(self.BLOCK).tolist(), 0
        self._i = i + 4
        self._used += 4
        return self._buf[i:i + 4]

    def sync(self) -> None:
        """Leave ``rng`` where the draws handed out so far would have left it."""
        if self._state is not None:
            self.rng.bit_generator.state = self._state
            self.rng.standard_normal(self._used)
        self._buf, self._i, self._used, self._state = [], 0, 0, None


def ep_reach(arm: ArmModel, iface, target, target_name: str = "target", rng: np.random.Generator | None = None,
             dt: float = DT, user: UserParameters | None = None) -> Motion:
    """The EP user's reach (module docstring), ``iface`` an ``EMGProportional`` (its ``gain`` sets
    the calibrated user's expected contraction phase); the simulated sEMG goes into the ``Motion``.
    Arguments: :mod:`planners.users`."""
    target, timing, q0, rec, plan, elbow = begin(arm, iface, target, target_name, rng, user, "EP", dt)
    g = geometry(arm)
    drive = InterfaceDriver(arm, iface)
    always_on = False
    if plan is not None:
        assert user is not None  # (a plan is the calibrated user's)
        # The recorded EP users switched the interface on before the grasp and left it on.
        share = float(user.modalities["EP"].get("starts_on") or 0.0)
        always_on = share >= 0.5 if rng is None else bool(rng.random() < share)
        if always_on:
            iface.reset(q_e0=float(q0[g.elbow]), enabled=True)
            rec.enable[0] = True
    q_f = final_posture(arm, q0, target, plan)
    base = np.array([3.5, 3.5]) if rng is None else rng.uniform(*EMG_BASE, 2)
    level = float(np.mean(EMG_LEVEL)) if rng is None else float(rng.uniform(*EMG_LEVEL))
    lead = 0.17 if rng is None else float(rng.uniform(0.1, 0.25))

    b0, b1 = base.tolist()
    normals = _Normals(rng) if rng is not None else None

    def emg(active: float, site: int) -> tuple[float, float]:
        # base + contraction at ``site``, times (1 + 0.1 N(0, 1)) plus N(0, 2), clipped to 0..100
        x0, x1 = (b0 + active * level, b1) if site == 0 else (b0, b1 + active * level)
        if normals is not None:
            # four standard normals: the same draws as normal(size=2), normal(0, 2, 2)
            z0, z1, z2, z3 = normals.four()
            x0, x1 = x0 * (1.0 + 0.1 * z0) + 2.0 * z2, x1 * (1.0 + 0.1 * z1) + 2.0 * z3
        return min(max(x0, 0.0), 100.0), min(max(x1, 0.0), 100.0)

    # A: shoulder (and the planned trunk) to the planned posture, elbow fixed, interface off.
    sh = g.shoulder if plan is None else np.concatenate([g.trunk, g.shoulder])
    delta = q_f[sh] - q0[sh]
    n_a = max(int(round((0.5 + 0.6 * float(np.abs(delta).sum())) * timing.factor / dt)), 2)
    q = q0.copy()
    if plan is not None:
        idle(drive, rec, q, int(round(plan.reaction / dt)), emg)
        # What the completion-time law leaves after the contraction phase (its expected length at
        # the mean contraction level, plus onset and the filters' settling) and the correction.
        speed = float(getattr(iface, "gain", 0.015)) * max(level - float(base.mean()), 1.0)
        n_b = abs(q_f[g.elbow] - q0[g.elbow]) / speed + 0.3
        n_a = max(int(round((plan.total - plan.reaction - n_b - plan.correction - HOLD) / dt)),
                  int(round(0.3 / dt)))
    # The shoulder path of the whole phase at once.
    q_a = q0[sh] + delta * minimum_jerk(np.arange(1, n_a + 1) / n_a)[0][:, None]
    for k in range(1, n_a + 1):
        q[sh] = q_a[k - 1]
        arm.couple_girdle(q)
        drive.update(q)
        if plan is None:
            drive.step(q, 0.0, emg(0.0, 0))
            rec.add(q, False, emg(0.0, 0))
        else:
            x = emg(0.0, 0)
            q[g.elbow] = elbow.follow(drive.step(q, 0.0, x))
            rec.add(q, drive.enabled, x)
    # B: button, then contract until the elbow is `lead` seconds from the goal, relax, wait, button.
    idle(drive, rec, q, reaction_samples(timing, plan, dt), emg)
    if not always_on:
        drive.press()
    goal = q_f[g.elbow]
    site = 1 if goal < q[g.elbow] else 0  # B extensor extends (q_e decreases)
    onset = int(round(0.1 / dt))
    active, k, still, prev = True, 0, 0, q[g.elbow]
    while k < int(round(4.0 / dt)):
        ramp = min(k / onset, 1.0) if active else 0.0
        x = emg(ramp, site)
        drive.update(q)
        ref = drive.step(q, 0.0, x)
        rate = (ref - prev) / dt
        prev = ref
        q[g.elbow] = elbow.follow(ref)
        rec.add(q, drive.enabled, x)
        k += 1
        if active and abs(goal - ref) <= abs(rate) * lead and k > onset:
            active = False
        if active and k > onset and (goal - ref) * (1 if site == 0 else -1) <= 0:
            active = False
        still = still + 1 if (not active and abs(rate) < 0.05) else 0
        if still >= 5:
            break
    if not always_on:
        drive.press()
    idle(drive, rec, q, 1, emg)
    # C: trunk and shoulder correct, elbow fixed.
    n0 = len(rec.q)
    if normals is not None:
        normals.sync()  # before the next draw of another kind
    corrective_phase(arm, rec, q, plan, target, rng, timing, always_on, dt)
    for j in range(n0, len(rec.q)):
        rec.emg[j] = emg(0.0, 0)
    if normals is not None:
        normals.sync()
    return rec.motion("EP", target_name, target, dt, planned=q_f)


__all__ = ["ep_reach"]

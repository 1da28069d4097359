"""The general (frame-Jacobian) task-space synergy as an online elbow interface: ``synergy online
--interface general``.

:class:`GeneralDrive` steps :class:`~toolkit.synergy.general.GeneralSynergy` as
:mod:`toolkit.recordings.counterfactual` runs its ``general`` synergy offline (open loop, no
damping, the line from the shoulder centre through the hand frozen at switch-on, explicit Euler
at the loop period within the elbow's range), on the subject's model (its ``userInfo.json``, on
the arm of its prosthetic trials, with the VRProEP elbow) or on a URDF's
(:meth:`ArmModel.from_urdf <toolkit.arm.model.ArmModel.from_urdf>`; one prosthetic joint, the
elbow).

Inputs are joint angles on channels labelled with the model's joint names (rad; m for a
prismatic joint): every user joint (the ``trunk`` and ``shoulder`` groups) is needed, the model's
other non-prosthetic joints (the shoulder girdle, ...) are read where a channel carries them and
held at their neutral value otherwise (said once); ``qE`` (the measured elbow, log sign: negative
= flexion) starts the reference at each switch-on, within ``ELBOW_TOLERANCE`` of the range. The
stream carrying the first shoulder joint paces the loop. ``synergy stream --joints`` publishes a
log's joint angles as :mod:`toolkit.recordings.reconstruct` rebuilds them.

Sample ``k``: a press switches on, engaging the synergy at ``q_k`` with the elbow at the measured
one (clamped to the range), where the reference starts; while on, the reference integrates the
synergy's elbow velocity at ``q_{k-1}`` (the elbow at the reference) for the user joints' motion
over the last period, ``(q_k - q_{k-1}) / dt``, clipped to the range. That is the
counterfactual's step, which integrates the motion from one sample to the next; so the online
reference equals the counterfactual's over each enabled stretch, sample for sample. After a
sample the loop held, the next one only takes the posture (no motion is integrated across it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.synergy.general import GeneralSynergy
from toolkit.synergy.interfaces import ELBOW_TOLERANCE

MEASURED_ELBOW = "qE"
_VELOCITY = frozenset({"velocity_min", "velocity_max"})


def subject_model(subject: Subject, modality: str = "TS") -> ArmModel:
    """``subject``'s model with the VRProEP elbow on the arm of its ``modality`` trials."""
    side = subject.trial_side(modality)
    return ArmModel.from_subject(subject if side == subject.side else dataclasses.replace(subject, side=side),
                                 VRPROEP_ELBOW)


def _one_elbow(arm: ArmModel, where: str) -> list[str]:
    prosthetic = arm.groups["prosthesis"]
    if len(prosthetic) != 1:
        raise SynergyInputError(f"{where}: the general interface online commands one prosthetic joint, the elbow; "
                                f"the model has {', '.join(prosthetic)}")
    return prosthetic


def urdf_model(path: str | Path) -> ArmModel:
    """The model of the URDF ``path`` (:meth:`ArmModel.from_urdf`, ``ModelError`` naming the file
    when it does not parse), checked to have one prosthetic joint."""
    arm = ArmModel.from_urdf(path)
    _one_elbow(arm, f"--urdf {path}")
    return arm


class GeneralDrive:
    """The general synergy on ``arm`` at period ``dt`` (module notes)."""

    name = "general"

    def __init__(self, arm: ArmModel, dt: float, say: Callable[[str], None] = print) -> None:
        prosthetic = _one_elbow(arm, f"model {arm.model.name!r}")
        self.arm, self.say = arm, say
        self.syn = GeneralSynergy(arm, dt=dt, damping=0.0)
        self.dt, self._inv_dt = self.syn.dt, 1.0 / self.syn.dt
        self._e = int(arm.idx_q(prosthetic)[0])
        self._u = self.syn.u_idx
        self.lo, self.hi = float(arm.lower[self._e]), float(arm.upper[self._e])
        user = set(self.syn.user_joints)
        self.required: tuple[str, ...] = (*self.syn.user_joints, MEASURED_ELBOW)
        self.optional: tuple[str, ...] = tuple(n for n in arm.joint_names if n not in user and n not in prosthetic)
        self.pacing = arm.groups["shoulder"][0]
        self._neutral = arm.neutral()
        self._read_joints([])
        self._ref = float(min(max(self._neutral[self._e], self.lo), self.hi))
        self._on = self._limited = self._saturated = self._pressed = False
        self._q = self._neutral.copy()
        self._prev: np.ndarray | None = None
        self._q_e = 0.0

    @property
    def reference(self) -> float:
        return self._ref

    @property
    def enabled(self) -> bool:
        return self._on

    @property
    def limited(self) -> bool:
        return self._limited

    @property
    def saturated(self) -> bool:
        return self._saturated

    def bind(self, labels: set[str]) -> None:
        """Read the optional joints that ``labels`` (the channels on the streams) carry; say which are held."""
        held = [n for n in self.optional if n not in labels]
        if held:
            self.say(f"no channel for joint(s) {', '.join(held)}: held at "
                     f"{', '.join(f'{self._neutral[self.arm.joint_names.index(n)]:g}' for n in held)}")
        self._read_joints([n for n in self.optional if n in labels])

    def _read_joints(self, optional: list[str]) -> None:
        self._labels = [n for n in self.required if n != MEASURED_ELBOW] + optional
        order = {n: i for i, n in enumerate(self.arm.joint_names)}
        self._idx = np.array([order[n] for n in self._labels], dtype=int)

    def read(self, value: Callable[[str], float]) -> list[str]:
        values = [value(n) for n in self._labels]
        q_e = value(MEASURED_ELBOW)
        q = self._neutral.copy()
        q[self._idx] = values
        self._q, self._q_e = q, -q_e
        if math.isfinite(sum(values, q_e)):
            return []
        return [n for n, v in zip([*self._labels, MEASURED_ELBOW], [*values, q_e], strict=True) if not math.isfinite(v)]

    def step(self, pressed: bool, first: bool) -> None:
        q, q_e, lo, hi = self._q, self._q_e, self.lo, self.hi
        if not lo - ELBOW_TOLERANCE <= q_e <= hi + ELBOW_TOLERANCE:
            raise SynergyInputError(f"{MEASURED_ELBOW}: the measured elbow {math.degrees(q_e):.1f} deg is outside the "
                                    f"prosthesis range [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg by more "
                                    f"than {ELBOW_TOLERANCE:g} rad")
        start = min(max(q_e, lo), hi)
        ref = start if first else self._ref
        on, limited, saturated = self._on, False, False
        if pressed and not self._pressed:
            if on:
                on = False
            else:
                engaged = q.copy()
                engaged[self._e] = start
                self.syn.engage(engaged)  # a refused engage leaves the previous line in force
                ref, on = start, True
        elif on and self._prev is not None:
            before = self._prev.copy()
            before[self._e] = ref
            u = self._u
            step = self.syn.step(before, (q[u] - self._prev[u]) * self._inv_dt)
            r = ref + step.qd_p.item() * self.dt
            kinds = {kind for _, kind in step.active}
            limited = bool(kinds & _VELOCITY)
            saturated = bool(kinds - _VELOCITY) or not lo <= r <= hi
            ref = min(max(r, lo), hi)
        self._ref, self._on, self._limited, self._saturated = ref, on, limited, saturated
        self._pressed = pressed
        self._prev = q

    def hold(self) -> None:
        self._prev = None

    def posture(self) -> dict[str, float]:
        q = self._q.copy()
        q[self._e] = self._ref
        return dict(zip(self.arm.joint_names, q.tolist(), strict=True))

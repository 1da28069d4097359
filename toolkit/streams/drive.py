"""An elbow interface as the online loop drives it: the channels it reads, one step per pacing
sample, its reference and flags. :class:`PlanarDrive` runs the TS, JS and EP interfaces of
:mod:`toolkit.synergy.interfaces`; :class:`~toolkit.streams.general.GeneralDrive` the general
frame-Jacobian synergy (:func:`make_drive` builds either).

The planar inputs are read as :mod:`toolkit.recordings.replay` reads a log: ``q_s = gUA + pi/2``
(modulo one turn, in [-pi, pi)), ``qd_s = -aDotUA`` (left arm: ``q_s = -(gUA + pi/2)``,
``qd_s = +aDotUA``), ``q_e = -qE``, sEMG ``emgA``/``emgB``. At each switch-on the reference
starts from the measured elbow (clamped to the elbow range), as in the replay, and so does the
held reference at the first sample; EP rounds as the platform did.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.streams import layout
from toolkit.synergy.interfaces import INTERFACES, EMGProportional, Measurement

INTERFACE_NAMES = ("ts", "js", "ep", "general")
MODALITY = {"ts": "TS", "js": "JS", "ep": "EP", "general": "TS"}
"""The log layout each interface's session is written in (the general synergy is a task-space one)."""
HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi


class Drive(Protocol):
    """What the online loop needs of an interface."""

    name: str
    required: tuple[str, ...]
    """Channels it cannot step without."""
    optional: tuple[str, ...]
    """Channels it reads where a stream carries them."""
    pacing: str
    """The channel whose stream paces the loop."""

    @property
    def reference(self) -> float:
        """The elbow reference, rad (toolkit convention: positive = flexion)."""
        ...

    @property
    def enabled(self) -> bool: ...

    @property
    def limited(self) -> bool:
        """A velocity limit bounded the last step."""
        ...

    @property
    def saturated(self) -> bool:
        """The elbow range bounded the last step."""
        ...

    def bind(self, labels: set[str]) -> None:
        """Read the optional channels among ``labels`` (every channel on the input streams)."""
        ...

    def read(self, value: Callable[[str], float]) -> list[str]:
        """Take this sample's inputs (``value(label)``); the names of those not finite."""
        ...

    def step(self, pressed: bool, first: bool) -> None:
        """One step on the inputs read (``first``: the run's first stepped sample); state unchanged
        on ``SynergyInputError``."""
        ...

    def hold(self) -> None:
        """A sample was not stepped (the loop holds the elbow)."""
        ...

    def posture(self) -> dict[str, float]:
        """Joint angles by name for a viewer (rad), the elbow at the reference."""
        ...


class PlanarDrive:
    """TS, JS or EP (module notes) on ``subject`` (``side``: the arm of its trials), period ``dt``."""

    def __init__(self, name: str, subject: Subject, side: str, dt: float) -> None:
        if name == "ep":
            self.iface = EMGProportional(subject, VRPROEP_ELBOW, dt, quantize=True)
        else:
            self.iface = INTERFACES[name](subject, VRPROEP_ELBOW, dt)
        self.name = name
        self.required: tuple[str, ...] = layout.REQUIRED[MODALITY[name]]
        self.optional: tuple[str, ...] = ()
        self.pacing = layout.PACING
        self.sign = -1.0 if side == "left" else 1.0
        self.lo, self.hi = VRPROEP_ELBOW.elbow_min, VRPROEP_ELBOW.elbow_max
        self._ep = name == "ep"
        self._m = Measurement()
        self._pressed = False

    @property
    def reference(self) -> float:
        return self.iface.reference

    @property
    def enabled(self) -> bool:
        return self.iface.enabled

    @property
    def limited(self) -> bool:
        return self.iface.limited

    @property
    def saturated(self) -> bool:
        return self.iface.saturated

    def bind(self, labels: set[str]) -> None:
        pass

    def read(self, value: Callable[[str], float]) -> list[str]:
        g, adot, qe = value("gUA"), value("aDotUA"), value("qE")
        a, b = (value("emgA"), value("emgB")) if self._ep else (0.0, 0.0)
        # A measurement without the constructor's checks (the interface's step checks what it
        # reads), so that a value only EP reads cannot stop TS.
        m, s = self._m, self.sign
        # q_s modulo one turn, as the replay takes it: the same posture whatever turn the
        # tracker's unwrapping started on.
        m.q_s = (s * (g + HALF_PI) + math.pi) % TWO_PI - math.pi
        m.qd_s, m.q_e, m.emg_a, m.emg_b = -s * adot, -qe, a, b
        return [n for n, v in (("gUA", g), ("aDotUA", adot), ("qE", qe), ("emgA", a), ("emgB", b))
                if not math.isfinite(v)]

    def step(self, pressed: bool, first: bool) -> None:
        iface, m = self.iface, self._m
        before = iface.reference
        start = min(max(m.q_e, self.lo), self.hi)
        m.button = pressed
        try:
            if first:
                iface.set_reference(start)  # held where the elbow is
            if pressed and not self._pressed and not iface.enabled:
                iface.set_reference(start)
            iface.step(m)
        except SynergyInputError:
            iface.reference = before
            raise
        self._pressed = pressed

    def hold(self) -> None:
        pass

    def posture(self) -> dict[str, float]:
        return {"shoulder_flexion": self._m.q_s + HALF_PI, "elbow_flexion": self.iface.reference}


def pacing_channel(name: str, arm: ArmModel | None = None) -> str:
    """The channel whose stream paces interface ``name`` (``general``: on model ``arm``)."""
    return arm.groups["shoulder"][0] if name == "general" and arm is not None else layout.PACING


def make_drive(name: str, subject: Subject | None, dt: float, arm: ArmModel | None = None,
               say: Callable[[str], None] = print) -> Drive:
    """The drive of interface ``name`` (:data:`INTERFACE_NAMES`) at period ``dt`` on ``subject``
    (a planar interface needs one) or, for ``general``, on model ``arm`` (default: the subject's,
    :func:`toolkit.streams.general.subject_model`)."""
    if name not in INTERFACE_NAMES:
        raise SynergyInputError(f"--interface: {name!r} is not one of {', '.join(INTERFACE_NAMES)}")
    if name == "general":
        from toolkit.streams.general import GeneralDrive, subject_model

        if arm is None:
            if subject is None:
                raise SynergyInputError("--interface general: needs the subject (--user userInfo.json) or a model "
                                        "(--urdf)")
            arm = subject_model(subject)
        return GeneralDrive(arm, dt, say)
    if arm is not None:
        raise SynergyInputError(f"--urdf: the {name} interface steps the subject's planar model (--user); "
                                "a URDF is read by --interface general only")
    if subject is None:
        raise SynergyInputError(f"--user: the {name} interface needs the subject's userInfo.json")
    return PlanarDrive(name, subject, subject.trial_side(MODALITY[name]), dt)

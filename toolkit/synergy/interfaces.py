"""Online elbow interfaces for a control loop: task-space synergy (TS), joint-space synergy (JS)
and dual-site sEMG proportional control (EP), sharing one protocol, :class:`ElbowInterface`.

Each is built from a ``Subject``, a ``Prosthesis`` and the loop period ``dt`` (s); ``step(m)``
takes one :class:`Measurement` and returns the elbow reference (rad, toolkit convention: 0
straight, positive flexion). Semantics of the original VR platform:

- The button toggles the interface on each press (rising edge); it must be released between
  presses. The step that switches it on also updates the reference; the step that switches it
  off does not. While off, the reference is held.
- The reference is integrated explicitly, ``ref += qd_e * dt``, the velocity limited to
  ``prosthesis.elbow_velocity_limit`` (flag ``limited``) and the position saturated to
  ``[elbow_min, elbow_max]`` (flag ``saturated``). Saturation is the defined behaviour at the
  limits; both flags describe the last step.
- TS is the planar case the platform ran: at switch-on it freezes the offset ``alpha`` of the
  direction-of-motion frame {D}, the angle of the shoulder->hand vector in the sagittal plane
  computed from ``q_s``, ``q_e`` and the lengths, and then applies the closed form of
  :mod:`toolkit.synergy.planar` with ``q_s - alpha``.

Measurements are checked, never clamped: a :class:`Measurement` refuses on construction, and
``step`` refuses on every call (the fields are mutable), a field that is not a real number or a
bool button, a non-finite value, an angle ``q_s``/``q_e`` outside +-2 pi (:data:`toolkit.arm.joints.ANGLE_LIMIT`, the
range every configuration check shares),
sEMG outside the platform's 0..100 scale (:data:`EMG_RANGE`) and, in the interfaces that read
it (TS), a measured elbow more than :data:`ELBOW_TOLERANCE` outside the prosthesis range; each
with a ``SynergyInputError`` naming the field and the value. So no non-finite value ever enters
an interface's state. The velocity ``qd_s`` is only required finite: a fast shoulder is capped
to the prosthesis speed (flag ``limited``), the documented behaviour.

``step`` uses plain floats and ``math`` only (no numpy) so that it stays in a few microseconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from toolkit.arm.joints import ANGLE_LIMIT
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.synergy.planar import elbow_velocity_scalar

_isfinite = math.isfinite
_INF = math.inf

ELBOW_TOLERANCE = 0.05
"""How far (rad, about 2.9 deg) a measured elbow ``q_e`` may lie outside the prosthesis range
``[elbow_min, elbow_max]``: a real hinge overshoots its limits a little (the VRProEP logs by
under 1 deg); further out the measurement is wrong."""
EMG_RANGE = (0.0, 100.0)
"""The platform's processed sEMG scale (``emg_a``, ``emg_b``)."""

_NUMBER_FIELDS = ("q_s", "qd_s", "q_e", "emg_a", "emg_b")


def _bad_value(name: str, value, limits: tuple[float, float] | None = None,
               unit: str = "rad") -> SynergyInputError | None:
    """The error for one measurement field, or None when ``value`` is acceptable."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not _is_real_scalar(value):
        return SynergyInputError(f"Measurement.{name}: expected a real number, got {type(value).__name__} "
                                 f"{value!r}")
    x = float(value)
    if not _isfinite(x):
        return SynergyInputError(f"Measurement.{name}: {value!r} is not finite")
    if limits is not None:
        low, high = limits
        if not low <= x <= high:
            return SynergyInputError(f"Measurement.{name}: {x:g} {unit} is outside the accepted range "
                                     f"[{low:g}, {high:g}] {unit}")
    return None


def _is_real_scalar(value) -> bool:
    """A numpy real scalar or 0-d array (``np.float64``, ``np.array(1.0)``)."""
    return (isinstance(value, (np.integer, np.floating)) or
            (isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"))


def _bad_button(value) -> SynergyInputError | None:
    if value is True or value is False or isinstance(value, np.bool_):
        return None
    return SynergyInputError(f"Measurement.button: expected a bool (held down or not), got "
                             f"{type(value).__name__} {value!r}")


def _measurement_error(m, elbow: tuple[float, float] | None = None,
                       fields=_NUMBER_FIELDS) -> SynergyInputError | None:
    """The first problem of ``m``'s button and ``fields`` (with ``elbow``: the prosthesis range
    of ``q_e``), or None; the slow path, taken only after a fast check failed."""
    err = _bad_button(m.button)
    if err is not None:
        return err
    limits: dict[str, tuple[float, float] | None] = {
        "q_s": (-ANGLE_LIMIT, ANGLE_LIMIT), "q_e": (-ANGLE_LIMIT, ANGLE_LIMIT),
        "qd_s": None, "emg_a": EMG_RANGE, "emg_b": EMG_RANGE}
    for name in fields:
        err = _bad_value(name, getattr(m, name), limits[name], "" if name.startswith("emg") else "rad")
        if err is not None:
            return err
    if elbow is not None and "q_e" in fields:
        lo, hi = elbow
        q_e = float(m.q_e)
        if not lo - ELBOW_TOLERANCE <= q_e <= hi + ELBOW_TOLERANCE:
            return SynergyInputError(
                f"Measurement.q_e: {q_e:g} rad ({math.degrees(q_e):.1f} deg) is outside the prosthesis range "
                f"[{lo:g}, {hi:g}] rad by more than the tolerance {ELBOW_TOLERANCE:g} rad")
    return None


@dataclass(slots=True)
class Measurement:
    """One loop sample of the user's inputs (SI units, radians).

    - ``button``: the controller button is held down (a press toggles the interface).
    - ``q_s``: upper-arm angle in the arm's plane of elbow motion, from the forward horizontal,
      positive upwards about the elbow axis: arm hanging = -pi/2. The VR platform measured it in
      the sagittal (x-y) plane of {R}, which is the same plane only when the arm moves sagittally;
      the planar synergy is exact in the arm's own plane (``planners.ts_user`` feeds that one).
    - ``qd_s``: its rate, rad/s (positive = shoulder flexion, arm moving forward/up).
    - ``q_e``: measured prosthetic elbow angle (0 straight, positive flexion).
    - ``emg_a``, ``emg_b``: processed sEMG (0..100) at the flexor (A) and extensor (B) sites.

    Each interface reads only the fields it needs (TS: q_s, qd_s, q_e; JS: qd_s; EP: emg).
    """

    button: bool = False
    q_s: float = 0.0
    qd_s: float = 0.0
    q_e: float = 0.0
    emg_a: float = 0.0
    emg_b: float = 0.0

    def __post_init__(self) -> None:
        # Fast path: plain floats in range (NaN fails the comparisons); anything else (ints,
        # numpy scalars, or a wrong type) takes the slow path, which names the field.
        b, q_s, qd_s, q_e, emg_a, emg_b = self.button, self.q_s, self.qd_s, self.q_e, self.emg_a, self.emg_b
        if ((b is True or b is False) and type(q_s) is float and type(qd_s) is float and type(q_e) is float
                and type(emg_a) is float and type(emg_b) is float
                and -ANGLE_LIMIT <= q_s <= ANGLE_LIMIT and -ANGLE_LIMIT <= q_e <= ANGLE_LIMIT
                and -_INF < qd_s < _INF and 0.0 <= emg_a <= 100.0 and 0.0 <= emg_b <= 100.0):
            return
        err = _measurement_error(self)
        if err is not None:
            raise err
        self.button = bool(b)  # a numpy bool


@runtime_checkable
class ElbowInterface(Protocol):
    """What every online elbow interface provides (see the module docstring)."""

    dt: float
    reference: float
    enabled: bool
    limited: bool
    saturated: bool

    def step(self, m: Measurement) -> float: ...

    def reset(self, q_e0: float | None = None, enabled: bool = False) -> None: ...

    def set_reference(self, q_e: float) -> None: ...


def _finite(name: str, value) -> float:
    if isinstance(value, (str, bytes, bool)):
        raise SynergyInputError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SynergyInputError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise SynergyInputError(f"{name}: {value!r} is not finite")
    return x


class _Interface:
    """Toggle, explicit integration and saturation shared by the three interfaces."""

    name = ""

    def __init__(self, subject: Subject, prosthesis: Prosthesis, dt: float) -> None:
        if not isinstance(subject, Subject):
            raise SynergyInputError(f"subject: expected a Subject, got {type(subject).__name__}")
        if not isinstance(prosthesis, Prosthesis):
            raise SynergyInputError(f"prosthesis: expected a Prosthesis, got {type(prosthesis).__name__}")
        dt = _finite("dt", dt)
        if not 0.0 < dt <= 1.0:
            raise SynergyInputError(f"dt: {dt!r} s is outside the accepted range (0, 1] s")
        self.subject = subject
        self.prosthesis = prosthesis
        self.dt = dt
        self._lo = prosthesis.elbow_min
        self._hi = prosthesis.elbow_max
        self._vmax = prosthesis.elbow_velocity_limit
        self._qe_lo = self._lo - ELBOW_TOLERANCE
        self._qe_hi = self._hi + ELBOW_TOLERANCE
        self.reset()

    def _check_q_e(self, name: str, q_e) -> float:
        q = _finite(name, q_e)
        if not self._lo <= q <= self._hi:
            raise SynergyInputError(
                f"{name}: {q:g} rad is outside the prosthesis range [{self._lo:g}, {self._hi:g}] rad"
            )
        return q

    def set_reference(self, q_e: float) -> None:
        """Set the held reference (rad), e.g. to the measured elbow before a switch-on; must lie
        within the prosthesis range (``SynergyInputError`` otherwise, never clamped)."""
        self.reference = self._check_q_e("q_e", q_e)

    def reset(self, q_e0: float | None = None, enabled: bool = False) -> None:
        """Forget all state: button released, interface ``enabled`` or off, reference ``q_e0``
        (default 90 deg flexion, the platform's rest, within the range)."""
        if q_e0 is None:
            q_e0 = min(max(0.5 * math.pi, self._lo), self._hi)
        self.reference = self._check_q_e("q_e0", q_e0)
        self.enabled = bool(enabled)
        self.limited = False
        self.saturated = False
        self._held = False

    def _switch_on(self, m: Measurement) -> None:
        """Called on the step that enables the interface, before its first update."""

    def _capped(self, qd_e: float) -> float:
        """``qd_e`` within the prosthesis velocity limit; sets ``self.limited`` when it was not."""
        vmax = self._vmax
        if qd_e > vmax or qd_e < -vmax:
            self.limited = True
            return vmax if qd_e > 0 else -vmax
        return qd_e

    def _velocity(self, m: Measurement) -> float:
        """Elbow velocity command (rad/s), sets ``self.limited``; ``m`` passed ``_check``."""
        raise NotImplementedError

    def _check(self, m: Measurement) -> None:
        """Raise ``SynergyInputError`` naming the field if ``m`` has a value this interface
        reads that it cannot use (module docstring); on the fast path, three type checks and
        comparisons."""
        raise NotImplementedError

    def step(self, m: Measurement) -> float:
        """Advance one period with measurement ``m``; return the elbow reference (rad).
        ``SynergyInputError`` (state unchanged) for a measurement the interface cannot use."""
        if type(m) is not Measurement and not isinstance(m, Measurement):
            raise SynergyInputError(f"step: expected a Measurement, got {type(m).__name__} {m!r}")
        pressed = m.button
        if pressed is not True and pressed is not False:
            err = _bad_button(pressed)
            if err is not None:
                raise err
            pressed = bool(pressed)
        self._check(m)
        if pressed and not self._held:
            if self.enabled:
                self.enabled = False
            else:
                self._switch_on(m)
                self.enabled = True
        self._held = pressed
        self.limited = False
        self.saturated = False
        if self.enabled:
            r = self.reference + self._velocity(m) * self.dt
            if r > self._hi:
                r = self._hi
                self.saturated = True
            elif r < self._lo:
                r = self._lo
                self.saturated = True
            self.reference = r
        return self.reference

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(subject={self.subject.name!r}, prosthesis={self.prosthesis.name!r}, "
                f"dt={self.dt:g}, enabled={self.enabled}, reference={self.reference:.4f})")


class TaskSpaceSynergy(_Interface):
    """The task-space synergy, planar case: keeps the hand on the shoulder->hand line frozen at
    switch-on. ``alpha`` (rad) is that line's angle in the sagittal plane of {R} (negative when
    it points down), ``None`` before the first switch-on. Uses ``subject.l_u`` and ``subject.l_l``.
    """

    name = "ts"

    _FIELDS = ("q_s", "qd_s", "q_e")

    def __init__(self, subject: Subject, prosthesis: Prosthesis, dt: float) -> None:
        super().__init__(subject, prosthesis, dt)
        self._l_u = subject.l_u
        self._l_l = subject.l_l

    def reset(self, q_e0: float | None = None, enabled: bool = False, alpha: float | None = None) -> None:
        """As :meth:`ElbowInterface.reset`; starting ``enabled`` needs the frozen ``alpha``."""
        if enabled and alpha is None:
            raise SynergyInputError("alpha: starting a TaskSpaceSynergy enabled needs the frozen line angle alpha")
        super().reset(q_e0, enabled)
        self.alpha = None if alpha is None else _finite("alpha", alpha)

    def _check(self, m: Measurement) -> None:
        q_s, q_e, qd_s = m.q_s, m.q_e, m.qd_s
        if (type(q_s) is float and type(q_e) is float and type(qd_s) is float
                and -ANGLE_LIMIT <= q_s <= ANGLE_LIMIT and self._qe_lo <= q_e <= self._qe_hi
                and -_INF < qd_s < _INF):
            return
        err = _measurement_error(m, (self._lo, self._hi), self._FIELDS)
        if err is not None:
            raise err

    def _switch_on(self, m: Measurement) -> None:
        q_s, q_e = m.q_s, m.q_e
        l_u, l_l = self._l_u, self._l_l
        x = l_u * math.cos(q_s) + l_l * math.cos(q_s + q_e)
        y = l_u * math.sin(q_s) + l_l * math.sin(q_s + q_e)
        if x * x + y * y < 1e-18:
            raise SynergyInputError("switch-on with the hand at the shoulder: the line direction is undefined")
        self.alpha = math.atan2(y, x)

    def _velocity(self, m: Measurement) -> float:
        q_s, q_e, qd_s = m.q_s, m.q_e, m.qd_s
        assert self.alpha is not None  # enabled: frozen at switch-on or given to reset
        qd_e, self.limited = elbow_velocity_scalar(q_s - self.alpha, q_e, qd_s, self._l_u, self._l_l, self._vmax)
        return qd_e


class JointSpaceSynergy(_Interface):
    """Joint-space synergy ``qd_e = theta * (shoulder extension velocity) = -theta * qd_s`` (the
    paper's theta = 1: the elbow extends as the shoulder flexes)."""

    name = "js"

    def __init__(self, subject: Subject, prosthesis: Prosthesis, dt: float, theta: float = 1.0) -> None:
        self.theta = _finite("theta", theta)
        super().__init__(subject, prosthesis, dt)

    def _check(self, m: Measurement) -> None:
        qd_s = m.qd_s
        if type(qd_s) is float and -_INF < qd_s < _INF:
            return
        err = _measurement_error(m, None, ("qd_s",))
        if err is not None:
            raise err

    def _velocity(self, m: Measurement) -> float:
        return self._capped(-self.theta * m.qd_s)


class EMGProportional(_Interface):
    """Dual-site sEMG proportional velocity control: ``v = emg_b - emg_a`` (extensor minus flexor),
    first-order low-pass (``cutoff`` Hz, backward-Euler ``a = dt / (1/(2 pi fc) + dt)``), moving
    average over ``window`` samples, dead-band ``|v| <= deadband`` gives no motion, else
    ``qd_e = -gain * v`` (rad/s per unit; positive v extends). The filters run only while enabled.
    ``quantize`` reproduces the platform's rounding (low-pass output to 0.01, average to 0.1,
    reference to 0.001 rad)."""

    name = "ep"

    def __init__(self, subject: Subject, prosthesis: Prosthesis, dt: float, gain: float = 0.015,
                 cutoff: float = 3.0, window: int = 15, deadband: float = 20.0, quantize: bool = False) -> None:
        self.gain = _finite("gain", gain)
        cutoff = _finite("cutoff", cutoff)
        if cutoff <= 0:
            raise SynergyInputError(f"cutoff: {cutoff!r} Hz must be positive")
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise SynergyInputError(f"window: expected an integer >= 1, got {window!r}")
        self.deadband = _finite("deadband", deadband)
        self.cutoff = cutoff
        self.window = window
        self.quantize = bool(quantize)
        super().__init__(subject, prosthesis, dt)
        self._a = self.dt / (1.0 / (2.0 * math.pi * cutoff) + self.dt)

    def reset(self, q_e0: float | None = None, enabled: bool = False, v0: float | None = None) -> None:
        """As :meth:`ElbowInterface.reset`; ``v0`` starts the filters in steady state with that
        differential input (``None``: empty filters, as the platform at start-up)."""
        super().reset(q_e0, enabled)
        if v0 is None:
            self._y = 0.0
            self._buf: deque[float] = deque(maxlen=self.window)
        else:
            self._y = _finite("v0", v0)
            self._buf = deque([self._y] * self.window, maxlen=self.window)
        self.activation = 0.0

    def _check(self, m: Measurement) -> None:
        a_, b_ = m.emg_a, m.emg_b
        if type(a_) is float and type(b_) is float and 0.0 <= a_ <= 100.0 and 0.0 <= b_ <= 100.0:
            return
        err = _measurement_error(m, None, ("emg_a", "emg_b"))
        if err is not None:
            raise err

    def _velocity(self, m: Measurement) -> float:
        a_, b_ = m.emg_a, m.emg_b
        a = self._a
        y = a * (b_ - a_) + (1.0 - a) * self._y
        if self.quantize:
            y = round(y, 2)
        self._y = y
        buf = self._buf
        buf.append(y)
        v = sum(buf) / len(buf)
        if self.quantize:
            v = round(v, 1)
        self.activation = v
        if -self.deadband <= v <= self.deadband:
            return 0.0
        return self._capped(-self.gain * v)

    def step(self, m: Measurement) -> float:
        r = _Interface.step(self, m)
        if self.quantize and self.enabled and not self.saturated:
            r = self.reference = min(max(round(r, 3), self._lo), self._hi)
        return r


INTERFACES = {"ts": TaskSpaceSynergy, "js": JointSpaceSynergy, "ep": EMGProportional}
"""Interface class by short name (``--interface`` on the CLI)."""

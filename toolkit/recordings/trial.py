"""One reach, recorded (VRProEP log) or simulated: the structure every later step shares.

Positions are in metres in the *log world frame* of VRProEP, Unity's left-handed world: y up,
the subject faces -x and +z is the subject's right (a right arm's acromion logs at larger z than
C7). Simulated trials are written in the same frame: ``planners.log_frame.to_log`` maps the
toolkit's right-handed standing frame by ``(x, y, z) -> (-x, y, z)``. Angles are radians:
the reader converts the log's degree columns (hand orientation) at the edge. One row per
sample; VRProEP logs every physics step, ``dt = 1/90 s``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit.errors import LogFormatError
from toolkit.protocol import SIDES


@dataclass(frozen=True)
class Tracker:
    """One motion tracker: position (N,3) m, unwrapped angles ``a, b, g`` (N,3) rad as the log
    defines them, and angular velocity in the tracker's own frame (N,3) rad/s."""

    position: np.ndarray
    angles: np.ndarray
    angular_velocity: np.ndarray


@dataclass(frozen=True)
class Trial:
    """One reach.

    ``elbow_angle``/``elbow_velocity`` are the log's ``qE``/``qDotE`` (rad, rad/s; negative =
    flexion, the log's own sign), present for prosthetic modalities. ``emg`` is (N,2), columns
    A (flexor site) and B (extensor site), 0..100, EP only. ``enable`` is the logged interface
    flag (it lags the interface's own state by one sample), prosthetic modalities only.
    ``side`` is the arm the trial used (``"right"``/``"left"``); a left-arm trial's channels are in
    the platform's left-arm convention (:meth:`mirrored`).
    """

    modality: str
    target: str
    t: np.ndarray
    hand: np.ndarray
    hand_orientation: np.ndarray
    trackers: dict[str, Tracker]
    elbow_angle: np.ndarray | None = None
    elbow_velocity: np.ndarray | None = None
    emg: np.ndarray | None = None
    enable: np.ndarray | None = None
    subject: str = ""
    session: int = 0
    iteration: int = 0
    source: Path | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    side: str = "right"

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise LogFormatError(f"trial side: {self.side!r} is not one of {', '.join(SIDES)}")

    def mirrored(self, z0: float | None = None) -> Trial:
        """The same reach done with the other arm, written as the platform logged that arm.

        The body is mirrored through the subject's sagittal plane, the plane ``z = z0`` of the
        log world (m), by default the C7 tracker's first ``z`` (the mid-line at grasp; ``+z`` is
        the subject's right). Channel by channel (``M = diag(1, 1, -1)``):

        - positions (hand, every tracker): ``z -> 2 z0 - z``; ``x``, ``y`` unchanged.
        - tracker angles ``a, b, g`` (rad): ``(a, -b, -g)``. The data README gives the upper arm's
          ``g``: the platform read a left arm's sagittal angle as ``q_s = -(gUA + pi/2)``, which is
          ``gUA -> -gUA`` of the right arm's ``q_s = gUA + pi/2`` up to the half turn ``q_s + pi``
          that the task-space synergy cannot see (its line angle ``alpha`` turns with it); the
          physical angle, hanging = -pi/2, is ``pi/2 - gUA`` on the left. The whole rule is the
          tracker's rotation mirrored, ``M R M``, and turned half a turn about its own y axis
          (the tracker strapped on the other arm): with Unity's Euler angles (``R = Ry Rx Rz``,
          ``a = 270deg - eulerX``, ``b = 90deg - eulerY``, ``g = 180deg - eulerZ``) ``M R M Ry(pi)``
          maps ``(eulerX, eulerY, eulerZ)`` to ``(eulerX, 180deg - eulerY, -eulerZ)``. The first
          samples of the published S16 left-arm logs agree: ``aUA`` and ``aUB`` as on the right
          arms (-1.4 and -1.0 rad), ``bUA`` -2.2 rad against +2.3 (= -4.0 + 2 pi) on the right.
        - tracker angular velocity ``aDot, bDot, gDot`` (rad/s, tracker frame): the channels follow,
          on the S1 logs, mainly the tracker's local ``z, y, x`` rates computed from its Euler angles
          (least-squares fits; clean on the trunk trackers, noisier on the arm); ``M R M Ry(pi)`` turns the
          local rates ``(wx, wy, wz)`` into ``(wx, -wy, -wz)``, hence ``(-aDot, -bDot, gDot)``.
          ``-aDotUA`` is the README's mirrored shoulder velocity input (``aDotUA`` stays about
          ``-d(gUA)/dt`` on both arms).
        - hand orientation (Unity Euler angles, rad here): ``(-x, -y, z + pi)`` wrapped to
          ``[0, 2 pi)``: the mirrored hand ``M R M`` turned half a turn about its own z (S1-S3
          start at about (302, 229, 344) deg, S16 at (60, 130, 185)).
        - ``qE``, ``qDotE``, ``emg``, ``enable``, ``t``, ``loc``: unchanged (README: the elbow
          sign and its limits are as for the right arm). ``extra`` columns are kept as they are.

        Every map is its own inverse: ``trial.mirrored().mirrored()`` equals ``trial`` (hand
        orientation modulo 2 pi).
        """
        if z0 is None:
            z0 = float(self.c7[0, 2]) if "c7" in self.trackers else 0.0

        def position(p: np.ndarray) -> np.ndarray:
            p = np.array(p, dtype=float)
            p[:, 2] = 2.0 * z0 - p[:, 2]
            return p

        trackers = {
            name: Tracker(position=position(tk.position),
                          angles=np.asarray(tk.angles, dtype=float) * (1.0, -1.0, -1.0),
                          angular_velocity=np.asarray(tk.angular_velocity, dtype=float) * (-1.0, -1.0, 1.0))
            for name, tk in self.trackers.items()
        }
        o = np.asarray(self.hand_orientation, dtype=float) * (-1.0, -1.0, 1.0) + (0.0, 0.0, math.pi)
        return dataclasses.replace(self, hand=position(self.hand), hand_orientation=np.mod(o, 2.0 * math.pi),
                                   trackers=trackers, side="left" if self.side == "right" else "right")

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def c7(self) -> np.ndarray:
        """C7 (upper-body) tracker position (N,3), m."""
        return self.trackers["c7"].position

    @property
    def acromion(self) -> np.ndarray:
        """Shoulder (acromion) tracker position (N,3), m."""
        return self.trackers["acromion"].position

    @property
    def upper_arm(self) -> Tracker:
        return self.trackers["upper_arm"]

    @property
    def is_prosthetic(self) -> bool:
        return self.modality != "AB"

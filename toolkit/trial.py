"""One reach, recorded (VRProEP log) or simulated: the structure every later step shares.

Positions are in metres in the *log world frame* of VRProEP, Unity's left-handed world: y up,
the subject faces -x and +z is the subject's right (a right arm's acromion logs at larger z than
C7). Simulated trials are written in the same frame: ``planners.experiment.to_log`` maps the
toolkit's right-handed standing frame by ``(x, y, z) -> (-x, y, z)``. Angles are radians:
the reader converts the log's degree columns (hand orientation) at the edge. One row per
sample; VRProEP logs every physics step, ``dt = 1/90 s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MODALITIES = ("AB", "EP", "TS", "JS")
"""Able-bodied, sEMG proportional, task-space synergy, joint-space synergy."""
MODALITY_FOLDERS = {"AB": "Able", "EP": "EMG", "TS": "Jac", "JS": "Lin"}
"""VRProEP folder name of each modality."""
TARGETS = ("close", "mid", "far", "high")
"""Target names by the log's ``loc`` index (0 Close, 1 Mid, 2 Far, 3 High)."""
TRACKERS = ("upper_arm", "forearm", "acromion", "c7")
"""Tracker names; log suffixes ``UA``, ``E``, ``SH``, ``UB``. ``forearm`` only in AB trials."""
TRACKER_SUFFIX = {"upper_arm": "UA", "forearm": "E", "acromion": "SH", "c7": "UB"}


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

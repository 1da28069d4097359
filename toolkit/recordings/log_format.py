"""The VRProEP trial log format: its columns and their conventions, shared by the reader
(:mod:`~toolkit.recordings.vrproep`) and the writer (:mod:`~toolkit.recordings.log_writer`).

Log conventions (one CSV row per physics step, ``dt = 1/90 s``; columns found by header name):

- ``loc`` target index 0 close, 1 mid, 2 far, 3 high (constant within a trial); ``t`` s since grasp.
- Tracker ``UA`` upper arm, ``SH`` acromion, ``UB`` C7, ``E`` forearm (AB only): 9 channels each,
  ``aDot,bDot,gDot`` angular velocity in the tracker's own frame (rad/s); ``a,b,g`` unwrapped angles
  (rad) ``a = 270deg - eulerX``, ``b = 90deg - eulerY``, ``g = 180deg - eulerZ`` of Unity's Euler
  angles; ``x,y,z`` position (m) in the world frame: y up, the subject faces -x. The platform used
  ``q_s = gUA + pi/2`` (upper arm horizontal = 0) and ``aDotUA`` (about ``-d(gUA)/dt``) as shoulder input.
- ``qE, qDotE`` prosthetic elbow hinge (rad, rad/s), negative = flexion (``q_e = -qE``), rest about
  -90 deg; ``emgA, emgB`` sEMG 0..100 (EP only, A flexor, B extensor site).
- ``xHand..zHand`` hand position (m); ``aHand..gHand`` hand orientation in **degrees** (0..360):
  converted to radians in ``Trial.hand_orientation`` and back to degrees on writing.
- ``enable`` ``True``/``False``: interface enabled; it lags the interface's own state by one step.
"""

from __future__ import annotations

from toolkit.protocol import MODALITIES

PLATFORM_DT = 1.0 / 90.0
"""The platform's physics step, s: one log row each."""
DT_TOLERANCE = 4.0
"""A log's median time step must lie within this factor of ``PLATFORM_DT``."""

TRACKER_CHANNELS = ("aDot", "bDot", "gDot", "a", "b", "g", "x", "y", "z")
"""Per-tracker channels, in log order; the column name is channel + tracker suffix."""


def tracker_columns(suffix: str) -> tuple[str, ...]:
    """The log columns of the tracker with column suffix ``suffix`` (``TRACKER_SUFFIX``), in log order."""
    return tuple(channel + suffix for channel in TRACKER_CHANNELS)


HAND_COLUMNS = ("xHand", "yHand", "zHand", "aHand", "bHand", "gHand")
_UA, _E, _SH, _UB = (tracker_columns(s) for s in ("UA", "E", "SH", "UB"))
_JOINT = ("loc", "t", *_UA, "qE", "qDotE", *_SH, *_UB, *HAND_COLUMNS, "enable")
COLUMNS: dict[str, tuple[str, ...]] = {
    "AB": ("loc", "t", *_UA, *_E, *_SH, *_UB, *HAND_COLUMNS),
    "EP": ("loc", "t", *_UA, "qE", "qDotE", "emgA", "emgB", *_SH, *_UB, *HAND_COLUMNS, "enable"),
    "TS": _JOINT,
    "JS": _JOINT,
}
"""Column order of each modality's log, as in the recorded files (S1 headers)."""

TRACKERS_OF: dict[str, tuple[str, ...]] = {m: ("upper_arm", "acromion", "c7") for m in MODALITIES}
TRACKERS_OF["AB"] = ("upper_arm", "forearm", "acromion", "c7")
"""The trackers each modality's log carries."""

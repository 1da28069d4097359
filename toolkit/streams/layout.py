"""Which channels go on which LSL stream, named as the VRProEP log columns, and the enable
button that a log's ``enable`` column implies.

``synergy stream LOG --name N`` publishes, all at the log's 90 Hz and in ``double64``:

- ``N-motion`` (type ``Mocap``): ``loc``, ``t`` and the trackers' and hand's columns (upper arm
  ``UA``, acromion ``SH``, C7 ``UB``, hand), in the log's order and units (hand orientation in
  degrees). It paces ``synergy online``: one interface step per sample.
- ``N-elbow`` (type ``Elbow``): ``qE``, ``qDotE``, the measured prosthetic elbow.
- ``N-emg`` (type ``EMG``, EP logs only): ``emgA``, ``emgB``.
- ``N-button`` (type ``Button``): ``button``, 1 while the enable button is held down.
- ``N-markers`` (type ``Markers``, strings, irregular): ``trial_start <target>`` at each trial's
  first sample, ``trial_end`` at its last (:mod:`toolkit.streams.markers`).

With ``--joints`` the motion stream also carries the joint angles of the log as
:mod:`toolkit.recordings.reconstruct` rebuilds them (:func:`joint_columns`), labelled with the
model's joint names: the general interface's inputs.

A lab's own streams need only carry the channels ``synergy online`` reads, labelled with these
names (:data:`REQUIRED`); the streams may be split or merged any way.

The button: the interface toggles on a press and the logged ``enable`` lags the interface's own
state by one sample (as :mod:`toolkit.recordings.replay` reads it), so the button is held down
for one sample at each change of ``enable[k + 1]``; a log that starts enabled gets a press on its
first sample (the platform's interface was on before the log began).
"""

from __future__ import annotations

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.protocol import TARGETS, TRACKER_SUFFIX
from toolkit.recordings.log_format import COLUMNS, PLATFORM_DT, TRACKER_CHANNELS
from toolkit.recordings.reconstruction_model import PELVIS_JOINTS
from toolkit.recordings.trial import Trial

PACING = "aDotUA"
"""The channel whose stream paces the online loop (the upper-arm tracker's)."""
BUTTON = "button"
REQUIRED = {"TS": ("gUA", "aDotUA", "qE"), "JS": ("gUA", "aDotUA", "qE"), "EP": ("gUA", "aDotUA", "qE", "emgA", "emgB")}
"""Channels ``synergy online`` needs to step each modality's interface (``qE`` starts the
reference at each switch-on); the button is asked for separately."""
RATE = 1.0 / PLATFORM_DT
"""The logs' sample rate, Hz."""

MARKERS = "markers"
"""The suffix of the marker stream ``synergy stream`` publishes."""

_OWN_STREAM = {"qE": "elbow", "qDotE": "elbow", "emgA": "emg", "emgB": "emg"}
_TYPES = {"motion": "Mocap", "elbow": "Elbow", "emg": "EMG", "button": "Button"}


def unit(column: str) -> str:
    """The unit of a log column (or the button, or a joint of :func:`joint_columns`)."""
    if column in PELVIS_JOINTS:
        return "m"
    if column in ("loc", "button", "emgA", "emgB"):
        return ""
    if column == "t":
        return "s"
    if column in ("aHand", "bHand", "gHand"):
        return "deg"
    if column.startswith(("x", "y", "z")):
        return "m"
    return "rad/s" if "Dot" in column else "rad"


def streams(modality: str, joints: tuple[str, ...] = ()) -> list[tuple[str, str, tuple[str, ...]]]:
    """``(suffix, type, channels)`` of each stream for a log of ``modality`` (and the ``joints``
    on the motion stream), the pacing stream last (created last, so that a consumer that sees it
    sees the others)."""
    groups: dict[str, list[str]] = {"elbow": [], "emg": [], "button": [BUTTON], "motion": []}
    for column in COLUMNS[modality]:
        if column != "enable":
            groups[_OWN_STREAM.get(column, "motion")].append(column)
    groups["motion"] += joints
    return [(suffix, _TYPES[suffix], tuple(cols)) for suffix, cols in groups.items() if cols]


def joint_columns(trial: Trial, subject: Subject) -> dict[str, np.ndarray]:
    """The joint angles of a prosthetic trial by joint name (rad; the pelvis translations in m),
    reconstructed on ``subject``'s model (:func:`toolkit.recordings.reconstruct.reconstruct`);
    the prosthetic elbow is the log's ``qE``, not among them."""
    from toolkit.recordings.reconstruct import reconstruct

    rec = reconstruct(trial, subject)
    elbow = set(rec.model.groups["prosthesis"])
    return {name: rec.q[:, k].copy() for k, name in enumerate(rec.model.joint_names) if name not in elbow}


def button(enable: np.ndarray) -> np.ndarray:
    """The button (1 held down, 0 released) per sample that toggles the interface as the logged
    ``enable`` shows (module notes)."""
    en = np.asarray(enable, dtype=bool)
    state = np.append(en[1:], en[-1:])  # the interface's own state: enable advanced by one
    press = np.zeros(en.shape[0])
    press[0] = state[0]
    press[1:] = state[1:] != state[:-1]
    return press


def columns(trial: Trial) -> dict[str, np.ndarray]:
    """A prosthetic trial's log columns by name (log units), and its button."""
    assert trial.elbow_angle is not None and trial.enable is not None, "a prosthetic trial"
    out: dict[str, np.ndarray] = {"loc": np.full(trial.n, float(TARGETS.index(trial.target))), "t": trial.t}
    for name, tracker in trial.trackers.items():
        block = np.column_stack([tracker.angular_velocity, tracker.angles, tracker.position])
        for k, channel in enumerate(TRACKER_CHANNELS):
            out[channel + TRACKER_SUFFIX[name]] = block[:, k]
    for k, name in enumerate(("xHand", "yHand", "zHand")):
        out[name] = trial.hand[:, k]
    for k, name in enumerate(("aHand", "bHand", "gHand")):
        out[name] = np.rad2deg(trial.hand_orientation[:, k])
    out["qE"] = trial.elbow_angle
    out["qDotE"] = np.asarray(trial.elbow_velocity, dtype=float)
    if trial.emg is not None:
        out["emgA"], out["emgB"] = trial.emg[:, 0], trial.emg[:, 1]
    out[BUTTON] = button(trial.enable)
    return out

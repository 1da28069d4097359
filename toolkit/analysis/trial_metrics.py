"""One trial's motion-quality numbers and paths (:func:`trial_metrics`), the per-trial part of the
paper's analysis (method.md section 6), as applied to logs in which targets are not recorded:

- ``completion_time_s``: last log time minus the first (the log starts at grasp), what the
  original analysis used. It includes the ~0.3 s the platform logged after the release.
- ``release_time_s``: time of the release detected from the hand stopping near its final
  position (``metrics.release_index``); empty when no stop is found (``release_detected``).
  On S1 a release is found in 150 of 160 logs; the log then runs on for a median 0.32 s
  (quartiles 0.30-0.36 s, matching the platform's ~0.3 s), but 10 % are found > 0.65 s early,
  where the hand paused near the end before a final correction.
- ``hand_sparc``: SPARC of the hand speed over the whole log (fs from the log's time step).
- ``c7_displacement_m``, ``acromion_displacement_m``: distance between the first and last logged
  positions of the C7 and acromion trackers.
- Joint path: ``q_s = gUA + pi/2`` (upper arm horizontal = 0, the platform's own input) and the
  elbow flexion ``q_e`` (0 straight, + flexion): ``-qE`` for prosthetic trials; for AB trials
  ``q_e = gE - gUA - pi``, the sagittal angle of the forearm tracker relative to the upper-arm
  tracker (the same ``g`` channel the platform used for ``q_s``; the offset makes the S1 start
  posture, elbow at 90 deg by protocol, read 74-88 deg, and the far-target end 18-30 deg, within
  the prosthetic trials' 0.5-61 deg). Angles are wrapped to [-pi, pi) then unwrapped in time:
  the log's "unwrapped" ``g`` channels jump by 2 pi on some trials. Left-arm trials (``Trial.side``)
  log ``g`` mirrored: ``q_s = pi/2 - gUA`` and ``q_e = gUA - gE - pi`` there (``joint_angles``).
- Hand paths are normalised (``metrics.normalise_path``, start -> final logged hand position) and
  resampled to 200 samples; joint paths (rad) are resampled only. Every subject's hand paths are
  in one right-arm convention: the normalised path of a left-arm trial (``Trial.side``) is mirrored,
  its lateral component (the third, ``e3`` of ``metrics.reach_frame``) negated, which is the
  normalised path of the same reach done with the right arm (``Trial.mirrored``: the world is
  mirrored, ``e1``, ``e2`` follow and ``e3 = e1 x e2`` turns). So a case study's left-arm
  prosthetic paths are compared with, and averaged like, right-arm AB paths.

- The authors' scripts' forms (``toolkit.analysis.definitions``), on the raw samples:
  ``hand_sparc_scripts``, SPARC of the speed of the scripts' planar hand path (``scripts_hand_path``),
  forward differences over the log's time step; ``joint_sparc_scripts``, SPARC of ``|(aDotUA, qDotE)|``, the
  logged shoulder and elbow rates (AB: ``qDotE = gDotE - gDotUA``, as ``LoadSubjectData.m``); and
  the raw-length paths ``TrialPaths.raw`` for their path variability and difference: the planar
  hand path and the scripts' joint angles ``gS``, ``qE`` (``scripts_joint_angles``).

Tracker dropouts, absurd coordinates and jumps faster than an arm moves are excluded and bridged
first (:func:`toolkit.recordings.tracker_quality.bridged`); ``quality_bits`` (its
:attr:`~toolkit.recordings.tracker_quality.Quality.bits`, 0: clean), ``quality_excluded_samples``
and the first and last excluded sample say so (the trials table's ``quality_flag``).

The numbers that need other trials (terminal errors, path variability and difference) are
computed over a data set's tables (:mod:`toolkit.analysis.tables`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.analysis import metrics
from toolkit.errors import LogFormatError, SynergyError
from toolkit.protocol import TARGETS
from toolkit.recordings.subject_files import subject_in
from toolkit.recordings.tracker_quality import bridged
from toolkit.recordings.trial import Trial

ANALYSIS_VERSION = "5"  # 2: left-arm joint angles, per-trial arm from userInfo.json; 3: left hand paths mirrored;
# 4: tracker dropouts and jumps bridged, the scripts' smoothness and raw-length paths; 5: the scripts' hand path
# towards the protocol's target
"""Bumped whenever a per-trial definition changes: invalidates caches."""

TRIAL_SCALARS = (
    "completion_time_s", "release_time_s", "hand_sparc", "c7_displacement_m", "acromion_displacement_m",
    "joint_sparc", "hand_path_length_m", "reach_length_m", "peak_hand_speed_m_s", "n_samples",
    "target_index", "hand_start_x", "hand_start_y", "hand_start_z", "hand_sparc_scripts", "joint_sparc_scripts",
    "quality_bits", "quality_excluded_samples", "quality_first_sample", "quality_last_sample",
)
"""Per-trial numbers that need no other trial (cached); terminal error needs the AB trials."""


@dataclass
class TrialPaths:
    """Normalised hand path (n, 3), joint path (n, 2) rad [q_s, q_e], final and release hand
    positions (3,) m in the log world frame, of one trial; ``raw`` (N, 4), one row per logged
    sample, the authors' scripts' paths: planar hand path (``scripts_hand_path``) and
    ``gS``, ``qE`` rad (``scripts_joint_angles``)."""

    hand: np.ndarray
    joint: np.ndarray
    end: np.ndarray
    release: np.ndarray
    raw: np.ndarray


def joint_angles(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder ``q_s`` and elbow ``q_e`` (rad) of a trial, see the module notes.

    The same physical angles on either arm: ``q_s`` is the upper arm's sagittal angle (hanging =
    -pi/2, positive forwards/up), ``q_e`` the elbow flexion. A left-arm trial (``trial.side``) logs
    the tracker ``g`` channels mirrored, ``g -> -g`` (``Trial.mirrored``; the platform's
    ``q_s = -(gUA + pi/2)``, which is this ``q_s`` less half a turn), so they are turned back
    before the right-arm formulas.
    """
    g_sign = -1.0 if trial.side == "left" else 1.0
    g_ua = g_sign * trial.upper_arm.angles[:, 2]
    q_s = _continuous(g_ua + np.pi / 2)
    if trial.is_prosthetic:
        if trial.elbow_angle is None:
            raise LogFormatError(f"{trial.source}: prosthetic trial without qE")
        q_e = -np.asarray(trial.elbow_angle, dtype=np.float64)
    else:
        forearm = trial.trackers.get("forearm")
        if forearm is None:
            raise LogFormatError(f"{trial.source}: AB trial without the forearm (E) tracker")
        q_e = _continuous(g_sign * forearm.angles[:, 2] - g_ua - np.pi)
    return q_s, q_e


def scripts_joint_angles(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """The joint angles of the authors' scripts (``Scripts/Process/LoadSubjectData.m``), as logged
    (no mirroring of left-arm trials): ``gS = gUA + pi/2`` after taking ``2 pi`` off every
    positive ``gUA``; ``qE`` the logged hinge angle, or for AB ``-gE + gS + pi/2`` (rad)."""
    g_ua = np.array(trial.upper_arm.angles[:, 2], dtype=np.float64)
    g_ua[g_ua > 0] -= 2 * np.pi
    g_s = g_ua + np.pi / 2
    if trial.is_prosthetic:
        if trial.elbow_angle is None:
            raise LogFormatError(f"{trial.source}: prosthetic trial without qE")
        return g_s, np.asarray(trial.elbow_angle, dtype=np.float64)
    return g_s, -trial.trackers["forearm"].angles[:, 2] + g_s + np.pi / 2


def scripts_hand_path(trial: Trial) -> np.ndarray:
    """The scripts' planar hand path (N, 2) of a trial (``metrics.target_frame_path``), as logged (no
    mirroring of left-arm trials): towards its target of ``metrics.SCRIPTS_TARGETS``, placed by the
    arm length (``l_u + l_l``) and height of the subject's ``userInfo.json`` (the layout's
    ``Raw/<S>``); for a log outside the layout or without that file, towards the reach's own end."""
    source = Path(trial.source) if trial.source is not None else None
    in_layout = bool(trial.subject) and source is not None and len(source.parents) > 4
    subject = subject_in(source.parents[4]) if in_layout and source is not None else None
    if subject is None:
        return metrics.target_frame_path(trial.hand)
    return metrics.target_frame_path(trial.hand, *metrics.scripts_target(trial.target, subject.l_u + subject.l_l,
                                                                         subject.height))


def _scripts_joint_rates(trial: Trial) -> np.ndarray:
    """``|(aDotUA, qDotE)|`` (rad/s) per sample: the logged shoulder rate the platform used and the
    logged elbow rate (AB: ``gDotE - gDotUA``, ``LoadSubjectData.m``)."""
    w_ua = trial.upper_arm.angular_velocity
    if trial.is_prosthetic:
        if trial.elbow_velocity is None:
            raise LogFormatError(f"{trial.source}: prosthetic trial without qDotE")
        q_dot = np.asarray(trial.elbow_velocity, dtype=np.float64)
    else:
        q_dot = trial.trackers["forearm"].angular_velocity[:, 2] - w_ua[:, 2]
    return np.hypot(w_ua[:, 0], q_dot)


def _continuous(angle: np.ndarray) -> np.ndarray:
    """Wrapped to [-pi, pi) at the first sample, continuous afterwards."""
    return np.unwrap(metrics.wrap_angle(angle))


def trial_metrics(trial: Trial, n: int = metrics.N_SAMPLES) -> tuple[dict[str, float], TrialPaths]:
    """The per-trial numbers of ``TRIAL_SCALARS`` and the paths of one trial (see the module notes)."""
    t = trial.t
    if trial.n < 3:
        raise LogFormatError(f"{trial.source}: the log is too short: {trial.n} sample(s); a reach needs at least 3")
    trial, quality = bridged(trial)
    excluded = quality.excluded
    fs = 1.0 / float(np.median(np.diff(t)))
    hand = trial.hand
    joint = np.column_stack(joint_angles(trial))
    try:
        k = metrics.release_index(hand, t)
        # Hand and joint paths resampled together: the same filter and instants, one call.
        hand_norm = metrics.normalise_path(hand)
        if trial.side == "left":  # into the right-arm convention (module notes)
            hand_norm[:, 2] = -hand_norm[:, 2]
        both = metrics.resample(np.column_stack([hand_norm, joint]), n, t=t)
        hand_path, joint_path = both[:, :3], both[:, 3:]
        plane = scripts_hand_path(trial)
        # The velocities of the hand and the joints in one call (column by column, the same numbers),
        # and three smoothness spectra in one FFT call; the scripts' hand input is the forward
        # differences of the planar path, one sample shorter.
        velocity = metrics.velocity(np.column_stack([hand, joint]), t)
        hand_speed = metrics.row_norms(velocity[:, :3])
        speeds = {"hand_sparc": hand_speed, "joint_sparc": metrics.row_norms(velocity[:, 3:5]),
                  "joint_sparc_scripts": _scripts_joint_rates(trial)}
        # A still joint signal's smoothness is 0 (the hand moves: normalise_path refused a still one).
        moving = [name for name, s in speeds.items() if name.startswith("hand") or s.max() > 0]
        arcs = metrics.sparcs(np.stack([speeds[name] for name in moving]), fs)
        smoothness = dict.fromkeys(speeds, 0.0) | dict(zip(moving, arcs, strict=True))
        smoothness["hand_sparc_scripts"] = metrics.sparc(metrics.row_norms(plane[1:] - plane[:-1]) * fs, fs)
        values = {
            "completion_time_s": metrics.completion_time(t),
            "release_time_s": float(t[k] - t[0]) if k is not None else math.nan,
            "c7_displacement_m": metrics.displacement(trial.c7),
            "acromion_displacement_m": metrics.displacement(trial.acromion),
            "hand_path_length_m": float(metrics.row_norms(hand[1:] - hand[:-1]).sum()),
            "reach_length_m": float(np.linalg.norm(hand[-1] - hand[0])),
            "peak_hand_speed_m_s": float(hand_speed.max()),
            "n_samples": float(trial.n),
            "target_index": float(TARGETS.index(trial.target)),
            "hand_start_x": float(hand[0, 0]), "hand_start_y": float(hand[0, 1]),
            "hand_start_z": float(hand[0, 2]),
            **smoothness,
            "quality_bits": float(quality.bits), "quality_excluded_samples": float(excluded.size),
            "quality_first_sample": float(excluded[0]) if excluded.size else math.nan,
            "quality_last_sample": float(excluded[-1]) if excluded.size else math.nan,
        }
        paths = TrialPaths(np.ascontiguousarray(hand_path), np.ascontiguousarray(joint_path), hand[-1].copy(),
                           hand[k if k is not None else -1].copy(),
                           np.column_stack([plane, *scripts_joint_angles(trial)]))
    except SynergyError as exc:
        raise LogFormatError(f"{trial.source}: {exc}") from None
    return values, paths


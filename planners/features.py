"""Per-trial features of a recorded reach that the calibration fits laws to: reaction, speed profile,
sub-movements, curvature, switch-on delay, tail, corrections (:mod:`planners.calibrate`).
"""

from __future__ import annotations

import math

import numpy as np

from toolkit.errors import LogFormatError
from toolkit.recordings.trial import Trial

ONSET_SHARE = 0.1
"""Share of the peak hand speed that marks the movement onset (reaction time)."""
PEAK_PROMINENCE = 0.15
"""Prominence (share of the peak speed) of a hand-speed peak counted as a sub-movement."""
GRASP_WINDOW = 0.5
"""Window (s) after the grasp searched for the hand's rest before the movement."""
CORRECTION_RADIUS = 0.03
"""Distance (m) from the final hand position that starts the corrective phase."""

# --- per-trial features ---------------------------------------------------------------------


def _smoothed_speed(hand: np.ndarray, t: np.ndarray) -> np.ndarray:
    k = np.ones(5) / 5.0
    if hand.shape[0] > 5:
        pad = np.pad(hand, ((2, 2), (0, 0)), mode="edge")
        hand = np.stack([np.convolve(pad[:, i], k, mode="valid") for i in range(3)], axis=1)
    v = np.gradient(hand, t, axis=0)
    return np.linalg.norm(v, axis=1)


def _interface_state(trial: Trial) -> np.ndarray:
    en = np.asarray(trial.enable, dtype=bool)
    return np.concatenate([en[1:], en[-1:]])


def trial_features(trial: Trial) -> dict[str, float]:
    """Per-trial figures of the module docstring (NaN where one does not apply)."""
    from scipy.signal import find_peaks

    t = np.asarray(trial.t, dtype=float)
    hand = np.asarray(trial.hand, dtype=float)
    if trial.n < 10:
        raise LogFormatError(f"{trial.source}: {trial.n} samples; calibration needs at least 10")
    speed = _smoothed_speed(hand, t)
    # The logged hand jumps in the first samples after the grasp (the object snaps to the hand):
    # speed figures start at the slowest sample of the first GRASP_WINDOW s.
    k0 = int(np.argmin(speed[: max(int(GRASP_WINDOW / max(t[1] - t[0], 1e-9)), 1)]))
    speed = speed.copy()
    speed[:k0] = speed[k0]
    peak = float(speed.max())
    t_f = float(t[-1] - t[0])
    chord = hand[-1] - hand[0]
    length = float(np.linalg.norm(chord))
    path_len = float(np.linalg.norm(np.diff(hand, axis=0), axis=1).sum())
    out = {
        "t_f": t_f,
        "c7": float(np.linalg.norm(trial.c7[-1] - trial.c7[0])),
        "reaction": float(t[k0 + int(np.argmax(speed[k0:] > ONSET_SHARE * peak))] - t[0]) if peak > 0 else math.nan,
        "submovements": float(len(find_peaks(speed, prominence=PEAK_PROMINENCE * peak)[0])) if peak > 0 else 0.0,
        "peak_ratio": peak * t_f / path_len if path_len > 0 else math.nan,
        "t_on": math.nan,
        "elbow_speed": (float(np.max(np.abs(trial.elbow_velocity))) if trial.elbow_velocity is not None
                        and trial.n else math.nan),
        "tail": math.nan,
        "stretches": math.nan,
        "starts_on": math.nan,
    }
    if length > 1e-3:
        u = chord / length
        rel = hand - hand[0]
        perp = rel - np.outer(rel @ u, u)
        out["curvature"] = float(np.linalg.norm(perp, axis=1).max() / length)
    else:
        out["curvature"] = math.nan
    near = np.linalg.norm(hand - hand[-1], axis=1) < CORRECTION_RADIUS
    out["correction"] = float(t[-1] - t[int(np.argmax(near))])
    if trial.enable is not None:
        state = _interface_state(trial)
        rises = np.flatnonzero(state[1:] & ~state[:-1]) + 1
        falls = np.flatnonzero(~state[1:] & state[:-1]) + 1
        out["stretches"] = float(rises.size + (1 if state[0] else 0))
        out["starts_on"] = float(state[0])
        if not state[0] and rises.size:
            out["t_on"] = float(t[rises[0]] - t[0])
        if falls.size and not state[-1]:
            out["tail"] = float(t[-1] - t[falls[-1]])
        elif not state.any():
            out["tail"] = math.nan
        else:
            out["tail"] = 0.0 if state[-1] else math.nan
    return out

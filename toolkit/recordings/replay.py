"""Replay a recorded VRProEP trial through the toolkit's online interfaces, and measure how well
the replayed elbow reference agrees with the logged elbow.

Inputs are rebuilt as the platform fed its interfaces (data README, checked on the S1 logs):
``q_s = gUA + pi/2``, ``qd_s = -aDotUA`` (the platform's shoulder input ``aDotUA`` is about
``-d(gUA)/dt``), measured elbow ``q_e = -qE``, sEMG ``emgA``/``emgB``, ``l_l = forearm + hand/2``,
``dt = 1/90 s``. The logged ``enable`` lags the interface by one step, so the interface is on at
sample ``k`` when ``enable[k + 1]`` is (the last sample keeps the last flag). The platform's
reference carries over between trials and is not logged: at each switch-on the replay starts it
from the logged ``qE`` (clamped to the elbow range, which the hinge overshoots by < 0.2 deg).
A trial that starts enabled: TS cannot replay that first stretch (its line was frozen before the
log; NaN there); JS and EP start from ``qE[0]``, EP with its filters in steady state on the first
sEMG sample. EP reproduces the platform's rounding (``EMGProportional(quantize=True)``).

Left arm (a ``lefty`` subject's prosthetic trials; data README): the platform mirrored the
shoulder inputs, ``q_s = -(gUA + pi/2)`` and shoulder velocity input ``-aDotUA`` in place of
``aDotUA``, so here ``qd_s = +aDotUA``; the elbow (``qE``) and its limits are as for the right arm.
The arm is :meth:`Subject.trial_side` of the trial's modality.

The logged ``qE`` is a simulated hinge that follows the reference about 7 samples (75-80 ms)
later; :func:`agreement` therefore reports both the sample-aligned error and the error at the
best lag ``L`` in ``0..max_lag`` (replayed ``ref[k]`` against ``qE[k + L]``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.arm.prosthesis import VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import DataQualityWarning, LogFormatError, SynergyInputError
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.trial import Trial
from toolkit.recordings.vrproep import read_trial
from toolkit.synergy.interfaces import (
    EMG_RANGE,
    INTERFACES,
    EMGProportional,
    JointSpaceSynergy,
    Measurement,
    TaskSpaceSynergy,
)

DT = 1.0 / 90.0
"""The platform's physics step, s."""
HALF_PI = 0.5 * math.pi
MIN_LAG_FRACTION = 0.5
"""A lag of :func:`agreement` is fitted only where it compares at least this fraction of the
sample-aligned enabled samples (a lag near the log's length compares a few samples at its end)."""


def _samples(idx: np.ndarray) -> str:
    head = ", ".join(map(str, idx[:5].tolist()))
    return f"sample{'s' if idx.size > 1 else ''} {head}{f' (and {idx.size - 5} more)' if idx.size > 5 else ''}"


def _wrap(q: np.ndarray) -> np.ndarray:
    """Angles (rad) taken modulo 2 pi into [-pi, pi): the same posture, whatever turn the tracker's
    unwrapping started on (the planar synergy reads ``q_s`` through sines and cosines only)."""
    return (q + math.pi) % (2.0 * math.pi) - math.pi


def _emg_in_scale(emg: np.ndarray, where: str) -> np.ndarray:
    """sEMG clipped to the platform's 0..100 scale, with a ``DataQualityWarning`` naming the samples
    outside it: one sample out of scale is a sensor glitch, not a reason to drop the trial."""
    lo, hi = EMG_RANGE
    out = (emg < lo) | (emg > hi)
    if not np.any(out):
        return emg
    idx = np.flatnonzero(np.any(out, axis=1))
    warnings.warn(f"{where}: sEMG outside the {lo:g}..{hi:g} scale at {_samples(idx)} "
                  f"(e.g. {emg[idx[0]].tolist()}); clipped to the scale", DataQualityWarning, stacklevel=3)
    return np.clip(emg, lo, hi)


def _make_interface(interface, subject: Subject, prosthesis: Prosthesis):
    if isinstance(interface, str):
        if interface not in INTERFACES:
            raise SynergyInputError(f"interface: {interface!r} is not one of {', '.join(INTERFACES)}")
        if interface == "ep":
            return EMGProportional(subject, prosthesis, DT, quantize=True)
        return INTERFACES[interface](subject, prosthesis, DT)
    if isinstance(interface, (TaskSpaceSynergy, JointSpaceSynergy, EMGProportional)):
        return interface
    raise SynergyInputError(f"interface: expected one of {', '.join(INTERFACES)} or an interface object, "
                            f"got {interface!r}")


def _interface_state(trial: Trial) -> np.ndarray:
    """The interface's own on/off state per sample: ``enable`` advanced by one step."""
    en = np.asarray(trial.enable, dtype=bool)
    state = np.empty_like(en)
    state[:-1] = en[1:]
    state[-1] = en[-1]
    return state


def replay(trial: Trial | str | Path, subject: Subject | str | Path, interface="ts",
           prosthesis: Prosthesis = VRPROEP_ELBOW) -> np.ndarray:
    """Elbow reference per sample (rad, the log's convention: same sign as ``qE``, negative =
    flexion) that ``interface`` (``"ts"``, ``"js"``, ``"ep"`` or an interface object) produces
    from the trial's logged inputs; NaN where the interface was off or cannot be replayed.

    ``trial`` may be a path (read with ``read_trial`` as a log of ``subject``, ``LogFormatError``
    on a malformed log) and ``subject`` a ``userInfo.json`` path. Needs a prosthetic trial (``qE`` and ``enable``; EP
    needs ``emgA``/``emgB``), else ``LogFormatError`` naming the file. An interface object is
    ``reset`` at the start of the trial; its own prosthesis limits apply. The shoulder inputs
    are mirrored for a left-arm trial (module notes): the arm is ``subject.trial_side`` of the
    trial's modality, and a trial that says another arm (``trial.side``, from its own
    ``userInfo.json``) is refused (``LogFormatError``): the subject is not the trial's.
    """
    if subject is None:
        raise SynergyInputError("subject: expected a Subject or a userInfo.json path, got None")
    if not isinstance(subject, Subject):
        subject = read_subject(subject)
    if not isinstance(trial, Trial):
        trial = read_trial(trial, subject=subject)
    where = str(trial.source) if trial.source is not None else f"trial {trial.modality}/{trial.target}"
    side = subject.trial_side(trial.modality)
    if trial.side != side:
        raise LogFormatError(f"{where}: the trial is a {trial.side}-arm log, but subject {subject.name!r} did "
                             f"{trial.modality} trials with the {side} arm (lefty, type in userInfo.json)")
    iface = _make_interface(interface, subject, prosthesis)
    if trial.elbow_angle is None or trial.enable is None:
        raise LogFormatError(f"{where}: modality {trial.modality} has no qE/enable columns; replay needs a "
                             "prosthetic trial (EP, TS or JS)")
    is_ep = isinstance(iface, EMGProportional)
    emg = trial.emg if is_ep else None
    if is_ep and emg is None:
        raise LogFormatError(f"{where}: no emgA/emgB columns; the EP interface needs an EMG trial")
    n = trial.n
    if n == 0:
        raise LogFormatError(f"{where}: no samples")
    if "upper_arm" not in trial.trackers:
        raise LogFormatError(f"{where}: no upper-arm tracker (UA columns); the interfaces need the shoulder input")
    qE = np.asarray(trial.elbow_angle, dtype=float)
    ua = trial.upper_arm
    inputs: tuple[np.ndarray, ...] = (qE, ua.angles[:, 2], ua.angular_velocity[:, 0])
    if emg is not None:
        inputs += (emg[:, 0], emg[:, 1])
    for name, arr in zip(("qE", "gUA", "aDotUA", "emgA", "emgB"), inputs, strict=False):
        if arr.shape != (n,):
            raise LogFormatError(f"{where}: replay inputs (qE, gUA, aDotUA, emg) must be finite, one per sample")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise LogFormatError(f"{where}: {name} is not finite at {_samples(bad)}; replay inputs (qE, gUA, "
                                 "aDotUA, emg) must be finite, one per sample")
    if emg is not None:
        emg = _emg_in_scale(np.asarray(emg, dtype=float), where)

    state = _interface_state(trial)
    desired = state.copy()
    is_ts = isinstance(iface, TaskSpaceSynergy)
    if state[0] and is_ts:
        off = np.flatnonzero(~state)
        desired[: off[0] if off.size else n] = False  # first stretch: line frozen before the log
    press = np.empty(n, dtype=bool)
    press[0] = False
    press[1:] = desired[1:] != desired[:-1]
    if np.any(press[1:] & press[:-1]):
        k = int(np.flatnonzero(press[1:] & press[:-1])[0]) + 1
        raise LogFormatError(f"{where}: the interface toggles on two consecutive samples ({k - 1}, {k}); "
                             "a button cannot do that")

    lo, hi = iface.prosthesis.elbow_min, iface.prosthesis.elbow_max
    q_e = (-qE).tolist()
    start = [min(max(v, lo), hi) for v in q_e]
    if side == "left":
        q_s = _wrap(-(ua.angles[:, 2] + HALF_PI)).tolist()
        qd_s = ua.angular_velocity[:, 0].tolist()
    else:
        q_s = _wrap(ua.angles[:, 2] + HALF_PI).tolist()
        qd_s = (-ua.angular_velocity[:, 0]).tolist()
    if emg is not None:
        emg_a, emg_b = emg[:, 0].tolist(), emg[:, 1].tolist()
        iface.reset(start[0], enabled=bool(desired[0]), v0=emg_b[0] - emg_a[0] if desired[0] else None)
    else:
        emg_a = emg_b = [0.0] * n
        iface.reset(start[0], enabled=bool(desired[0]))

    out = np.full(n, np.nan)
    m = Measurement()
    press_l, desired_l = press.tolist(), desired.tolist()
    step = iface.step
    for k in range(n):
        on = desired_l[k]
        if press_l[k] and on:
            iface.set_reference(start[k])
        m.button = press_l[k]
        m.q_s = q_s[k]
        m.qd_s = qd_s[k]
        m.q_e = q_e[k]
        m.emg_a = emg_a[k]
        m.emg_b = emg_b[k]
        try:
            r = step(m)
        except SynergyInputError as exc:
            raise LogFormatError(f"{where}: sample {k}: {exc}") from None
        if on:
            out[k] = -r
    return out


@dataclass(frozen=True)
class Agreement:
    """Replayed reference vs logged ``qE`` over enabled (replayed) samples, degrees.

    ``rms_deg``/``max_deg`` sample-aligned over ``n`` samples; ``rms_lag_deg``/``max_lag_deg`` at
    the best ``lag`` (samples, ``ref[k]`` against ``qE[k + lag]``) over ``n_lag`` samples.
    """

    n: int
    rms_deg: float
    max_deg: float
    lag: int
    n_lag: int
    rms_lag_deg: float
    max_lag_deg: float

    def __str__(self) -> str:
        return (f"aligned: RMS {self.rms_deg:.3f} deg, max {self.max_deg:.3f} deg (n={self.n}); "
                f"best lag {self.lag} samples ({self.lag * DT * 1000:.0f} ms): RMS {self.rms_lag_deg:.3f} deg, "
                f"max {self.max_lag_deg:.3f} deg (n={self.n_lag})")


def _errors_at(replayed: np.ndarray, qE: np.ndarray, lag: int) -> np.ndarray:
    n = replayed.shape[0]
    a = replayed[: n - lag]
    b = qE[lag:]
    ok = np.isfinite(a)
    return a[ok] - b[ok]


def _pooled(caller: str, replayed, trial) -> tuple[Sequence | np.ndarray, Sequence[Trial]]:
    """``(arrays, trials)`` of one trial or a pool of them, checked alike for :func:`agreement`
    and :func:`hinge_rms_deg`."""
    trials: Sequence[Trial]
    arrays: Sequence | np.ndarray
    if isinstance(trial, Trial):
        trials, arrays = [trial], [replayed]
    else:
        trials, arrays = trial, replayed
    if not all(isinstance(t, Trial) for t in trials):
        raise SynergyInputError(f"{caller}: trial must be a Trial or a sequence of Trials")
    if len(trials) != len(arrays) or not trials:
        raise SynergyInputError(f"{caller}: {len(arrays)} replayed arrays for {len(trials)} trials")
    return arrays, trials


def agreement(replayed: np.ndarray | Sequence[np.ndarray], trial: Trial | Sequence[Trial],
              max_lag: int = 15) -> Agreement:
    """Agreement (:class:`Agreement`) of replayed references with the logged ``qE``; pass lists
    to pool several trials (one common lag for the pool)."""
    arrays, trials = _pooled("agreement", replayed, trial)
    if isinstance(max_lag, bool) or not isinstance(max_lag, (int, np.integer)) or max_lag < 0:
        raise SynergyInputError(f"max_lag: expected an integer >= 0, got {max_lag!r}")
    shortest = min(t.n for t in trials)
    if max_lag >= shortest:
        raise SynergyInputError(f"max_lag: {max_lag} samples is not shorter than the trial ({shortest} samples); "
                                f"accepted: 0..{shortest - 1}")
    pairs = []
    for r, t in zip(arrays, trials, strict=True):
        r = np.asarray(r, dtype=float)
        if t.elbow_angle is None or r.shape != (t.n,):
            raise SynergyInputError(f"agreement: replayed shape {r.shape} does not match trial with "
                                    f"{t.n} samples and qE {'absent' if t.elbow_angle is None else 'present'}")
        pairs.append((r, np.asarray(t.elbow_angle, dtype=float)))
    stats = []
    for lag in range(int(max_lag) + 1):
        e = np.concatenate([_errors_at(r, q, lag) for r, q in pairs])
        if e.size == 0:
            stats.append((math.inf, math.nan, 0))
            continue
        stats.append((math.degrees(math.sqrt(float(np.mean(e * e)))), math.degrees(float(np.max(np.abs(e)))),
                      int(e.size)))
    if stats[0][2] == 0:
        raise SynergyInputError("agreement: no enabled (replayed) samples to compare")
    need = math.ceil(MIN_LAG_FRACTION * stats[0][2])
    short = [lag for lag, st in enumerate(stats) if st[2] < need]
    if short:
        raise SynergyInputError(
            f"max_lag: {max_lag} samples; at lag {short[0]} only {stats[short[0]][2]} of the {stats[0][2]} enabled "
            f"samples are compared, and a lag is fitted on at least {MIN_LAG_FRACTION:.0%} of them ({need}); "
            f"accepted: 0..{short[0] - 1}")
    best = min(range(len(stats)), key=lambda k: stats[k][0])
    return Agreement(n=stats[0][2], rms_deg=stats[0][0], max_deg=stats[0][1], lag=best, n_lag=stats[best][2],
                     rms_lag_deg=stats[best][0], max_lag_deg=stats[best][1])


HINGE_DELAY = 0.075
"""The platform's hinge as a first-order lag, s: ``planners.calibrate`` fits the logged ``qE`` as a
second-order follower of the replayed reference and finds it strongly overdamped, a lag of
``2 zeta / wn`` = 75 ms (+/- 1 ms on the S1-S3 logs)."""


def hinge_response(replayed: np.ndarray, trial: Trial, delay: float = HINGE_DELAY) -> np.ndarray:
    """The logged hinge predicted from a replayed reference: a first-order lag of ``delay`` s
    (exact discretisation at the platform's step), restarted from the logged ``qE`` at each
    switch-on; NaN where ``replayed`` is. A pure delay (:func:`agreement`'s best lag) misreports a
    fast reach, where a lag rounds the reference's turns: on S5's fastest TS reaches the best lag
    leaves 3.5-3.9 deg RMS that the lag explains to 0.7 deg."""
    r = np.asarray(replayed, dtype=float)
    if trial.elbow_angle is None or r.shape != (trial.n,):
        raise SynergyInputError(f"hinge_response: replayed shape {r.shape} does not match the trial's {trial.n} "
                                f"samples with qE {'absent' if trial.elbow_angle is None else 'present'}")
    if not (isinstance(delay, (int, float)) and math.isfinite(delay) and delay > 0):
        raise SynergyInputError(f"delay: expected a finite time > 0 s, got {delay!r}")
    a = math.exp(-DT / delay)
    qE = np.asarray(trial.elbow_angle, dtype=float).tolist()
    out = np.full(trial.n, np.nan)
    x = math.nan
    for k, ref in enumerate(r.tolist()):
        if not math.isfinite(ref):
            x = math.nan
            continue
        if not math.isfinite(x):
            x = qE[k]
        out[k] = x
        x = a * x + (1.0 - a) * ref
    return out


def hinge_rms_deg(replayed: np.ndarray | Sequence[np.ndarray], trial: Trial | Sequence[Trial],
                  delay: float = HINGE_DELAY) -> float:
    """RMS (deg) of the logged ``qE`` against :func:`hinge_response` over the replayed samples,
    pooled over the trials when lists are given."""
    arrays, trials = _pooled("hinge_rms_deg", replayed, trial)
    errors = []
    for r, t in zip(arrays, trials, strict=True):
        y = hinge_response(r, t, delay)
        ok = np.isfinite(y)
        errors.append(y[ok] - np.asarray(t.elbow_angle, dtype=float)[ok])
    e = np.concatenate(errors) if errors else np.empty(0)
    if e.size == 0:
        raise SynergyInputError("hinge_rms_deg: no enabled (replayed) samples to compare")
    return math.degrees(math.sqrt(float(np.mean(e * e))))

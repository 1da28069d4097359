"""Tracker dropouts and impossible motion in a trial's positions, found per sample and bridged.

A tracked position (the hand or any tracker) is excluded at a sample when it is

- ``dropout``: exactly at the world origin (0, 0, 0), what a tracker that lost sight reports;
- ``absurd``: non-finite or farther than :data:`MAX_COORDINATE_M` from the origin on an axis;
- ``jump``: reached from the last good sample faster than :data:`MAX_SPEED_M_S` (scanning out from
  the sample nearest the channel's median position).

:func:`bridged` replaces the excluded samples of each channel (position, angles and angular
velocity of a tracker; the hand position) by linear interpolation in time between the good
samples around them (held at the ends), so that no metric sees them, and says what it did
(:class:`Quality`). Analysis and counterfactual use it before any metric; the flag and the
samples go into their tables and a ``DataQualityWarning``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from toolkit.errors import DataQualityWarning, LogFormatError
from toolkit.recordings.trial import Tracker, Trial

MAX_SPEED_M_S = 10.0
"""Fastest credible speed of a tracked point on the arm or trunk, m/s. Peak hand speeds in
reaching are about 1-3 m/s (point-to-point reaches: Flash & Hogan, J. Neurosci. 5:1688, 1985;
fast aimed reaches reach about 3 m/s); 10 m/s is a generous bound that no reach of this task
approaches, while a dropout to the origin implies tens of m/s."""
MAX_COORDINATE_M = 10.0
"""Largest credible coordinate, m: a SteamVR (HTC Vive) tracking space is at most 10 m x 10 m
(Base Station 2.0), and the world origin lies inside it."""
KINDS = ("dropout", "absurd", "jump")
"""Kinds of excluded sample, in the bit order of :attr:`Quality.bits`."""


@dataclass(frozen=True)
class Quality:
    """What :func:`bridged` excluded: ``samples[channel]`` (sorted sample indices) and
    ``kinds[channel]`` (the kinds found there, :data:`KINDS` order)."""

    samples: dict[str, np.ndarray]
    kinds: dict[str, tuple[str, ...]]

    @property
    def bits(self) -> int:
        """The kinds found in any channel as bits (1 dropout, 2 absurd, 4 jump); 0: a clean trial."""
        found = {k for ks in self.kinds.values() for k in ks}
        return sum(1 << i for i, k in enumerate(KINDS) if k in found)

    @property
    def excluded(self) -> np.ndarray:
        """Every excluded sample, any channel."""
        if not self.samples:
            return np.empty(0, dtype=int)
        return np.unique(np.concatenate(list(self.samples.values())))

    def describe(self) -> str:
        """``"hand: dropout at samples 10-19; c7: jump at sample 40"``; empty for a clean trial."""
        return "; ".join(f"{ch}: {', '.join(self.kinds[ch])} at {sample_list(idx)}" for ch, idx in self.samples.items())


def flag_names(bits: int) -> str:
    """The kinds of :attr:`Quality.bits` as ``"dropout;jump"`` (empty for 0)."""
    return ";".join(k for i, k in enumerate(KINDS) if int(bits) & (1 << i))


def sample_list(idx: np.ndarray) -> str:
    """``"samples 3, 10-19"``: sample indices as ranges."""
    idx = np.asarray(idx, dtype=int)
    if idx.size == 0:
        return "no sample"
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]])
    parts = [str(a) if a == b else f"{a}-{b}" for a, b in zip(starts.tolist(), stops.tolist(), strict=True)]
    shown = ", ".join(parts[:6]) + (f" (and {len(parts) - 6} more ranges)" if len(parts) > 6 else "")
    return f"sample{'s' if idx.size > 1 else ''} {shown}"


def _time_step(t: np.ndarray) -> float:
    """The log's median time step, s (1/90 s when it is not positive), the shortest time a jump check
    allows between two samples."""
    step = np.diff(t)
    dt = float(np.median(step)) if step.size else 0.0
    return dt if dt > 0 else 1.0 / 90.0


def _clean(positions: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per channel of ``positions`` (channels, n, 3), whether :func:`excluded_samples` finds nothing
    there, for all channels at once: every coordinate finite and within :data:`MAX_COORDINATE_M`, no
    sample at the origin, and no step between consecutive samples faster than :data:`MAX_SPEED_M_S`
    over ``max(|dt|, median step)``, the test ``excluded_samples`` makes when every sample is good
    (within ``|dt|`` alone, the common case, the median is not needed)."""
    with np.errstate(invalid="ignore", over="ignore"):  # a channel with inf or NaN is not clean
        credible = (np.abs(positions) <= MAX_COORDINATE_M).all(axis=(1, 2))  # NaN compares False
        origin = (positions == 0.0).all(axis=2).any(axis=1)
        d = positions[:, 1:] - positions[:, :-1]
        steps = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])  # norm(d, axis=2)
        gaps = np.abs(t[1:] - t[:-1])
        slow = steps <= MAX_SPEED_M_S * gaps
        if not slow.all():
            slow = steps <= MAX_SPEED_M_S * np.maximum(gaps, _time_step(t))
        return credible & ~origin & slow.all(axis=1)


def excluded_samples(p: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """Samples of the positions ``p`` (n, 3), m, at times ``t`` (n,), s, to exclude, and their kinds."""
    p = np.asarray(p, dtype=float)
    n = p.shape[0]
    with np.errstate(invalid="ignore"):
        absurd = ~np.all(np.isfinite(p), axis=1) | np.any(np.abs(p) > MAX_COORDINATE_M, axis=1)
    dropout = ~absurd & np.all(p == 0.0, axis=1)
    bad = absurd | dropout
    jump = np.zeros(n, dtype=bool)
    good = np.flatnonzero(~bad)
    smooth = True
    if good.size:
        dt = _time_step(t)
        # While no sample is a jump, the walk below steps from each good sample to the next: when no
        # such step is too fast (a clean log, nearly always) none is a jump, checked here at once.
        steps = np.linalg.norm(np.diff(p[good], axis=0), axis=1)
        gaps = np.maximum(np.abs(np.diff(t[good])), dt * np.diff(good))
        smooth = bool(np.all(steps <= MAX_SPEED_M_S * gaps))
    if not smooth:
        # From the sample nearest the channel's median position, forwards and backwards: a sample is a
        # jump when reached from the last accepted one faster than the bound (so a bad first sample
        # does not turn the rest of the log into jumps).
        centre = int(good[np.argmin(np.linalg.norm(p[good] - np.median(p[good], axis=0), axis=1))])
        for run in (good[good > centre], good[good < centre][::-1]):
            last = centre
            for k in run.tolist():
                gap = max(abs(float(t[k] - t[last])), dt * abs(k - last))
                if float(np.linalg.norm(p[k] - p[last])) > MAX_SPEED_M_S * gap:
                    jump[k] = True
                else:
                    last = k
    kinds = tuple(name for name, m in zip(KINDS, (dropout, absurd, jump), strict=True) if np.any(m))
    return np.flatnonzero(bad | jump), kinds


def _bridge(x: np.ndarray, bad: np.ndarray, t: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=float)
    ok = np.ones(x.shape[0], dtype=bool)
    ok[bad] = False
    for j in range(x.shape[1]):
        x[bad, j] = np.interp(t[bad], t[ok], x[ok, j])
    return x


def bridged(trial: Trial) -> tuple[Trial, Quality]:
    """``trial`` with the excluded samples of each tracked channel bridged (module notes), and what
    was excluded. ``LogFormatError`` naming the file when a channel has fewer than two good samples."""
    t = np.asarray(trial.t, dtype=float)
    channels = {"hand": trial.hand, **{name: tk.position for name, tk in trial.trackers.items()}}
    samples: dict[str, np.ndarray] = {}
    kinds: dict[str, tuple[str, ...]] = {}
    # The channels found clean together (nearly always all of them) need no sample-by-sample look.
    positions = [np.asarray(p, dtype=float) for p in channels.values()]
    together = all(p.shape == (t.shape[0], 3) for p in positions)
    clean = _clean(np.stack(positions), t) if together else np.zeros(len(positions), dtype=bool)
    for (name, p), ok in zip(channels.items(), clean.tolist(), strict=True):
        if ok:
            continue
        idx, found = excluded_samples(p, t)
        if idx.size == 0:
            continue
        if trial.n - idx.size < 2:
            raise LogFormatError(f"{trial.source}: {name}: {', '.join(found)} at {sample_list(idx)}; fewer than "
                                 "two good samples are left, nothing to bridge from")
        samples[name], kinds[name] = idx, found
    if not samples:
        return trial, Quality({}, {})
    trackers = dict(trial.trackers)
    for name, idx in samples.items():
        if name != "hand":
            tk = trackers[name]
            trackers[name] = Tracker(_bridge(tk.position, idx, t), _bridge(tk.angles, idx, t),
                                     _bridge(tk.angular_velocity, idx, t))
    hand = _bridge(trial.hand, samples["hand"], t) if "hand" in samples else trial.hand
    return dataclasses.replace(trial, hand=hand, trackers=trackers), Quality(samples, kinds)


def warn(trial: Trial, quality: Quality, stacklevel: int = 2) -> None:
    """A ``DataQualityWarning`` naming the file and the excluded samples (nothing for a clean trial)."""
    if quality.samples:
        warnings.warn(f"{trial.source}: {quality.describe()}; excluded and bridged (thresholds: "
                      f"{MAX_SPEED_M_S:g} m/s, {MAX_COORDINATE_M:g} m)", DataQualityWarning, stacklevel=stacklevel + 1)

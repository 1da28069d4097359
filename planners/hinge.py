"""The platform's elbow hinge as a second-order follower of the interface's reference: its exact
discretisation and its fit to logged ``qE`` (:mod:`planners.calibrate`'s docstring says how).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.population import DT, CalibrationError
from toolkit.errors import SynergyError
from toolkit.recordings.trial import Trial

# --- hinge ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HingeFit:
    """Second-order follower of the elbow reference fitted to the logged hinge."""

    wn: float
    zeta: float
    rms_deg: float
    n: int

    @property
    def delay(self) -> float:
        return 2.0 * self.zeta / self.wn


@functools.lru_cache(maxsize=256)
def follower_matrices(wn: float, zeta: float, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``x+ = A x + B ref`` of the follower, state (angle,
    rate): ``x'' = wn^2 (ref - x) - 2 zeta wn x'``."""
    from scipy.linalg import expm

    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 0] = -wn * wn
    m[1, 1] = -2.0 * zeta * wn
    m[1, 2] = wn * wn
    e = expm(m * dt)
    a, b = e[:2, :2].copy(), e[:2, 2].copy()
    a.flags.writeable = b.flags.writeable = False  # cached: shared by every caller
    return a, b


def _hinge_segments(trials: Sequence[Trial], subject) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """(reference held while off, logged qE, qE0, qDotE0) from each trial's first replayed
    switch-on to its end; log sign (negative = flexion), rad."""
    from toolkit.recordings.replay import replay

    iface = {"TS": "ts", "JS": "js"}
    out = []
    for tr in trials:
        if tr.modality not in iface or tr.elbow_angle is None:
            continue
        try:
            ref = replay(tr, subject, iface[tr.modality])
        except SynergyError:
            continue
        ok = np.isfinite(ref)
        if ok.sum() < 10:
            continue
        k0 = int(np.argmax(ok))
        ref = ref[k0:].copy()
        for k in range(1, ref.shape[0]):  # the reference holds while the interface is off
            if not np.isfinite(ref[k]):
                ref[k] = ref[k - 1]
        qe = np.asarray(tr.elbow_angle, dtype=float)[k0:]
        qd = np.asarray(tr.elbow_velocity, dtype=float)[k0:] if tr.elbow_velocity is not None else None
        out.append((ref, qe, float(qe[0]), float(qd[0]) if qd is not None else 0.0))
    return out


def _follow(segments, wn: float, zeta: float) -> np.ndarray:
    """Residuals (rad) of the follower against the logged qE, all segments at once."""
    a, b = follower_matrices(wn, zeta)
    n = max(s[0].shape[0] for s in segments)
    ref = np.zeros((len(segments), n))
    log = np.full((len(segments), n), np.nan)
    for i, (r, q, _, _) in enumerate(segments):
        ref[i, : r.shape[0]] = r
        ref[i, r.shape[0]:] = r[-1]
        log[i, : q.shape[0]] = q
    x = np.array([[s[2] for s in segments], [s[3] for s in segments]])
    pred = np.empty_like(ref)
    for k in range(n):
        pred[:, k] = x[0]
        x = a @ x + np.outer(b, ref[:, k])
    e = (pred - log)[:, 1:]
    return e[np.isfinite(e)]


def fit_hinge(trials: Sequence[Trial], subject) -> HingeFit:
    """Least-squares hinge follower (module docstring) over the TS and JS ``trials`` of one
    ``subject`` (EP is left out: its replayed reference itself differs from the platform's by
    about 2 deg RMS, more than the hinge's dynamics explain); ``CalibrationError`` when none can
    be replayed."""

    segments = _hinge_segments(trials, subject)
    if not segments:
        raise CalibrationError("hinge: no TS or JS trial with a replayable enabled stretch")
    return fit_follower(segments)


def fit_follower(segments) -> HingeFit:
    """Least-squares ``(wn, zeta)`` of the follower for ``segments`` of ``(reference (n,),
    logged angle (n,), initial angle, initial rate)`` (rad, rad/s), all sampled at ``DT``; the
    residual is taken from the second sample on."""
    from scipy.optimize import least_squares

    res = least_squares(
        lambda p: _follow(segments, math.exp(p[0]), math.exp(p[1])),
        x0=[math.log(25.0), 0.0],
        bounds=([math.log(1.0), math.log(0.05)], [math.log(5000.0), math.log(100.0)]),
        x_scale=[0.3, 0.3],
    )
    wn, zeta = math.exp(res.x[0]), math.exp(res.x[1])
    e = _follow(segments, wn, zeta)
    return HingeFit(wn, zeta, math.degrees(math.sqrt(float(np.mean(e * e)))), int(e.size))

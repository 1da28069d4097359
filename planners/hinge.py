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
    rate): ``x'' = wn^2 (ref - x) - 2 zeta wn x'``. ``A = exp(M dt)`` for the 2x2 ``M`` of the
    follower in closed form (``c0 I + c1 M`` by the eigenvalues of ``M``: real for ``zeta > 1``,
    the slow one as ``wn^2`` over the fast one, which the fits' ``zeta`` of 100 and ``wn`` of
    thousands of rad/s need; complex below; a series near ``zeta = 1``), and ``B = (I - A) e_1``
    (the state settles at ``(ref, 0)``)."""
    w2, s = wn * wn, -zeta * wn  # det M and half its trace
    q2 = w2 * (zeta * zeta - 1.0)  # (half the eigenvalues' difference)^2
    if q2 * dt * dt > 1e-4:  # two real eigenvalues
        fast = s - math.sqrt(q2)
        slow = w2 / fast
        e_s, e_f = math.exp(slow * dt), math.exp(fast * dt)
        gap = slow - fast
        a00, a01 = (slow * e_f - fast * e_s) / gap, (e_s - e_f) / gap
        a11 = (slow * e_s - fast * e_f) / gap
    else:  # complex, or nearly equal: exp(s t) (cosh(x) I + t sinh(x) / x (M - s I)), x^2 = q2 t^2
        x2, es = q2 * dt * dt, math.exp(s * dt)
        if x2 < -1e-4:
            x = math.sqrt(-x2)
            ch, shc = math.cos(x), math.sin(x) / x
        else:
            ch, shc = 1.0 + x2 / 2.0 + x2 * x2 / 24.0, 1.0 + x2 / 6.0 + x2 * x2 / 120.0
        a01 = es * dt * shc
        a00 = es * ch - s * a01
        a11 = a00 + 2.0 * s * a01
    a = np.array([[a00, a01], [-w2 * a01, a11]])
    b = np.array([1.0 - a00, w2 * a01])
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
    """Residuals (rad) of the follower against the logged qE, all segments at once: the angle
    ``y`` of ``x+ = A x + B ref`` obeys ``y_k - tr(A) y_(k-1) + det(A) y_(k-2) = b1 ref_(k-1) +
    b2 ref_(k-2)`` (Cayley-Hamilton), filtered from the first two samples on by ``lfilter``."""
    from scipy.signal import lfilter

    a, b = follower_matrices(wn, zeta)
    n = max(s[0].shape[0] for s in segments)
    ref = np.zeros((len(segments), n))
    log = np.full((len(segments), n), np.nan)
    for i, (r, q, _, _) in enumerate(segments):
        ref[i, : r.shape[0]] = r
        ref[i, r.shape[0]:] = r[-1]
        log[i, : q.shape[0]] = q
    y0 = np.array([s[2] for s in segments])
    y1 = a[0, 0] * y0 + a[0, 1] * np.array([s[3] for s in segments]) + b[0] * ref[:, 0]
    tr, det = a[0, 0] + a[1, 1], a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    b1, b2 = b[0], a[0, 0] * b[0] + a[0, 1] * b[1] - tr * b[0]
    zi = np.column_stack([b2 * ref[:, 0] + tr * y1 - det * y0, -det * y1])
    pred = np.empty_like(ref)
    pred[:, 0], pred[:, 1] = y0, y1
    if n > 2:
        pred[:, 2:] = lfilter([b1, b2, 0.0], [1.0, -tr, det], ref[:, 1:-1], axis=1, zi=zi)[0]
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

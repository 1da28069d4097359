"""Calibrated behaviour of one simulated reach: the numbers a virtual user fitted by
:mod:`planners.calibrate` brings to a reach, and the platform's hinge.

:func:`plan_reach` turns a user's :class:`~planners.user_parameters.UserParameters` into a
:class:`ReachPlan` for one modality and target geometry (``d``: Start hand to target, m; ``r``:
shoulder to target over the arm's reach ``l_u + l_l``), drawing the trial-to-trial variability
from the caller's seeded generator (``rng=None``: the nominal reach):

- ``total`` (s): the completion-time law ``time_a + time_b d`` times a log-normal factor of s.d.
  ``timing_sd`` above its median 1 and ``timing_sd_low`` below (the law is fitted to the cells'
  medians); never shorter than the
  reaction plus :data:`MIN_MOVE` plus the logged hold. Every normal draw here stays within
  :data:`TAIL` s.d. (:func:`tail_normal`), and, on a protocol target, the completion time and
  the C7 displacement within the fitted subjects' recorded range for the cell
  (:meth:`~planners.user_parameters.UserParameters.recorded_range`, :func:`bounded_factor`).
- ``reaction`` (s): the fitted grasp-to-onset time; the hand rests that long first.
- ``switch_on`` (s, TS/JS): ``on_share * total``, when the user presses the button.
- ``correction`` (s): duration of the final corrective phase (elbow fixed, prosthetic users):
  the fitted ``tail`` (last switch-off to end of log) minus the logged hold; for EP, whose users
  never switched the interface off, ``correction`` (hand within 3 cm of its end to the end) minus
  the hold; times the reach's timing factor.
- ``trunk_c7`` (m): the trunk participation, the C7 law ``c7_a exp(c7_b (r - 1))`` times a
  log-normal factor of s.d. ``c7_sd + c7_sd_b (r - 1)`` above its median and ``c7_sd_low +
  c7_sd_low_b (r - 1)`` below (:meth:`~planners.user_parameters.UserParameters.c7_spread`) and
  mean 1 (the law is fitted to the cells' means: the factor is divided by its mean,
  :func:`tail_mean`, within the range if it bounds the draw); the users flex the trunk
  by the angle that moves C7 that far (:func:`trunk_flexion`), in time with their main movement,
  the prosthesis users at least as far as their arm needs (:func:`planners.users.reach_lean`),
  and the trunk still joins beyond that only when the arm cannot reach.
- ``aim_sd`` (m, per axis): the terminal scatter, ``terminal_scatter / sqrt(3)`` (the RMS distance
  of an isotropic 3-D normal is ``sigma sqrt(3)``); the systematic offset of the recorded
  prosthetic end points from the AB ones (``terminal_error``, 3-7 cm) is not simulated; ``bump_sd`` (m): the s.d. of
  the hand path's sideways bow, ``curvature * d / 0.674`` (the median of ``|N(0, s)|`` is
  0.674 s), so that the median simulated curvature is the fitted one.
- ``elbow_speed`` (rad/s, prosthetic): the fitted peak hinge speed; the TS user keeps the elbow the
  synergy drives below it (0: no calibrated cap).

:class:`Hinge` is the prosthesis' hinge: a second-order follower of the elbow reference with the
fitted natural frequency and damping, discretised exactly (zero-order hold) at the platform's
``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from planners.hinge import follower_matrices
from planners.user_parameters import UserParameters

HOLD = 0.3
"""Logged time after the release (s), as :data:`planners.reach.HOLD`."""
MIN_MOVE = 0.3
"""Shortest main movement a plan allows (s)."""
MIN_CORRECTION = 0.2
"""Shortest final correction (s)."""
TAIL = 2.0
"""The per-reach variability's normal draws stay within this many s.d. (4.6 % of a normal lies
beyond; a recorded cell of 10 trials seldom shows more): no reach outside the recordings'
range (untruncated, a C7 of 0.64 m where their 99th percentile is 0.43 m). The s.d. of the
truncated draws is :func:`tail_sd` of the fitted one."""


@dataclass(frozen=True)
class ReachPlan:
    """Per-reach calibrated numbers (module docstring); times in s, lengths in m."""

    total: float
    reaction: float
    switch_on: float
    correction: float
    trunk_c7: float
    aim_sd: float
    bump_sd: float
    elbow_speed: float = 0.0


def tail_normal(rng: np.random.Generator) -> float:
    """A standard normal draw within +/- :data:`TAIL` (redrawn outside)."""
    while True:
        z = float(rng.normal(0.0, 1.0))
        if -TAIL <= z <= TAIL:
            return z


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def tail_sd() -> float:
    """S.d. of a standard normal truncated at +/- :data:`TAIL` (0.88 at 2)."""
    density = math.exp(-0.5 * TAIL * TAIL) / math.sqrt(2.0 * math.pi)
    return math.sqrt(1.0 - 2.0 * TAIL * density / (_phi(TAIL) - _phi(-TAIL)))


def tail_mean(s: float, low: float | None = None, a: float = -TAIL, b: float = TAIL) -> float:
    """Mean of ``exp(s z)`` (``exp(low z)`` for ``z < 0``; default ``low = s``), ``z`` a standard
    normal within +/- :data:`TAIL` (:func:`tail_normal`), or within ``[a, b]``."""
    low = s if low is None else low
    upper = math.exp(0.5 * s * s) * (_phi(b - s) - _phi(max(a, 0.0) - s)) if b > 0.0 else 0.0
    lower = math.exp(0.5 * low * low) * (_phi(min(b, 0.0) - low) - _phi(a - low)) if a < 0.0 else 0.0
    return (upper + lower) / (_phi(b) - _phi(a))


def _z_at(ratio: float, up: float, low: float) -> float:
    """The ``z`` at which ``exp(z up)`` (``z >= 0``) or ``exp(z low)`` (``z < 0``) is ``ratio``
    (+/- inf where no spread reaches it)."""
    if ratio >= 1.0:
        return math.log(ratio) / up if up > 0.0 else math.inf
    if ratio <= 0.0 or low <= 0.0:
        return -math.inf
    return math.log(ratio) / low


def bounded_factor(rng: np.random.Generator, up: float, low: float, law: float, bound: tuple[float, float] | None,
                   mean_one: bool = False) -> float:
    """A per-reach factor ``exp(z up)`` (``exp(z low)`` below the median; divided by its mean
    with ``mean_one``), ``z`` a standard normal within +/- :data:`TAIL` (:func:`tail_normal`, one
    draw) and, with a ``bound`` (the recordings' range for the cell; None: none), within what
    keeps ``law`` times the factor inside it: the draw's quantile in +/- TAIL taken in that
    narrower interval (the normal truncated to it, its mean the one divided by; unchanged where
    the bound does not narrow it), or the bound's nearer end when the law lies beyond it by more
    than the draws reach."""
    z = tail_normal(rng)
    norm = tail_mean(up, low) if mean_one else 1.0
    if bound is None or law <= 0.0:
        return math.exp(z * (low if z < 0 else up)) / norm
    lo, hi = bound
    a, b = -TAIL, TAIL
    for _ in range(6 if mean_one else 1):  # the interval and the mean within it, to a fixed point
        a = max(-TAIL, _z_at(lo * norm / law, up, low))
        b = min(TAIL, _z_at(hi * norm / law, up, low))
        if a >= b:
            return (hi if law / norm > hi else lo) / law
        if mean_one:
            norm = tail_mean(up, low, a, b)
    if a > -TAIL or b < TAIL:
        u = (_phi(z) - _phi(-TAIL)) / (_phi(TAIL) - _phi(-TAIL))
        z = min(max(NormalDist().inv_cdf(_phi(a) + u * (_phi(b) - _phi(a))), a), b)
    return min(max(law * math.exp(z * (low if z < 0 else up)) / norm, lo), hi) / law


def plan_reach(user: UserParameters, modality: str, d: float, r: float,
               rng: np.random.Generator | None, target: str | None = None) -> ReachPlan:
    """The :class:`ReachPlan` of ``user`` for one reach to the protocol target named ``target``
    (its recorded ranges bound the draws; None: unbounded) (module docstring)."""
    p = user.modalities[modality]
    factor = 1.0
    law = user.completion_time(modality, d)
    if rng is not None:  # split at the median: the spread above it, and below it (if fitted)
        sd = float(p.get("timing_sd") or 0.0)
        factor = bounded_factor(rng, sd, float(p.get("timing_sd_low") or sd), law,
                                user.recorded_range(modality, target, "t_f"))
    reaction = max(float(p.get("reaction") or 0.0), 0.0)
    total = max(law * factor, reaction + MIN_MOVE + HOLD)
    c7 = user.c7(modality, r)
    if rng is not None:
        s, low = user.c7_spread(modality, r), user.c7_spread(modality, r, "lower")
        c7 *= bounded_factor(rng, s, low, c7, user.recorded_range(modality, target, "c7"), mean_one=True)
    # The corrective phase scales with the reach's timing factor as the rest does: fixed, a fast
    # draw left the main movement a fraction of its time (S3's TS Far: 0.4 s of 2.6, the planned
    # lean done in it at 1.4 rad/s, which the gyro read as shoulder extension, flexing the elbow).
    if modality in ("TS", "JS"):
        switch_on = float(p["on_share"]) * total
        correction = max((float(p["tail"]) - HOLD) * factor, MIN_CORRECTION)
    else:
        switch_on = 0.0
        correction = max((float(p.get("correction") or 0.0) - HOLD) * factor, MIN_CORRECTION)
    aim = float(p.get("terminal_scatter") or 0.0) / math.sqrt(3.0)
    bump = float(p.get("curvature") or 0.0) * d / 0.674
    speed = float(p.get("elbow_speed") or 0.0) / factor
    return ReachPlan(total, reaction, switch_on, correction, max(c7, 0.0), aim, bump, speed)


def trunk_flexion(c7_0: np.ndarray, c7_1: np.ndarray, delta: float, displacement: float) -> float:
    """Trunk flexion (rad) that moves C7 by ``displacement`` (m), from the C7 positions at the
    start posture (``c7_0``) and with the flexion joint turned by ``delta`` rad (``c7_1``): C7
    moves on a circle about the flexion axis, chord ``2 L sin(theta / 2)``. Capped at a quarter
    turn (a displacement beyond ``L sqrt(2)``)."""
    chord = float(np.linalg.norm(np.asarray(c7_1) - np.asarray(c7_0)))
    radius = chord / (2.0 * math.sin(0.5 * abs(delta)))
    x = min(displacement / (2.0 * radius), math.sin(math.pi / 4))
    return 2.0 * math.asin(max(x, 0.0))


class Hinge:
    """Second-order follower ``q'' = wn^2 (ref - q) - 2 zeta wn q'`` (rad) of the elbow
    reference, exact zero-order-hold discretisation at ``dt``; :meth:`step` takes this sample's
    reference and returns the hinge angle at the next sample."""

    def __init__(self, wn: float, zeta: float, dt: float, q0: float) -> None:
        a, b = follower_matrices(float(wn), float(zeta), dt)
        self._a = a.tolist()
        self._b = b.tolist()
        self.reset(q0)

    def reset(self, q0: float, rate: float = 0.0) -> None:
        self.q, self.rate = float(q0), float(rate)

    def step(self, ref: float) -> float:
        (a00, a01), (a10, a11) = self._a
        b0, b1 = self._b
        q, v = self.q, self.rate
        self.q = a00 * q + a01 * v + b0 * ref
        self.rate = a10 * q + a11 * v + b1 * ref
        return self.q


__all__ = ["Hinge", "ReachPlan", "bounded_factor", "plan_reach", "tail_mean", "tail_normal", "tail_sd", "trunk_flexion"]

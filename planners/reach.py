"""Able-bodied reach: a minimum-jerk straight hand path turned into joint motion at 90 Hz.

Everything here is in the standing frame of :mod:`toolkit.arm.urdf` (x forward, y up, z right, m)
and on an :class:`toolkit.arm.model.ArmModel` (Pinocchio). The joint motion comes from closed-loop
differential inverse kinematics: at each step ``qd = W J^T (J W J^T + lambda^2 I)^-1 (v_d + K e)``
with ``J`` the hand's world Jacobian (linear rows), ``v_d`` the path velocity and ``e`` the hand's
position error; ``W`` weights the joints. Joint limits are respected by an active set: a joint
that would cross its limit in the step is stopped at it and the step is re-solved without it.

Modelling assumptions (a planner, not a model of human motor control):

- The reach starts at rest from :func:`start_posture` (upper arm tilted a little forwards and
  out, as recorded, elbow at 90 deg, hand on the mid-line; the table's note for Start), and the
  hand follows a straight line to the target with the minimum-jerk time law
  ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` (Flash & Hogan 1985).
- The trunk joins only when the arm alone cannot reach: its weight is ``TRUNK_WEIGHT_MIN`` while
  the desired hand point is within ``TRUNK_ONSET`` of the arm's reach from the current shoulder,
  and rises smoothly to 1 as that distance reaches the arm's reach.
- The elbow of an able-bodied subject is a human joint (:data:`toolkit.arm.prosthesis.HUMAN_ELBOW`, 0..150 deg).
- Duration grows linearly with distance (``AB_TIME``), scaled per reach by a log-normal timing
  factor; a per-reach aim error (target perceived a few mm off) and a smooth lateral deviation
  of the path give the iteration-to-iteration variability, all from the caller's seeded
  ``numpy.random.Generator``.
- After the hand stops, the log runs ``HOLD`` s more (the platform logged ~0.3 s past release).

With ``user=`` (a calibrated :class:`planners.user_parameters.UserParameters`, the default of
:func:`planners.experiment.run_experiment`) the duration, reaction, aim scatter, path bow and
the trunk's participation come from the fitted laws instead (:mod:`planners.behaviour`): the
trunk flexes by the angle that moves C7 by the planned displacement, in time with the hand, and
joins beyond that only from ``CALIBRATED_TRUNK_ONSET`` of the arm's reach.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from toolkit.arm.girdle import ONSET, glenohumeral_elevation
from toolkit.arm.model import ArmModel
from toolkit.errors import PlannerError

DT = 1.0 / 90.0
"""Sample time of the VR platform's physics step (s)."""
START_ELBOW = math.pi / 2
"""Elbow flexion at Start (rad)."""
START_UPPER_ARM_FLEXION = 2.0 * math.pi / 180.0
START_UPPER_ARM_ABDUCTION = 12.0 * math.pi / 180.0
"""Tilt of the upper arm at Start from the vertical (rad): forwards (flexion, sagittal plane) and
away from the body (abduction, frontal plane). S1-S3's recorded grasps (the 480 session-3 trials
of every modality reconstructed by :func:`toolkit.recordings.reconstruct.reconstruct`, the upper arm in the
trunk frame at the first sample) hold it 2 deg forwards (median; quartiles -5, 9) and 12 deg out
(quartiles 8, 18), not hanging; with a hanging upper arm, the forearm turned in to the mid-line
crossed the trunk's front."""
TRUNK_WEIGHT_MIN = 1e-3
TRUNK_ONSET = 0.85
"""Trunk weight ramps from TRUNK_WEIGHT_MIN to 1 between TRUNK_ONSET and 1.0 of the arm's reach."""
CALIBRATED_TRUNK_ONSET = 0.95
"""The same onset for calibrated users, whose planned trunk motion already carries their chosen
participation: the trunk joins beyond it only as the arm comes to its full reach."""
ONSET_TAU = 0.0865
"""Share of a minimum-jerk movement's duration before its speed reaches 10 % of the peak (the
calibration's onset threshold): ``30 tau^2 (1 - tau)^2 = 0.1875``."""
AB_TIME = (0.6, 1.5)
"""Able-bodied movement time ``a + b * distance`` (s, s/m)."""
HOLD = 0.3
"""Logged time after the hand stops (s)."""
GAIN = 20.0
"""Position feedback gain of the differential IK (1/s); ``GAIN * DT`` = 0.22."""
DAMPING = 0.02
"""Damping ``lambda`` of the least-squares solve (m/s scale)."""


def minimum_jerk(tau):
    """Minimum-jerk time law: ``s(tau)`` and ``ds/dtau`` for ``tau`` in [0, 1] (clipped outside)."""
    if isinstance(tau, (int, float)):  # scalar fast path for the per-sample loops
        t = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else float(tau))
        return t**3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    return s, ds


def smooth_step(x):
    """0 below 0, 1 above 1, ``3x^2 - 2x^3`` between."""
    if isinstance(x, float):  # scalar fast path for the per-sample loops
        x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)
        return x * x * (3.0 - 2.0 * x)
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class Motion:
    """A simulated reach in the standing frame: what :mod:`planners.experiment` turns into a
    :class:`toolkit.recordings.trial.Trial`.

    ``q`` (N, nq) joint positions (rad) of ``model`` at times ``t`` (N,) s; ``enable`` (N,) the
    interface's own state (not lagged; None for AB); ``emg`` (N, 2) simulated sEMG A/B (EP only);
    ``target`` (3,) the standing-frame target; ``switch_on`` the first sample of each enabled
    stretch (the button was pressed at the sample before); ``info`` figures of the planner (TS:
    ``line``, the {R}-frame unit direction frozen at switch-on).
    """

    modality: str
    target_name: str
    t: np.ndarray
    q: np.ndarray
    target: np.ndarray
    enable: np.ndarray | None = None
    emg: np.ndarray | None = None
    switch_on: list[int] = field(default_factory=list)
    info: dict = field(default_factory=dict)


@dataclass
class ArmGeometry:
    """Numbers the planners derive once from an :class:`ArmModel` (no kinematics of their own):
    q indices of the ``trunk`` and ``shoulder`` groups and of the elbow (first prosthesis joint),
    those of the ``girdle``,
    the upper and lower arm lengths ``l_u``, ``l_l`` (m, between the model's shoulder, elbow and
    hand frames), the arm's ``reach`` from the shoulder with the elbow at its most extended
    (m) and the per-target cache of :func:`max_reach_with_trunk`."""

    trunk: np.ndarray
    shoulder: np.ndarray
    elbow: int
    l_u: float
    l_l: float
    reach: float
    v_min: np.ndarray
    """Minus the joint speed limits (rad/s)."""
    gaps: dict = field(default_factory=dict)
    start: np.ndarray | None = None
    """:func:`start_posture`, once computed."""
    limits: tuple = ()
    """The joint limits and speed limits as lists of floats: lower, upper (rad), -max, max (rad/s)."""
    per_joint: list = field(default_factory=list)
    """The same per joint: (lower, upper, -max, max) tuples in q order."""
    girdle: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """q indices of the shoulder girdle (empty without one): never solved for, they follow the
    model's coupling (:func:`dls_step`)."""


# id(arm) -> (weak reference to arm, its geometry); the entry goes with the model. Cheaper per
# lookup than a WeakKeyDictionary (the planners look it up every sample).
_GEOMETRY: dict[int, tuple[weakref.ref, ArmGeometry]] = {}


def geometry(arm: ArmModel) -> ArmGeometry:
    """The :class:`ArmGeometry` of ``arm``, computed on first use and kept while ``arm`` lives."""
    entry = _GEOMETRY.get(id(arm))
    if entry is not None and entry[0]() is arm:
        return entry[1]
    if not isinstance(arm, ArmModel):
        raise PlannerError(f"model: expected a toolkit ArmModel, got {type(arm).__name__}")
    q0 = arm.neutral()
    p_s, p_e, p_h = (arm.frame_position(q0, f) for f in ("shoulder", "elbow", "hand"))
    l_u, l_l = float(np.linalg.norm(p_e - p_s)), float(np.linalg.norm(p_h - p_e))
    elbow = int(arm.idx_q("prosthesis")[0])
    e_min = max(arm.lower[elbow], 0.0)
    reach = math.sqrt(l_u**2 + l_l**2 + 2 * l_u * l_l * math.cos(e_min))
    g = ArmGeometry(arm.idx_q("trunk"), arm.idx_q("shoulder"), elbow, l_u, l_l, reach,
                    v_min=-arm.velocity_limit)
    g.girdle = arm.idx_q("girdle") if arm.girdle_q is not None else g.girdle
    g.limits = (arm.lower.tolist(), arm.upper.tolist(), g.v_min.tolist(), arm.velocity_limit.tolist())
    g.per_joint = list(zip(*g.limits, strict=True))
    key = id(arm)

    def forget(_ref: weakref.ref) -> None:
        _GEOMETRY.pop(key, None)

    _GEOMETRY[key] = (weakref.ref(arm, forget), g)
    return g


def _cramer3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float, b0: float, b1: float,
             b2: float) -> tuple[float, float, float]:
    """``x`` with ``a x = b`` for the symmetric 3x3 ``a`` of upper triangle ``a00..a22`` (Cramer's
    rule on floats)."""
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    inv = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return ((c00 * b0 + c01 * b1 + c02 * b2) * inv, (c01 * b0 + c11 * b1 + c12 * b2) * inv,
            (c02 * b0 + c12 * b1 + c22 * b2) * inv)


def _solve3(a: np.ndarray, b: np.ndarray, lam2: float) -> np.ndarray:
    """Solve ``(a + lam2 I) x = b`` for a symmetric positive semi-definite 3x3 ``a`` (Cramer's
    rule on floats: numpy.linalg.solve costs ~15 us per call at this size)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array(_cramer3(a00 + lam2, a01, a02, a11 + lam2, a12, a22 + lam2, b0, b1, b2))


def clik_velocity(v_d, p_d, p) -> np.ndarray:
    """The CLIK's task velocity ``v_d + GAIN * (p_d - p)`` (3,) from 3 floats each: desired
    velocity and position, current position (float arithmetic, the same rounding as arrays)."""
    return np.array((v_d[0] + GAIN * (p_d[0] - p[0]), v_d[1] + GAIN * (p_d[1] - p[1]), v_d[2] + GAIN * (p_d[2] - p[2])))


def dls_step(
    arm: ArmModel,
    q: np.ndarray,
    jac: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    damping: float = DAMPING,
    dt: float = DT,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    advance: bool = False,
    feed: tuple[int, float] | None = None,
) -> np.ndarray:
    """Weighted damped least-squares joint velocity for task velocity ``v`` (m), with joints of
    zero weight fixed and joints that would leave their limits (``lower``/``upper``, default the
    model's) or exceed their speed in one step stopped at the limit and removed before
    re-solving (at most nq passes).

    ``advance``: return ``q + qd * dt`` instead, the next joint positions (the same floats,
    without the array arithmetic when no limit is reached); ``feed = (i, f)`` (with ``advance``):
    joint ``i`` also moves at ``f`` rad/s, on top of the solution (``q + (qd + f e_i) * dt``).

    A model with a shoulder girdle (``arm.girdle``) never solves for the girdle's joints: they
    follow the shoulder by the coupling (:meth:`~toolkit.arm.joints.JointTable.couple_girdle`),
    the shoulder's Jacobian columns carry the girdle's share (the chain rule through the
    coupling), and the girdle's velocity is what brings it to its coupled angles at the next
    step (within its speed limit); :data:`toolkit.arm.girdle.FIXED` holds it still."""
    g = geometry(arm)
    if g.girdle.size:
        return _girdle_step(arm, g, q, jac, v, w, damping, dt, lower, upper, advance, feed)
    return _dls_step(arm, g, q, jac, v, w, damping, dt, lower, upper, advance, feed)


def _girdle_step(arm: ArmModel, g: ArmGeometry, q: np.ndarray, jac: np.ndarray, v: np.ndarray, w: np.ndarray,
                 damping: float, dt: float, lower: np.ndarray | None, upper: np.ndarray | None, advance: bool,
                 feed: tuple[int, float] | None) -> np.ndarray:
    """:func:`dls_step` on a model with a girdle (its docstring)."""
    ip, ie, ia, i_f = arm.girdle_q  # type: ignore[misc]
    cpl = arm.girdle
    if w[ip] != 0.0 or w[ie] != 0.0:
        w = w.copy()
        w[ip] = w[ie] = 0.0
    if cpl is None or cpl.fixed:  # the girdle has no weight: it keeps its angles
        return _dls_step(arm, g, q, jac, v, w, damping, dt, lower, upper, advance, feed)
    ql = q.tolist()
    qa, qf = ql[ia], ql[i_f]
    e, de_a, de_f = glenohumeral_elevation(qa, qf)
    if e > ONSET:  # below it the coupling's slope is zero
        sp, se = cpl.slopes(e)
        if sp or se:
            jac = jac.copy()
            jac[:, ia] += jac[:, ip] * (sp * de_a) + jac[:, ie] * (se * de_a)
            jac[:, i_f] += jac[:, ip] * (sp * de_f) + jac[:, ie] * (se * de_f)
    out = _dls_step(arm, g, q, jac, v, w, damping, dt, lower, upper, advance, feed)
    na, nf = (float(out[ia]), float(out[i_f])) if advance else (qa + float(out[ia]) * dt, qf + float(out[i_f]) * dt)
    p1, e1 = cpl.angles(glenohumeral_elevation(na, nf)[0])
    vmin, vmax = g.limits[2], g.limits[3]
    for i, x in ((ip, p1), (ie, e1)):
        if x == ql[i]:  # (below the onset at both steps: it stays at zero)
            continue
        rate = min(max((x - ql[i]) / dt, vmin[i]), vmax[i])
        out[i] = ql[i] + rate * dt if advance else rate
    return out


def _dls_step(arm: ArmModel, g: ArmGeometry, q: np.ndarray, jac: np.ndarray, v: np.ndarray, w: np.ndarray,
              damping: float, dt: float, lower: np.ndarray | None, upper: np.ndarray | None, advance: bool,
              feed: tuple[int, float] | None) -> np.ndarray:
    """:func:`dls_step` without the girdle."""
    vmax, vmin = arm.velocity_limit, g.v_min
    if lower is None and upper is None:
        lower, upper, limits, per_joint = arm.lower, arm.upper, g.limits, g.per_joint
    else:
        lower = arm.lower if lower is None else lower
        upper = arm.upper if upper is None else upper
        limits = (lower.tolist(), upper.tolist(), g.limits[2], g.limits[3])
        per_joint = list(zip(*limits, strict=True))
    lam2 = damping**2
    if np.count_nonzero(w) == 1 and w[k := int(w.argmax())] > 0:
        one = np.zeros(q.shape[0])
        one[k] = dls_joint(jac[:, k].tolist(), v.tolist(), float(w[k]), lam2, dt, float(q[k]), limits[0][k],
                           limits[1][k], limits[2][k], limits[3][k])
        return _advanced(q, one, dt, feed) if advance else one
    # First pass without fixed joints (the common case: no limit reached), in as few numpy calls
    # as possible (ndarray.dot: half the call cost of @ at this size), speeds clipped and limits
    # checked in floats (the same comparisons); the loop below handles the rest.
    jw = jac * w
    qd = _solve3(jw.dot(jac.T), v, lam2).dot(jw)
    out: list[float] = []
    ahead: list[float] = []
    ql = q.tolist()
    keep, keep_ahead = out.append, ahead.append
    for x, (lo, hi, vlo, vhi), qk in zip(qd.tolist(), per_joint, ql, strict=True):
        x = vlo if x < vlo else x
        x = vhi if x > vhi else x
        nxt = qk + x * dt
        if nxt < lo or nxt > hi:
            break
        keep(x)
        keep_ahead(nxt)
    else:
        if not advance:
            return np.array(out)
        if feed is not None:
            i, f = feed
            ahead[i] = ql[i] + (out[i] + f) * dt
        return np.array(ahead)
    np.minimum(np.maximum(qd, vmin, out=qd), vmax, out=qd)
    nxt = q + qd * dt
    bad = (nxt < lower) | (nxt > upper)
    if not np.count_nonzero(bad):  # (a C call; ndarray.any goes through Python)
        return _advanced(q, qd, dt, feed) if advance else qd
    bad &= w > 0
    if not np.count_nonzero(bad):
        return _advanced(q, qd, dt, feed) if advance else qd
    w = w.copy()
    fixed = np.zeros(q.shape[0])  # velocity imposed on joints taken out of the solve
    for _ in range(q.shape[0] - 1):
        fixed[bad] = (np.minimum(np.maximum(nxt[bad], lower[bad]), upper[bad]) - q[bad]) / dt
        w[bad] = 0.0
        jw = jac * w
        qd = _solve3(jw.dot(jac.T), v - jac.dot(fixed), lam2).dot(jw) + fixed
        np.minimum(np.maximum(qd, vmin, out=qd), vmax, out=qd)
        nxt = q + qd * dt
        bad = (w > 0) & ((nxt < lower) | (nxt > upper))
        if not np.count_nonzero(bad):
            return _advanced(q, qd, dt, feed) if advance else qd
    return _advanced(q, qd, dt, feed) if advance else qd


def _advanced(q: np.ndarray, qd: np.ndarray, dt: float, feed: tuple[int, float] | None) -> np.ndarray:
    if feed is not None:
        qd[feed[0]] += feed[1]
    return q + qd * dt


def dls_joint(col, b, wk: float, lam2: float, dt: float, qk: float, lo: float, hi: float, vlo: float,
              vhi: float) -> float:
    """:func:`dls_step` when one joint alone has a (positive) weight ``wk``: its velocity, from its
    Jacobian column ``col`` (3 floats), the task velocity ``b`` (3 floats), its position ``qk``,
    limits ``lo``/``hi`` and speed limits ``vlo``/``vhi``. Float arithmetic with the same
    operations and rounding as the array path (the products with zero weights vanish exactly),
    at a third of its cost."""
    j0, j1, j2 = col
    c0, c1, c2 = j0 * wk, j1 * wk, j2 * wk  # the one column of jac * w
    a00, a01, a02, a11, a12, a22 = c0 * j0 + lam2, c0 * j1, c0 * j2, c1 * j1 + lam2, c1 * j2, c2 * j2 + lam2
    x0, x1, x2 = _cramer3(a00, a01, a02, a11, a12, a22, *b)  # as _solve3 does
    qd = x0 * c0 + x1 * c1 + x2 * c2
    qd = vlo if qd < vlo else qd
    qd = vhi if qd > vhi else qd
    nxt = qk + qd * dt
    if nxt < lo or nxt > hi:  # stopped at the limit: the re-solve without it leaves only that
        qd = ((hi if nxt > hi else lo) - qk) / dt
        qd = vlo if qd < vlo else qd
        qd = vhi if qd > vhi else qd
    return qd


def trunk_weight(arm: ArmModel, point, onset: float = TRUNK_ONSET) -> float:
    """Weight of the trunk joints for a desired hand point (3 floats): small while the arm
    reaches it from the current shoulder (last ``arm.update``), rising to 1 at the arm's full
    reach from ``onset`` of it (module docstring)."""
    sx, sy, sz = arm.position("shoulder").tolist()
    dx, dy, dz = point[0] - sx, point[1] - sy, point[2] - sz
    r = math.sqrt(dx * dx + dy * dy + dz * dz) / geometry(arm).reach
    return TRUNK_WEIGHT_MIN + (1.0 - TRUNK_WEIGHT_MIN) * smooth_step((r - onset) / (1.0 - onset))


def start_posture(model: ArmModel) -> np.ndarray:
    """Start posture: trunk upright, upper arm tilted from the vertical by
    :data:`START_UPPER_ARM_FLEXION` forwards and :data:`START_UPPER_ARM_ABDUCTION` away from the
    body (the recorded grasps), elbow at :data:`START_ELBOW`, and the upper arm turned about its
    own axis so that the hand lies on the body's mid-line (z = 0, the table's Start; S1's grasp
    positions lie 3 cm from it); the turn stops where a shoulder joint reaches its limit if the
    mid-line cannot be reached. Computed once per model (a new copy each call)."""
    g = geometry(model)
    if g.start is None:
        g.start = _start_posture(model)
    return g.start.copy()


def _upper_arm_turned(flexion: float, abduction: float, turn: float) -> np.ndarray:
    """Angles of the Y-X-Z shoulder joints (rotation about y, abduction about -x, flexion about z:
    :mod:`toolkit.arm.urdf`, right-side axes; a left model mirrors them at the same angles) that turn
    the hanging upper arm by ``turn`` (rad, internal) about its own axis and then tilt it, by the
    smallest rotation, to the direction ``(tan flexion, -1, tan abduction)``."""
    d = np.array([math.tan(flexion), -1.0, math.tan(abduction)])
    d /= np.linalg.norm(d)
    down = np.array([0.0, -1.0, 0.0])
    axis = np.cross(down, d)
    s = np.linalg.norm(axis)
    tilt = Rotation.identity() if s < 1e-15 else Rotation.from_rotvec(axis / s * math.atan2(s, down @ d))
    a, b, c = (tilt * Rotation.from_rotvec([0.0, turn, 0.0])).as_euler("YXZ")
    return np.array([a, -b, c])


def _start_posture(model: ArmModel) -> np.ndarray:
    q = model.neutral()
    q[int(model.idx_q("prosthesis")[0])] = START_ELBOW
    q = np.clip(q, model.lower, model.upper)
    sh = model.idx_q("shoulder")

    def at(turn: float) -> np.ndarray:
        qq = q.copy()
        qq[sh] = _upper_arm_turned(START_UPPER_ARM_FLEXION, START_UPPER_ARM_ABDUCTION, turn)
        return qq

    def bisect(inside, lo: float, hi: float) -> float:  # inside(lo) is True, inside(hi) False
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside(mid) else (lo, mid)
        return lo

    if not model.within_limits(at(0.0)):
        raise PlannerError("start posture: the upper arm's tilt at Start lies outside the model's shoulder limits")
    z0 = model.hand_position(at(0.0))[2]
    # Turning inwards moves the hand towards the mid-line, monotonically over a quarter turn.
    lateral = lambda u: np.sign(model.hand_position(at(u))[2]) == np.sign(z0)  # noqa: E731
    turn = math.pi / 2 if lateral(math.pi / 2) else bisect(lateral, 0.0, math.pi / 2)
    if not model.within_limits(at(turn)):
        turn = bisect(lambda u: model.within_limits(at(u)), 0.0, turn)
    return at(turn)


def max_reach_with_trunk(arm: ArmModel, target: np.ndarray) -> float:
    """Smallest distance (m) between ``target`` and the shoulder over the trunk's range minus the
    arm's reach: > 0 means the target cannot be reached at all (a grid of 9 values per trunk
    joint over its limits, evaluated at once by ``arm.placements``; cached per target)."""
    g = geometry(arm)
    key = tuple(np.round(target, 9))
    if key in g.gaps:
        return g.gaps[key]
    grids = [np.linspace(arm.lower[i], arm.upper[i], 9) for i in g.trunk]
    q = np.tile(arm.neutral(), (9 ** len(grids), 1))
    q[:, g.trunk] = np.array(np.meshgrid(*grids)).reshape(len(grids), -1).T
    shoulder = arm.placements(q, ("shoulder",))["shoulder"][0]
    best = float(np.min(np.linalg.norm(target - shoulder, axis=1)))
    g.gaps[key] = best - g.reach
    return g.gaps[key]


def check_reachable(arm: ArmModel, target: np.ndarray, name: str) -> None:
    """``PlannerError`` if ``target`` is out of reach even with the trunk at its limits."""
    gap = max_reach_with_trunk(arm, target)
    if gap > 0:
        raise PlannerError(
            f"target {name!r} at {np.round(target, 3).tolist()} m (standing frame) is {gap:.3f} m beyond the "
            f"arm's reach ({geometry(arm).reach:.3f} m) even with the trunk at its limits"
        )


def track_path(arm: ArmModel, q0: np.ndarray, p_path: np.ndarray, v_path: np.ndarray, weights, dt: float = DT,
               feed: tuple[int, np.ndarray] | None = None) -> np.ndarray:
    """Follow the hand path ``p_path``, ``v_path`` (n, 3) (desired positions and velocities, rows
    k = 1..n-1 tracked) from ``q0`` by the CLIK above; ``weights(arm, p_d) -> (nq,)`` (``p_d`` 3
    floats) may read the current positions of the hand and shoulder frames (the pass is the hand's
    :meth:`~toolkit.arm.model.ArmModel.jacobian_pass`, so the other readers raise). ``feed = (i, rate)`` (optional):
    joint ``i`` moves at ``rate[k]`` rad/s on top (the planned trunk motion), the CLIK solving for
    what it leaves of the hand velocity. Returns q (n, nq)."""
    q = np.array(q0, dtype=float)
    n = p_path.shape[0]
    out = np.empty((n, q.shape[0]))
    out[0] = q
    hand = arm.frame_id("hand")
    kinematics = arm.jacobian_pass(hand, ("shoulder",))
    i_ff, rate = feed if feed is not None else (0, np.zeros(n))
    rows = zip(p_path.tolist(), v_path.tolist(), rate.tolist(), strict=True)
    next(rows)
    for k, (p_d, v_d, f) in enumerate(rows, start=1):
        jac = kinematics(q)[:3]
        v = clik_velocity(v_d, p_d, arm.position(hand).tolist())
        if f:  # the fed joint's share of the hand velocity: its Jacobian column times its rate
            q = dls_step(arm, q, jac, v - jac[:, i_ff] * f, weights(arm, p_d), dt=dt, advance=True, feed=(i_ff, f))
        else:
            q = dls_step(arm, q, jac, v, weights(arm, p_d), dt=dt, advance=True)
        out[k] = q
    return out


def planned_trunk(arm: ArmModel, q0: np.ndarray, c7: float) -> float:
    """Trunk flexion (rad) from ``q0`` that moves the C7 frame by ``c7`` m (the calibrated
    trunk participation, :func:`planners.behaviour.trunk_flexion`), within the joint's range."""
    from planners.behaviour import trunk_flexion

    i = int(geometry(arm).trunk[0])
    arm.update(q0)
    c0 = arm.position("c7").copy()
    q1 = q0.copy()
    q1[i] += 0.1
    arm.update(q1)
    theta = trunk_flexion(c0, arm.position("c7"), 0.1, c7)
    return min(theta, float(arm.upper[i] - q0[i]))


def able_bodied_reach(
    model: ArmModel,
    target,
    target_name: str = "target",
    rng: np.random.Generator | None = None,
    q0=None,
    dt: float = DT,
    user=None,
) -> Motion:
    """Able-bodied reach from ``q0`` (default :func:`start_posture`) to the standing-frame point
    ``target`` (3,) m: minimum-jerk straight hand path, joint motion by weighted CLIK (module
    docstring). ``rng=None`` gives the nominal reach (no variability). ``user``
    (:class:`planners.user_parameters.UserParameters`) replaces the idealised timing, trunk and
    variability by the calibrated ones (:mod:`planners.behaviour`): the hand rests for the
    reaction time, the movement lasts what the completion-time law leaves, the trunk flexes by
    the planned C7 displacement in time with the hand."""
    if not isinstance(model, ArmModel):
        raise PlannerError(f"model: expected a toolkit ArmModel, got {type(model).__name__}")
    target = np.asarray(target, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise PlannerError(f"target: expected 3 finite coordinates (m), got {target!r}")
    check_reachable(model, target, target_name)
    q0 = start_posture(model) if q0 is None else model.check_q(q0)
    p0 = model.frame_position(q0, "hand")
    aim = target.copy()
    bump = np.zeros(3)
    timing = 1.0
    if rng is not None:
        aim = target + rng.normal(0.0, 0.004, 3)
        d = aim - p0
        side = np.cross(d, rng.normal(size=3))
        bump = side / max(float(np.linalg.norm(side)), 1e-9) * rng.normal(0.0, 0.012)
        timing = float(np.exp(rng.normal(0.0, 0.1)))
    dist = float(np.linalg.norm(aim - p0))
    duration = (AB_TIME[0] + AB_TIME[1] * dist) * timing
    n_rest, theta, onset, joins = 0, 0.0, TRUNK_ONSET, True
    if user is not None:
        from planners.behaviour import plan_reach

        arm = model
        arm.update(q0)
        d = float(np.linalg.norm(target - p0))
        g = geometry(arm)
        plan = plan_reach(user, "AB", d, float(np.linalg.norm(target - arm.position("shoulder"))) / (g.l_u + g.l_l),
                          rng, target_name)
        if rng is not None:  # the calibrated scatter replaces the idealised one drawn above
            aim = target + (aim - target) / 0.004 * plan.aim_sd
            bump = bump / 0.012 * plan.bump_sd
        duration = plan.total - plan.reaction - HOLD
        # The calibration's onset is where the speed passes 10 % of its peak, ONSET_TAU into a
        # minimum-jerk movement: rest only for what that leaves of the reaction time.
        rest = max(plan.reaction - ONSET_TAU * duration, 0.0)
        n_rest = int(round(rest / dt))
        duration = plan.total - rest - HOLD
        theta = planned_trunk(arm, q0, plan.trunk_c7)
        onset = CALIBRATED_TRUNK_ONSET
        # Beyond its planned lean the trunk joins only if that lean leaves the target out of the
        # arm's reach: joining where the hand's path passes near the arm's reach leaned it further
        # than planned and flexed the elbow back at the end (S9 Far: C7 0.55 m for a planned 0.37 m).
        q_end = q0.copy()
        q_end[int(g.trunk[0])] += theta
        joins = float(np.linalg.norm(target - arm.frame_position(q_end, "shoulder"))) > g.reach
    n_move = max(int(round(duration / dt)), 2)
    n = n_move + 1 + int(round(HOLD / dt))

    span = aim - p0
    rate = 1.0 / (n_move * dt)
    # The whole hand path at once (rows k = 0..n-1): position and velocity.
    tau = np.minimum(np.arange(n) / n_move, 1.0)
    s, ds = minimum_jerk(tau)
    bell, dbell = np.sin(math.pi * s), math.pi * np.cos(math.pi * s) * ds
    p_path = p0 + span * s[:, None] + bump * bell[:, None]
    v_path = (span * (ds * rate)[:, None] + bump * (dbell * rate)[:, None]) * (tau < 1.0)[:, None]

    w = np.ones(model.nq)
    trunk = geometry(model).trunk

    def weights(arm: ArmModel, p_d):
        w[trunk] = trunk_weight(arm, p_d, onset) if joins else 0.0  # dls_step does not modify w
        return w

    feed = None
    if theta:
        ff_rate = theta * minimum_jerk(np.minimum(np.arange(n) / n_move, 1.0))[1] / (n_move * dt)
        feed = (int(trunk[0]), ff_rate)

    q = track_path(model, q0, p_path, v_path, weights, dt, feed)
    if n_rest:
        q = np.concatenate([np.repeat(q[:1], n_rest, axis=0), q])
    return Motion("AB", target_name, np.arange(q.shape[0]) * dt, q, target)

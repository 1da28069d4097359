"""Simulated prosthesis users (TS, JS, EP) that drive the toolkit's online interfaces.

Two kinds of user: the **calibrated** user (``user=`` a :class:`planners.population.UserParameters`,
what :func:`planners.experiment.run_experiment` uses by default, fitted on recorded people) and
the **idealised** user (``user=None``), described below first. The calibrated user is the
idealised one with these changes (:mod:`planners.behaviour` turns the parameters into one reach's
plan):

- Platform-faithful inputs: the TS user feeds ``q_s`` as the platform measured it, the upper arm's
  angle in the world's sagittal plane (the log's ``gUA + pi/2``), also for the Close and Mid
  targets whose arm plane is not sagittal; TS and JS feed ``qd_s`` as the upper-arm tracker's gyro
  (world angular velocity, trunk included, about the upper arm's elbow axis; the log's
  ``-aDotUA``), read at the next sample as the platform did. The prosthesis' elbow is the fitted
  hinge (a second-order follower of the reference, lag ~75 ms), and the interfaces read it as
  ``q_e``. Simulated logs therefore replay through :mod:`toolkit.recordings.replay` as recorded ones do.
- Timing from the fitted laws: rest for the reaction time, (TS) aim and press the button at the
  fitted share of the completion time, extend for what the completion-time law leaves before the
  fitted corrective phase, keeping the synergy's elbow below the fitted peak hinge speed; (JS)
  move for what the law leaves; (EP) keep the interface on all along (as the recorded EP users
  did), shoulder phase for what the law leaves after the expected contraction phase. Every user
  then switches off (TS, JS) and takes the fitted corrective phase, aiming within the fitted
  terminal scatter (1-3 cm; the recorded prosthesis users' systematic 3-7 cm offset from their AB
  end points is not simulated).
- Trunk participation from the fitted C7 law: the trunk flexes by the angle that moves C7 by the
  planned displacement, in time with the main movement; beyond it the trunk joins only as the
  arm comes to its full reach (:data:`planners.reach.CALIBRATED_TRUNK_ONSET`).
- During the synergy the calibrated TS user moves its trunk only as planned (the solver moves
  shoulder flexion alone): the platform's gyro also reads the trunk's rotation (leaning forward
  reads as shoulder extension and flexes the elbow), which the user's internal model of the
  synergy (coupled to shoulder flexion) does not know, and letting the solver add trunk made the
  virtual user lean 15-20 cm on Mid instead of extending the elbow. What the line leaves is done in
  the corrective phase, elbow fixed. (Coupling every joint by its share of the gyro in the user's
  model made it exploit backward leaning; not kept.)

The idealised user:

Each user is a scripted planner on an :class:`toolkit.arm.model.ArmModel` (standing frame: x
forward, y up, z right, m, rad) at the platform's 90 Hz. The elbow is never planned by the user:
every sample the user's "measurement" is handed to the interface object of
:mod:`toolkit.synergy.interfaces` (``TaskSpaceSynergy``, ``JointSpaceSynergy(theta=1)``,
``EMGProportional``; the same objects the replay of recorded logs uses) and the elbow joint is
set to the reference it returns. None of this claims to model a human; the assumptions are:

Measurement fed to the planar interfaces (what the platform's trackers gave it):

- TS: the plane is the upper arm's plane of elbow motion: normal ``n`` = the elbow axis, fixed
  in {R} at the button press; in-plane axes ``e1`` (the {R} forward axis projected on the plane;
  {R}'s up axis if the plane is frontal) and ``e2 = n x e1``. ``q_s`` is the angle of the
  upper arm (shoulder->elbow, in {R}) from ``e1`` about ``n``; for a sagittal arm plane this is
  the :class:`~toolkit.synergy.interfaces.Measurement` definition (sagittal angle, the platform's
  ``gUA + pi/2``). For the other targets the arm plane is not sagittal, and the planar synergy
  is exact only in the arm's own plane, so that is the plane the simulated tracker reports
  (the platform's sagittal projection would add an error this simulation does not model).
  ``qd_s`` is the rate of the shoulder joint that turns the arm in that plane (the gyro).
- JS/EP: ``qd_s`` is the upper arm's angular velocity relative to the trunk about the current
  elbow axis (the gyro reading, what ``aDotUA`` gave the platform, toolkit sign); ``q_s`` is 0
  (neither interface reads it, so their users skip the kinematics for it);
  ``emg_a, emg_b`` the simulated sEMG.
- ``q_e`` is the elbow joint.
- The simulated elbow follows its reference exactly (no hinge lag); the interface integrates
  its reference explicitly with ``dt``, as the platform did.

Behaviour, one per modality (all durations scale with a per-reach log-normal timing factor,
all noise from the caller's seeded ``numpy.random.Generator``; ``rng=None`` gives the nominal
noise-free user):

- **TS**: from Start, aim with the shoulder only (elbow fixed, interface off): the hand moves on
  the sphere about the shoulder until the shoulder->hand direction points at the target, with
  an aim error of ``AIM_ERROR`` rad (s.d.). After a reaction time, press the button (rising
  edge: interface on). Then extend by rotating the upper arm in its plane (``shoulder_flexion``
  only: the one shoulder motion the planar synergy can keep on the line): each sample the user
  picks the shoulder and trunk velocities by damped least squares so that the hand follows a
  minimum-jerk straight world path from the switch-on position to the target, using an
  internal model of the synergy (the shoulder's hand-Jacobian column plus ``c`` times the
  elbow's, ``c`` the coupling that keeps the hand on the line). The trunk covers what the arm
  cannot: its weight is tiny while the desired point is within the arm's reach and rises to 1
  near it (as in the AB reach); the user stops the shoulder before the elbow comes within
  ``REACH_MARGIN / 2`` of its extension limit and keeps the synergy's elbow speed below
  ``SPEED_SHARE`` of its limit (past it the interface saturates and the hand leaves the line).
  A smooth tremor is added to the shoulder rate the interface measures. The line lives in
  {R}, so trunk motion carries it along. If line and trunk together cannot close the gap (the
  error stops shrinking; on Far, flexing the trunk pitches the line down), the user presses the
  button again (off) and finishes with trunk and shoulder, elbow fixed, as JS/EP users do.
- **JS**: plan a final posture by inverse kinematics (trunk weighted as in the AB reach), move
  all shoulder joints (and the planned trunk) towards it in joint space, minimum-jerk; switch the
  synergy on at the moment the user judges that the remaining shoulder motion will extend the
  elbow by what it needs (with timing noise), switch it off when the shoulder stops. Then the
  trunk (and, less, the shoulder) correct the remaining hand error with the elbow fixed.
- **EP**: sequential. Shoulder joints to the planned posture with the elbow fixed; press the
  button; contract the extensor (site B) or flexor (site A) at a random level with noise until
  the elbow is within the distance the user expects the filtered command to still carry it,
  relax; press the button again; then the trunk (and, less, the shoulder) correct the hand.
  sEMG is simulated as the platform's processed signal (0..100): a baseline, the contraction
  with a 0.1 s onset, multiplicative and additive noise.
- Far is beyond every arm's reach from the standing shoulder, so all three need the trunk there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.reach import (
    CALIBRATED_TRUNK_ONSET,
    DAMPING,
    DT,
    GAIN,
    HOLD,
    TRUNK_ONSET,
    Motion,
    check_reachable,
    clik_velocity,
    dls_advance,
    dls_joint,
    dls_step,
    geometry,
    minimum_jerk,
    planned_trunk,
    start_posture,
    trunk_weight,
)
from toolkit.arm.model import ArmModel
from toolkit.synergy.interfaces import EMGProportional, JointSpaceSynergy, Measurement

AIM_ERROR = 0.01
"""Standard deviation of the TS user's aim direction error (rad)."""
REACH_MARGIN = 5.0 * math.pi / 180.0
"""How far from its extension limit the users plan the elbow to stop (rad)."""
TREMOR = 0.003
"""Amplitude of the smooth shoulder tremor (rad)."""
TRUNK_RATE = 0.3
"""Fraction of the hand error the trunk removes per sample (TS)."""
TRUNK_W = np.array([1.0, 0.5, 0.7])
"""Relative weights of trunk flexion, lateral bend and rotation in the users' corrections."""
CORRECTION_SHOULDER_W = 0.3
"""Shoulder weight relative to the trunk in the JS/EP final correction."""
TOLERANCE = 0.01
"""Hand-target distance (m) at which the users stop correcting (release)."""
SPEED_SHARE = 0.7
"""Fraction of the elbow's speed limit the TS user lets the synergy command."""
STALL = 18
"""Samples over which a hand error that shrinks by less than 1 mm counts as stalled."""
MAX_CORRECTION = 1.5
"""Longest final correction (s)."""
EMG_BASE = (2.0, 6.0)
EMG_LEVEL = (45.0, 75.0)


@dataclass(frozen=True)
class _Timing:
    factor: float
    reaction: float


def _timing(rng: np.random.Generator | None) -> _Timing:
    if rng is None:
        return _Timing(1.0, 0.25)
    return _Timing(float(np.exp(rng.normal(0.0, 0.12))), float(rng.uniform(0.15, 0.35)))


def _tremor(rng: np.random.Generator | None, n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth tremor angle and rate (n,): three sinusoids of 1-4 Hz, random phases."""
    if rng is None:
        return np.zeros(n), np.zeros(n)
    t = np.arange(n) * dt
    f = rng.uniform(1.0, 4.0, 3)
    ph = rng.uniform(0.0, 2 * math.pi, 3)
    a = TREMOR * rng.normal(0.0, 1.0, 3) / math.sqrt(3)
    x = (a[:, None] * np.sin(2 * math.pi * f[:, None] * t + ph[:, None])).sum(0)
    v = (a[:, None] * 2 * math.pi * f[:, None] * np.cos(2 * math.pi * f[:, None] * t + ph[:, None])).sum(0)
    return x, v


_NO_EMG = (0.0, 0.0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v @ v))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (numpy.cross costs ~40 us per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class _Normals:
    """``rng.standard_normal(4)`` call after call, drawn in blocks: the same numbers (a block of
    n normals is the n draws in sequence) and, after :meth:`sync`, the same generator state.
    No other draw from ``rng`` may come between the first :meth:`four` and :meth:`sync`."""

    BLOCK = 512

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._buf: list[float] = []
        self._i = 0
        self._used = 0  # normals handed out since _state
        self._state = None

    def four(self) -> list[float]:
        if self._state is None:
            self._state = self.rng.bit_generator.state
        i = self._i
        if i + 4 > len(self._buf):
            self._buf, i = self.rng.standard_normal(self.BLOCK).tolist(), 0
        self._i = i + 4
        self._used += 4
        return self._buf[i:i + 4]

    def sync(self) -> None:
        """Leave ``rng`` where the draws handed out so far would have left it."""
        if self._state is not None:
            self.rng.bit_generator.state = self._state
            self.rng.standard_normal(self._used)
        self._buf, self._i, self._used, self._state = [], 0, 0, None


class _Recorder:
    """Samples of one simulated reach (joint positions, interface state, sEMG)."""

    def __init__(self, q0: np.ndarray) -> None:
        self.q = [q0.copy()]
        self.enable = [False]
        self.emg: list[tuple[float, float]] = [_NO_EMG]
        self.switch_on: list[int] = []

    def add(self, q: np.ndarray, enable: bool, emg=None) -> None:
        """One sample: ``q`` (copied), the interface state, sEMG A/B (2 floats, EP)."""
        if enable and not self.enable[-1]:
            self.switch_on.append(len(self.q))
        self.q.append(q.copy())
        self.enable.append(bool(enable))
        self.emg.append(_NO_EMG if emg is None else emg)

    def hold(self, q: np.ndarray, enable: bool, n: int) -> None:
        """``n`` samples (none if ``n <= 0``) of the still posture ``q``, as ``n`` calls of :meth:`add`
        without sEMG (the rows share one copy of ``q``)."""
        if n <= 0:
            return
        if enable and not self.enable[-1]:
            self.switch_on.append(len(self.q))
        self.q += [q.copy()] * n
        self.enable += [bool(enable)] * n
        self.emg += [_NO_EMG] * n

    def motion(self, modality: str, name: str, target: np.ndarray, dt: float, **info) -> Motion:
        q = np.array(self.q)
        emg = np.array(self.emg) if modality == "EP" else None
        return Motion(
            modality,
            name,
            np.arange(q.shape[0]) * dt,
            q,
            target,
            np.array(self.enable),
            emg,
            list(self.switch_on),
            info,
        )


class PlaneMeasure:
    """Planar measurement of the arm for the interfaces (module docstring): the plane of elbow
    motion frozen in {R} at :meth:`freeze`, and the angles in it."""

    def __init__(self, arm: ArmModel) -> None:
        self.arm, self.g = arm, geometry(arm)
        self._ids = tuple(arm.frame_id(f) for f in ("shoulder", "elbow", "hand"))
        self.e1 = self.e2 = self.n = None

    def elbow_axis(self) -> np.ndarray:
        """Elbow axis (world), from the elbow joint's frame (revolute axis in its own frame)."""
        return self.arm.axis(self.g.elbow)

    def freeze(self) -> None:
        """Fix the plane in {R} from the current kinematics (``arm.update`` called)."""
        r_r = self.arm.rotation("shoulder")
        n = r_r.T @ self.elbow_axis()
        e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if float(e1 @ e1) < 0.01:
            e1 = np.array([0.0, 1.0, 0.0]) - n[1] * n
        self.n, self.e1 = n, _unit(e1)
        self.e2 = _cross(n, self.e1)

    def angles(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``q_s`` (rad), the upper-arm direction and the shoulder->hand vector in {R} (m)."""
        arm, (i_s, i_e, i_h) = self.arm, self._ids
        r_r, p_s = arm.rotation(i_s), arm.position(i_s)
        a = (arm.position(i_e) - p_s).dot(r_r)  # R^T (p_e - p_s)
        h = (arm.position(i_h) - p_s).dot(r_r)
        return math.atan2(a.dot(self.e2), a.dot(self.e1)), a, h


class InterfaceDriver:
    """The user's side of the interface protocol: builds each sample's measurement from the
    kinematics (``arm.update`` already called, or a ``jacobian_pass`` that placed the shoulder,
    elbow and hand frames, except on a step that freezes the plane, which reads the elbow axis;
    for a ``JointSpaceSynergy`` or ``EMGProportional``, which read no angle of the arm, ``q_s`` is
    0 and the arm is not read), presses the button
    (one-sample rising edge, the interface toggles), and returns the elbow reference (rad,
    flexion positive). ``reads_arm``: whether :meth:`step` reads the kinematics; samples that only
    feed the driver take its :meth:`update`, which skips the pass when it does not.

    ``fixed_plane``: freeze the measurement plane at each switch-on (TS) instead of taking the
    current plane of the arm every sample (JS, EP; they only use its angular velocity).
    ``sagittal``: feed ``q_s`` as the platform measured it, the upper arm's angle in the world's
    sagittal plane (``atan2(u_y, u_x)``, the log's ``gUA + pi/2``) whatever the arm's plane (the
    caller then passes the tracker's gyro reading as ``qd_s``, :func:`tracker_gyro`)."""

    def __init__(self, arm: ArmModel, iface, fixed_plane: bool = False, sagittal: bool = False) -> None:
        self.arm, self.iface, self.fixed_plane, self.sagittal = arm, iface, fixed_plane, sagittal
        self.g = geometry(arm)
        self.meas = PlaneMeasure(arm)
        self.enabled = False
        self._press = False
        # (the exact classes: a subclass may read more of the measurement)
        self.reads_arm = sagittal or fixed_plane or type(iface) not in (JointSpaceSynergy, EMGProportional)

    def update(self, q: np.ndarray) -> None:
        """The forward pass at ``q`` that :meth:`step` reads, if it reads the arm (else none)."""
        if self.reads_arm:
            self.arm.update(q)

    def press(self) -> None:
        self._press = True

    def step(self, q: np.ndarray, qd_s: float, emg=None) -> float:
        button, self._press = self._press, False
        if button and not self.enabled and self.fixed_plane:
            self.meas.freeze()
        arm, (i_s, i_e, _) = self.arm, self.meas._ids
        if self.sagittal:
            ex, ey, _ = arm.position(i_e).tolist()
            sx, sy, _ = arm.position(i_s).tolist()
            q_s = math.atan2(ey - sy, ex - sx)
        elif self.fixed_plane:
            if self.meas.n is None:
                self.meas.freeze()
            q_s = self.meas.angles()[0]
        elif not self.reads_arm:  # JS and EP do not read q_s
            q_s = 0.0
        else:  # another interface: the sagittal angle in {R}, as the platform measured it
            ex, ey, ez = arm.position(i_e).tolist()
            sx, sy, sz = arm.position(i_s).tolist()
            (r00, r01, _), (r10, r11, _), (r20, r21, _) = arm.rotation(i_s).tolist()
            dx, dy, dz = ex - sx, ey - sy, ez - sz  # R^T (p_e - p_s), its x and y
            q_s = math.atan2(dx * r01 + dy * r11 + dz * r21, dx * r00 + dy * r10 + dz * r20)
        iface = self.iface
        if emg is None:
            ref = iface.step(Measurement(button, q_s, qd_s, float(q[self.g.elbow])))
        else:
            ref = iface.step(Measurement(button, q_s, qd_s, float(q[self.g.elbow]), float(emg[0]), float(emg[1])))
        self.enabled = bool(iface.enabled)
        return ref


def tracker_gyro(arm: ArmModel, qd: np.ndarray) -> float:
    """What the upper-arm tracker's gyro gave the platform as ``qd_s`` (rad/s): the upper arm's
    world angular velocity (trunk and shoulder joints) about the upper-arm link's z axis (the
    elbow axis), ``-aDotUA`` of the simulated log (:func:`planners.experiment.motion_to_trial`),
    at the last ``arm.update``."""
    omega = arm.jacobian("elbow")[3:].dot(qd)  # (ndarray.dot: the same product as @, at half its cost)
    # About the elbow joint's axis (the upper-arm link's z on a right arm, its mirror on a left
    # one: the platform mirrored a left arm's shoulder inputs).
    return float(omega.dot(arm.axis(geometry(arm).elbow)))


class _Elbow:
    """The prosthetic elbow: the reference itself (idealised users) or the fitted hinge
    (:class:`planners.behaviour.Hinge`, calibrated users)."""

    def __init__(self, user, q0: float, dt: float) -> None:
        self.hinge = None
        if user is not None and user.hinge:
            from planners.behaviour import Hinge

            self.hinge = Hinge(user.hinge["hinge_wn"], user.hinge["hinge_zeta"], dt, q0)

    def follow(self, ref: float) -> float:
        return ref if self.hinge is None else self.hinge.step(ref)


def _plan(arm: ArmModel, user, modality: str, q0: np.ndarray, target: np.ndarray, rng):
    """The calibrated :class:`planners.behaviour.ReachPlan` of this reach (None for the idealised
    user), from the Start geometry of ``arm`` at ``q0``."""
    if user is None:
        return None
    from planners.behaviour import plan_reach

    g = geometry(arm)
    arm.update(q0)
    d = float(np.linalg.norm(target - arm.position("hand")))
    r = float(np.linalg.norm(target - arm.position("shoulder"))) / (g.l_u + g.l_l)
    return plan_reach(user, modality, d, r, rng)


def _finish(plan, target: np.ndarray, rng) -> tuple[np.ndarray, float | None]:
    """Aim point (3,) m and duration (s; None: idealised) of the corrective phase. Calibrated
    users aim at the target plus normal scatter of ``aim_sd`` per axis (their fitted terminal
    scatter), for the fitted duration; idealised users aim at the target."""
    if plan is None:
        return target, None
    aim = target if rng is None else target + rng.normal(0.0, plan.aim_sd, 3)
    return aim, plan.correction


def solve_ik(
    arm: ArmModel, q0: np.ndarray, target: np.ndarray, weights, iterations: int = 40, tol: float = 1e-4,
    lower: np.ndarray | None = None, upper: np.ndarray | None = None,
) -> np.ndarray:
    """Static inverse kinematics of the hand to ``target`` by damped least-squares iterations from
    ``q0`` (joint limits ``lower``/``upper`` kept, default the model's); ``weights(arm) -> (nq,)``
    evaluated each iteration (after ``arm.update``)."""
    q = q0.copy()
    hand = arm.frame_id("hand")
    tx, ty, tz = np.asarray(target, dtype=float).tolist()
    for _ in range(iterations):
        arm.update(q)
        hx, hy, hz = arm.position(hand).tolist()
        ex, ey, ez = tx - hx, ty - hy, tz - hz
        if math.sqrt(ex * ex + ey * ey + ez * ez) < tol:  # (numpy.linalg.norm's float arithmetic)
            break
        # the error clipped to 5 cm per axis, as a velocity over one step
        v = np.array((min(max(ex, -0.05), 0.05) / DT, min(max(ey, -0.05), 0.05) / DT, min(max(ez, -0.05), 0.05) / DT))
        q = dls_advance(arm, q, arm.jacobian(hand)[:3], v, weights(arm), dt=DT, lower=lower, upper=upper)
    return q


def _correct(
    arm: ArmModel,
    rec: _Recorder,
    q: np.ndarray,
    target: np.ndarray,
    duration: float | None,
    timing: _Timing,
    enable: bool,
    dt: float,
) -> np.ndarray:
    """Final correction with the elbow fixed: trunk (weight 1) and shoulder (CORRECTION_SHOULDER_W)
    move the hand along a minimum-jerk straight line to the target, then hold. ``duration`` (s,
    calibrated users) replaces the idealised ``0.35 + 2 * error`` s."""
    g = geometry(arm)
    hand = arm.frame_id("hand")
    p0 = arm.frame_position(q, "hand")
    err = float(np.linalg.norm(target - p0))
    w = np.zeros(q.shape[0])
    w[g.trunk] = TRUNK_W
    w[g.shoulder] = CORRECTION_SHOULDER_W
    if err > TOLERANCE * 0.5:
        n = max(int(round(min((0.35 + 2.0 * err) * timing.factor, MAX_CORRECTION) / dt)), 2)
        if duration is not None:
            n = max(int(round(duration / dt)), 2)
        span = target - p0
        s, ds = minimum_jerk(np.arange(1, n + 1) / n)
        p_path, v_path = p0 + span * s[:, None], span * (ds / (n * dt))[:, None]
        kinematics = arm.jacobian_pass(hand)
        for p_d, v_d in zip(p_path.tolist(), v_path.tolist(), strict=True):
            jac = kinematics(q)[:3]
            v = clik_velocity(v_d, p_d, arm.position(hand).tolist())
            q = dls_advance(arm, q, jac, v, w, dt=dt)
            rec.add(q, enable)
    elif duration is not None:  # already there: the calibrated user still takes its time
        rec.hold(q, enable, int(round(duration / dt)))
    rec.hold(q, enable, int(round(HOLD / dt)))
    return q


def _shape(arm: ArmModel, target: np.ndarray) -> tuple[float, float]:
    """Reach geometry: the arm's planned maximum shoulder->hand distance (elbow REACH_MARGIN short
    of its extension limit) and the matching elbow angle."""
    g = geometry(arm)
    e = arm.lower[g.elbow] + REACH_MARGIN
    return math.sqrt(g.l_u**2 + g.l_l**2 + 2 * g.l_u * g.l_l * math.cos(e)), e


def _start(arm: ArmModel, iface, target, target_name: str, rng: np.random.Generator | None):
    """Common start of a prosthetic user's reach: the checked target (3,), this reach's timing, the
    Start posture q0 (the interface reset to its elbow angle) and a recorder holding q0."""
    target = np.asarray(target, dtype=float)
    check_reachable(arm, target, target_name)
    timing = _timing(rng)
    q0 = start_posture(arm)
    iface.reset(q_e0=float(q0[geometry(arm).elbow]))
    return target, timing, q0, _Recorder(q0)


def ts_reach(
    arm: ArmModel,
    iface,
    target,
    target_name: str = "target",
    rng: np.random.Generator | None = None,
    dt: float = DT,
    user=None,
) -> Motion:
    """Task-space synergy user (module docstring) reaching the standing-frame ``target`` (3,) m;
    ``iface`` is a ``toolkit.synergy.interfaces.TaskSpaceSynergy`` for this subject, reset here.
    ``user`` (:class:`planners.population.UserParameters`): the calibrated user (module docstring)."""
    target, timing, q0, rec = _start(arm, iface, target, target_name, rng)
    g = geometry(arm)
    hand = arm.frame_id("hand")
    plan = _plan(arm, user, "TS", q0, target, rng)
    elbow = _Elbow(user, float(q0[g.elbow]), dt)
    if plan is not None:
        rec.hold(q0, False, int(round(plan.reaction / dt)))
    q = q0.copy()
    arm.update(q)
    p_s, p_h = arm.position("shoulder").copy(), arm.position("hand").copy()
    d = float(np.linalg.norm(p_h - p_s))
    u0 = (p_h - p_s) / d
    u_t = _unit(target - p_s)
    if rng is not None:
        u_t = _unit(u_t + rng.normal(0.0, AIM_ERROR, 3))
    ang = math.acos(float(np.clip(u0 @ u_t, -1.0, 1.0)))
    axis = _cross(u0, u_t)
    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-12 else np.array([0.0, 0.0, 1.0])

    # Aim: the hand on the sphere about the (still) shoulder, rotated about `axis` by s * ang.
    n_aim = max(int(round((0.45 + 0.35 * ang) * timing.factor / dt)), 2)
    if plan is not None:  # the press comes at the calibrated switch-on time, straight after aiming
        n_aim = max(int(round((plan.switch_on - plan.reaction) / dt)), int(round(0.25 / dt)))
    w = np.zeros(arm.nq)
    w[g.shoulder] = 1.0

    cross_u0, along_u0 = _cross(axis, u0), axis * (axis @ u0)

    def on_sphere(s: np.ndarray) -> np.ndarray:
        c, sn = np.cos(s * ang)[:, None], np.sin(s * ang)[:, None]
        return p_s + d * (u0 * c + cross_u0 * sn + along_u0 * (1 - c))

    # The aim path for k = 1..n_aim at once; its velocity by a forward difference in s.
    s_aim, ds_aim = minimum_jerk(np.arange(1, n_aim + 1) / n_aim)
    p_aim = on_sphere(s_aim)
    v_aim = (on_sphere(np.minimum(s_aim + 1e-4, 1.0)) - p_aim) / 1e-4 * (ds_aim / (n_aim * dt))[:, None]
    v_aim[s_aim >= 1] = 0.0
    kinematics = arm.jacobian_pass(hand)
    for p_d, v_d in zip(p_aim.tolist(), v_aim.tolist(), strict=True):
        jac = kinematics(q)[:3]
        v = clik_velocity(v_d, p_d, arm.position(hand).tolist())
        q = dls_advance(arm, q, jac, v, w, dt=dt)
        rec.add(q, False)
    rec.hold(q, False, max(int(round(timing.reaction / dt)), 1) if plan is None else 0)

    # Switch on (the drive freezes the plane); the line is the shoulder->hand direction now.
    arm.update(q)
    drive = InterfaceDriver(arm, iface, fixed_plane=True, sagittal=plan is not None)
    drive.press()
    meas = drive.meas
    meas.freeze()
    line = _unit(meas.angles()[2])
    p_on = arm.position(hand).copy()
    # Movement time from the perceived distance: the part the arm covers and the rest (trunk).
    dist = float(np.linalg.norm(target - arm.position("shoulder")))
    if rng is not None:
        dist *= 1.0 + rng.normal(0.0, 0.02)
    r_max, _ = _shape(arm, target)
    h_r = meas.angles()[2]
    r_on = float(np.linalg.norm(h_r))
    r_goal = min(dist, r_max)
    isf = int(g.shoulder[-1])
    # Rotating shoulder_flexion by +x turns the upper arm by +x or -x about the plane normal.
    sign = 1.0 if arm.axis(isf) @ (arm.rotation("shoulder") @ meas.n) > 0 else -1.0
    trunk_need = max(dist - r_goal, 0.0)
    n_ext = max(int(round((0.6 + 1.5 * abs(r_goal - r_on) + 1.5 * trunk_need) * timing.factor / dt)), 2)
    theta, onset, i_flex = 0.0, TRUNK_ONSET, int(g.trunk[0])
    if plan is not None:
        elapsed = len(rec.q) * dt
        n_ext = max(int(round((plan.total - elapsed - plan.correction - HOLD) / dt)), int(round(0.4 / dt)))
        theta = planned_trunk(arm, q, plan.trunk_c7)
        onset = CALIBRATED_TRUNK_ONSET
    # The calibrated user keeps to its planned time: what is left after n_ext goes to the
    # corrective phase with the interface off.
    n_tot = n_ext + (int(round(MAX_CORRECTION / dt)) if plan is None else 1)
    _, trem_v = _tremor(rng, n_tot + 1, dt)
    e_stop = arm.lower[g.elbow] + 0.5 * REACH_MARGIN
    errs: list[float] = []
    span, i_e, i_s = target - p_on, g.elbow, arm.frame_id("shoulder")
    w_base = np.zeros(arm.nq)
    w_base[isf] = 1.0
    vmax_share, trem = SPEED_SHARE * float(arm.velocity_limit[g.elbow]), trem_v.tolist()
    if plan is not None and plan.elbow_speed:  # below the peak elbow speed the recorded users drove
        vmax_share = min(plan.elbow_speed, float(arm.velocity_limit[g.elbow]))
    gyro = 0.0
    ff_rate = theta * minimum_jerk(np.arange(1, n_tot + 1) / n_ext)[1] / (n_ext * dt)
    q_e = float(q[g.elbow])
    s_ext, ds_ext = minimum_jerk(np.arange(1, n_tot + 1) / n_ext)
    p_ext = p_on + span * s_ext[:, None]
    v_ext = span * (ds_ext / (n_ext * dt))[:, None]
    p_ext_l, v_ext_l, ff_l = p_ext.tolist(), v_ext.tolist(), ff_rate.tolist()
    lam2 = DAMPING**2
    sf_limits = (float(arm.lower[isf]), float(arm.upper[isf]), float(g.v_min[isf]), float(arm.velocity_limit[isf]))
    qd_cal = np.zeros(arm.nq)  # the calibrated user's joint velocity: shoulder flexion and the planned trunk
    # The hand's chain alone: it moves every frame the loop reads, and its Jacobian's angular rows
    # are the joint axes; but the first step re-freezes the plane (the switch-on press), which
    # reads the elbow axis of a full pass.
    kinematics = arm.jacobian_pass(hand, ("shoulder", "elbow"))
    for k in range(n_tot):
        if k:
            jac6 = kinematics(q)
        else:
            arm.update(q)
            jac6 = arm.jacobian(hand)
        px, py, pz = p_ext_l[k]
        hx, hy, hz = arm.position(hand).tolist()
        ex, ey, ez = px - hx, py - hy, pz - hz
        errs.append(math.sqrt(ex * ex + ey * ey + ez * ez))
        stalled = k >= n_ext + STALL and errs[-1 - STALL] - errs[-1] < 1e-3
        if k >= n_ext and (errs[-1] < TOLERANCE * 0.5 or stalled):
            break
        # The user's internal model of the synergy: the elbow moves with the shoulder so that the
        # hand stays on the line (world direction line_w); the column of shoulder_flexion becomes
        # J_sf + c J_e with c the least-squares coupling.
        jac = jac6[:3]  # (of a new array: the coupling is added in place)
        rows = jac6.tolist()
        # c = -(P j_s . P j_e) / |P j_e|^2 with P = I - l l^T (l the line in world axes):
        # P j . P j' = j . j' - (l . j)(l . j')
        lx, ly, lz = arm.rotation(i_s).dot(line).tolist()
        sx, sy, sz = rows[0][isf], rows[1][isf], rows[2][isf]
        ux, uy, uz = rows[0][i_e], rows[1][i_e], rows[2][i_e]
        ls, le = lx * sx + ly * sy + lz * sz, lx * ux + ly * uy + lz * uz
        ee = ux * ux + uy * uy + uz * uz - le * le
        c = -(sx * ux + sy * uy + sz * uz - ls * le) / max(ee, 1e-12)
        # The user keeps the elbow the synergy drives below SPEED_SHARE of its speed limit.
        cap = vmax_share / max(abs(c), 1e-9)
        vx, vy, vz = v_ext_l[k]
        vx, vy, vz = vx + GAIN * ex, vy + GAIN * ey, vz + GAIN * ez
        if plan is None:
            jac[:, isf] += c * jac[:, i_e]
            w = w_base.copy()
            w[g.trunk] = TRUNK_W * trunk_weight(arm, p_ext_l[k], onset)
            v = np.array((vx, vy, vz))
            qd = dls_step(arm, q, jac, v, w, dt=dt)
            if q_e + c * float(qd[isf]) * dt < e_stop:  # the user stops short of the elbow's limit
                w[isf] = 0.0
                w[g.trunk] = TRUNK_W
                qd = dls_step(arm, q, jac, v, w, dt=dt)
            qd_sf = min(max(float(qd[isf]), -cap), cap) + trem[k]
            qd[isf] = qd_sf
            ref = drive.step(q, sign * qd_sf)
        else:
            # Calibrated: shoulder flexion alone (weight 1) solves for the hand velocity the
            # planned trunk flexion leaves; the trunk moves only as planned while the synergy is
            # on (module docstring).
            f = 0.0
            if theta and k < n_ext:  # the planned trunk flexion, in time with the hand
                f = ff_l[k]
                vx, vy, vz = vx - rows[0][i_flex] * f, vy - rows[1][i_flex] * f, vz - rows[2][i_flex] * f
            qd_sf = dls_joint((sx + c * ux, sy + c * uy, sz + c * uz), (vx, vy, vz), 1.0, lam2, dt, float(q[isf]),
                              *sf_limits)
            if q_e + c * qd_sf * dt < e_stop:  # the user stops short of the elbow's limit
                qd_sf = 0.0
            qd_sf = min(max(qd_sf, -cap), cap) + trem[k]
            qd = qd_cal
            qd[isf], qd[i_flex] = qd_sf, f
            # The platform's gyro reading at this sample is the motion up to it (the last step's):
            # tracker_gyro(arm, qd), in floats from the axes of the two joints that move.
            ref = drive.step(q, gyro)
            nx, ny, nz = rows[3][i_e], rows[4][i_e], rows[5][i_e]
            gyro = (qd_sf * (rows[3][isf] * nx + rows[4][isf] * ny + rows[5][isf] * nz)
                    + f * (rows[3][i_flex] * nx + rows[4][i_flex] * ny + rows[5][i_flex] * nz))
        q = q + qd * dt
        q[i_e] = q_e = elbow.follow(ref)
        rec.add(q, drive.enabled)
    arm.update(q)
    if plan is not None or np.linalg.norm(target - arm.position("hand")) > TOLERANCE:
        # The line cannot be brought to the target: press the button (off) and finish with the
        # trunk and the shoulder, elbow fixed, as the JS and EP users do. (The recorded users
        # switched off at the end of nearly every reach, then took their corrective phase.)
        for _ in range(max(int(round(timing.reaction / dt)), 1) if plan is None else 0):
            arm.update(q)
            q[g.elbow] = drive.step(q, 0.0)
            rec.add(q, drive.enabled)
        drive.press()
        arm.update(q)
        drive.step(q, 0.0)
        rec.add(q, drive.enabled)
        q = _correct(arm, rec, q, *_finish(plan, target, rng), timing, False, dt)
    else:
        for _ in range(int(round(HOLD / dt))):
            arm.update(q)
            q[g.elbow] = drive.step(q, 0.0)
            rec.add(q, drive.enabled)
    return rec.motion(
        "TS",
        target_name,
        target,
        dt,
        line=line,
        plane=(meas.e1, meas.e2, meas.n),
        r_goal=r_goal,
        dist=dist,
        p_on=p_on,
    )


def _plan_posture(arm: ArmModel, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Final posture the JS/EP users aim for: inverse kinematics of the hand to the target with the
    elbow kept ``REACH_MARGIN`` inside its limits; the arm alone first, then, if the target is
    still out of reach, the trunk joins (it covers only what the arm cannot)."""
    g = geometry(arm)
    lo, hi = arm.lower.copy(), arm.upper.copy()
    lo[g.elbow] += REACH_MARGIN
    hi[g.elbow] -= REACH_MARGIN
    w_arm = np.zeros(q0.shape[0])
    w_arm[g.shoulder] = 1.0
    w_arm[g.elbow] = 1.0
    w_all = w_arm.copy()
    w_all[g.trunk] = TRUNK_W
    q = solve_ik(arm, q0, target, lambda _k: w_arm, lower=lo, upper=hi)
    if np.linalg.norm(target - arm.frame_position(q, "hand")) > 1e-3:
        q = solve_ik(arm, q, target, lambda _k: w_all, lower=lo, upper=hi)
    return q


def _gyro_path(arm: ArmModel, q: np.ndarray, qd: np.ndarray, joints) -> np.ndarray:
    """Angular velocity (N,) rad/s about the elbow axis that the joints ``joints`` give, moving at
    ``qd`` (N, nq) at the postures ``q`` (N, nq), every sample at once: the shoulder joints give
    the upper arm's rate relative to the trunk (the idealised users' gyro), the joints that move
    the upper arm (trunk and shoulder) the :func:`tracker_gyro` reading."""
    axes = arm.joint_axes(q, [*joints, geometry(arm).elbow])  # (N, 3, len(joints) + 1)
    along = (axes[:, :, :-1] * axes[:, :, -1:]).sum(axis=1)  # each joint's axis . the elbow axis
    return (along * qd[:, joints]).sum(axis=1)


def _min_jerk_inverse(s_target: float) -> float:
    """``tau`` in [0, 1] with minimum_jerk(tau) = s_target (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if minimum_jerk(mid)[0] < s_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def js_reach(
    arm: ArmModel,
    iface,
    target,
    target_name: str = "target",
    rng: np.random.Generator | None = None,
    dt: float = DT,
    user=None,
) -> Motion:
    """Joint-space synergy user (module docstring) reaching the standing-frame ``target`` (3,) m;
    ``iface`` is a ``toolkit.synergy.interfaces.JointSpaceSynergy`` for this subject, reset here.
    ``user`` (:class:`planners.population.UserParameters`): the calibrated user (module docstring)."""
    target, timing, q0, rec = _start(arm, iface, target, target_name, rng)
    g = geometry(arm)
    plan = _plan(arm, user, "JS", q0, target, rng)
    elbow = _Elbow(user, float(q0[g.elbow]), dt)
    drive = InterfaceDriver(arm, iface)
    q_plan = q0
    if plan is not None:
        for _ in range(int(round(plan.reaction / dt))):
            drive.update(q0)
            drive.step(q0, 0.0)
            rec.add(q0, False)
        q_plan = q0.copy()
        q_plan[g.trunk[0]] += planned_trunk(arm, q0, plan.trunk_c7)
    q_f = _plan_posture(arm, q_plan, target)
    arm.update(q0)
    n_w = arm.axis(g.elbow).copy()
    moving = np.concatenate([g.trunk, g.shoulder])
    delta = q_f[moving] - q0[moving]
    # Elbow change the synergy must produce, and the gyro rotation that produces it.
    theta = float(getattr(iface, "theta", 1.0))
    need = -(q_f[g.elbow] - q0[g.elbow]) / theta
    gyro_total = float(sum((q_f[i] - q0[i]) * (arm.axis(i) @ n_w) for i in g.shoulder))
    dist = float(np.linalg.norm(arm.frame_position(q_f, "hand") - arm.frame_position(q0, "hand")))
    n_mv = max(int(round((0.7 + 1.4 * dist) * timing.factor / dt)), 2)
    if plan is not None:
        n_mv = max(int(round((plan.total - plan.reaction - plan.correction - HOLD) / dt)), int(round(0.4 / dt)))
    use = need > 0.09 and gyro_total > 0.0  # the synergy only extends the elbow as the arm rises
    tau_on = 2.0
    if use:
        tau_on = _min_jerk_inverse(max(1.0 - need / gyro_total, 0.0)) if need < gyro_total else 0.0
        if rng is not None:
            tau_on = float(np.clip(tau_on + rng.normal(0.0, 0.05), 0.0, 0.9))
    _, trem_v = _tremor(rng, n_mv + 2, dt)
    # The joint velocities of the whole movement at once.
    ds = minimum_jerk(np.arange(n_mv) / n_mv)[1]
    qd_mv = np.zeros((n_mv, q0.shape[0]))
    qd_mv[:, moving] = delta * ds[:, None] / (n_mv * dt)
    qd_mv[:, g.shoulder[-1]] += trem_v[:n_mv]
    # The postures too (q + qd dt step by step, as a cumulative sum adds), the elbow's column set in
    # the loop from the interface; the gyro does not depend on the elbow, so it comes at once.
    path = np.cumsum(np.vstack([q0, qd_mv * dt]), axis=0)
    if plan is None:
        qd_s = _gyro_path(arm, path[:-1], qd_mv, g.shoulder).tolist()
    else:  # the tracker's reading of the last step, read at the next sample as the platform's gyro
        qd_s = [0.0, *_gyro_path(arm, path[:-2], qd_mv[:-1], arm.supporting_joints("elbow")).tolist()]
    i_e, q = g.elbow, path[0]
    for k in range(n_mv):
        if use and not drive.enabled and k / n_mv >= tau_on:
            drive.press()
        drive.update(q)
        ref = drive.step(q, qd_s[k])
        nxt = path[k + 1]
        if plan is not None:
            nxt[i_e] = elbow.follow(ref)
        else:
            nxt[i_e] = ref if drive.enabled else q[i_e]
        q = nxt
        rec.add(q, drive.enabled)
    q = q.copy()
    if drive.enabled:
        for _ in range(max(int(round(timing.reaction / dt)), 1) if plan is None else 0):
            drive.update(q)
            drive.step(q, 0.0)
            rec.add(q, True)
        drive.press()
        drive.update(q)
        drive.step(q, 0.0)
        rec.add(q, False)
    _correct(arm, rec, q, *_finish(plan, target, rng), timing, False, dt)
    return rec.motion("JS", target_name, target, dt, planned=q_f, tau_on=tau_on if use else None)


def ep_reach(
    arm: ArmModel,
    iface,
    target,
    target_name: str = "target",
    rng: np.random.Generator | None = None,
    dt: float = DT,
    user=None,
) -> Motion:
    """sEMG proportional user (module docstring) reaching the standing-frame ``target`` (3,) m;
    ``iface`` is a ``toolkit.synergy.interfaces.EMGProportional`` for this subject, reset here.
    ``user`` (:class:`planners.population.UserParameters`): the calibrated user (module docstring)."""
    target, timing, q0, rec = _start(arm, iface, target, target_name, rng)
    g = geometry(arm)
    plan = _plan(arm, user, "EP", q0, target, rng)
    elbow = _Elbow(user, float(q0[g.elbow]), dt)
    drive = InterfaceDriver(arm, iface)
    q_plan, always_on = q0, False
    if plan is not None:
        # The recorded EP users switched the interface on before the grasp and left it on.
        share = float(user.modalities["EP"].get("starts_on") or 0.0)
        always_on = share >= 0.5 if rng is None else bool(rng.random() < share)
        if always_on:
            iface.reset(q_e0=float(q0[g.elbow]), enabled=True)
            rec.enable[0] = True
        q_plan = q0.copy()
        q_plan[g.trunk[0]] += planned_trunk(arm, q0, plan.trunk_c7)
    q_f = _plan_posture(arm, q_plan, target)
    base = np.array([3.5, 3.5]) if rng is None else rng.uniform(*EMG_BASE, 2)
    level = float(np.mean(EMG_LEVEL)) if rng is None else float(rng.uniform(*EMG_LEVEL))
    lead = 0.17 if rng is None else float(rng.uniform(0.1, 0.25))

    b0, b1 = base.tolist()
    normals = _Normals(rng) if rng is not None else None

    def emg(active: float, site: int) -> tuple[float, float]:
        # base + contraction at ``site``, times (1 + 0.1 N(0, 1)) plus N(0, 2), clipped to 0..100
        x0, x1 = (b0 + active * level, b1) if site == 0 else (b0, b1 + active * level)
        if normals is not None:
            # four standard normals: the same draws as normal(size=2), normal(0, 2, 2)
            z0, z1, z2, z3 = normals.four()
            x0, x1 = x0 * (1.0 + 0.1 * z0) + 2.0 * z2, x1 * (1.0 + 0.1 * z1) + 2.0 * z3
        return min(max(x0, 0.0), 100.0), min(max(x1, 0.0), 100.0)

    # A: shoulder (and the planned trunk) to the planned posture, elbow fixed, interface off.
    sh = g.shoulder if plan is None else np.concatenate([g.trunk, g.shoulder])
    delta = q_f[sh] - q0[sh]
    n_a = max(int(round((0.5 + 0.6 * float(np.abs(delta).sum())) * timing.factor / dt)), 2)
    q = q0.copy()
    if plan is not None:
        for _ in range(int(round(plan.reaction / dt))):
            drive.update(q)
            x = emg(0.0, 0)
            drive.step(q, 0.0, x)
            rec.add(q, drive.enabled, x)
        # What the completion-time law leaves after the contraction phase (its expected length at
        # the mean contraction level, plus onset and the filters' settling) and the correction.
        speed = float(getattr(iface, "gain", 0.015)) * max(level - float(base.mean()), 1.0)
        n_b = abs(q_f[g.elbow] - q0[g.elbow]) / speed + 0.3
        n_a = max(int(round((plan.total - plan.reaction - n_b - plan.correction - HOLD) / dt)),
                  int(round(0.3 / dt)))
    # The shoulder path of the whole phase at once.
    q_a = q0[sh] + delta * minimum_jerk(np.arange(1, n_a + 1) / n_a)[0][:, None]
    for k in range(1, n_a + 1):
        q[sh] = q_a[k - 1]
        drive.update(q)
        if plan is None:
            drive.step(q, 0.0, emg(0.0, 0))
            rec.add(q, False, emg(0.0, 0))
        else:
            x = emg(0.0, 0)
            q[g.elbow] = elbow.follow(drive.step(q, 0.0, x))
            rec.add(q, drive.enabled, x)
    # B: button, then contract until the elbow is `lead` seconds from the goal, relax, wait, button.
    for _ in range(max(int(round(timing.reaction / dt)), 1) if plan is None else 0):
        drive.update(q)
        x = emg(0.0, 0)
        drive.step(q, 0.0, x)
        rec.add(q, drive.enabled, x)
    if not always_on:
        drive.press()
    goal = q_f[g.elbow]
    site = 1 if goal < q[g.elbow] else 0  # B extensor extends (q_e decreases)
    onset = int(round(0.1 / dt))
    active, k, still, prev = True, 0, 0, q[g.elbow]
    while k < int(round(4.0 / dt)):
        ramp = min(k / onset, 1.0) if active else 0.0
        x = emg(ramp, site)
        drive.update(q)
        ref = drive.step(q, 0.0, x)
        rate = (ref - prev) / dt
        prev = ref
        q[g.elbow] = elbow.follow(ref)
        rec.add(q, drive.enabled, x)
        k += 1
        if active and abs(goal - ref) <= abs(rate) * lead and k > onset:
            active = False
        if active and k > onset and (goal - ref) * (1 if site == 0 else -1) <= 0:
            active = False
        still = still + 1 if (not active and abs(rate) < 0.05) else 0
        if still >= 5:
            break
    if not always_on:
        drive.press()
    drive.update(q)
    x = emg(0.0, 0)
    drive.step(q, 0.0, x)
    rec.add(q, drive.enabled, x)
    # C: trunk and shoulder correct, elbow fixed.
    n0 = len(rec.q)
    if normals is not None:
        normals.sync()  # before the next draw of another kind
    _correct(arm, rec, q, *_finish(plan, target, rng), timing, always_on, dt)
    for j in range(n0, len(rec.q)):
        rec.emg[j] = emg(0.0, 0)
    if normals is not None:
        normals.sync()
    return rec.motion("EP", target_name, target, dt, planned=q_f)


__all__ = ["InterfaceDriver", "PlaneMeasure", "ep_reach", "js_reach", "solve_ik", "ts_reach"]

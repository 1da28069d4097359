"""Simulated prosthesis users (TS, JS, EP) that drive the toolkit's online interfaces.

Two kinds of user: the **calibrated** user (``user=`` a :class:`planners.user_parameters.UserParameters`,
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
- Timing from the fitted laws: rest for the reaction time, (TS) aim with the arm's plane turned
  vertical (the plane the platform's sagittal measurement assumes) and press the button at the
  fitted share of the completion time, extend for what the completion-time law leaves before the
  fitted corrective phase, and keep the synergy on while the hand still approaches, keeping the
  synergy's elbow below the fitted peak hinge speed; (JS) move for what the law leaves, pressing
  when the rest of the movement, as the tracker's gyro reads it, will extend the elbow as
  planned; (EP) keep the interface on all along (as the recorded EP users
  did), shoulder phase for what the law leaves after the expected contraction phase. Every user
  then switches off (TS, JS) and takes the fitted corrective phase (what the planned time leaves),
  aiming within the fitted
  terminal scatter (1-3 cm; the recorded prosthesis users' systematic 3-7 cm offset from their AB
  end points is not simulated).
- Trunk participation from the fitted C7 law: the trunk flexes by the angle that moves C7 by the
  planned displacement (at least what the arm needs to reach the target, :func:`reach_lean`), in
  time with the main movement; beyond it the trunk joins only as the
  arm comes to its full reach (:data:`planners.reach.CALIBRATED_TRUNK_ONSET`), and the corrective
  phase moves the shoulder before the trunk (:data:`planners.corrective.CALIBRATED_SHOULDER_W`).
- During the synergy the calibrated TS user moves its trunk only as planned (the solver moves
  shoulder flexion alone): the platform's gyro also reads the trunk's rotation (leaning forward
  reads as shoulder extension and flexes the elbow). The user knows it of its planned lean: it
  raises the shoulder by what the lean takes from the elbow (without, the elbow flexed on Far
  and the corrective phase leaned the trunk up to 0.65 m of C7). Letting the solver add trunk
  made the virtual user lean 15-20 cm on Mid instead of extending the elbow, and coupling every
  joint by its share of the gyro in the user's model made it exploit backward leaning; neither
  kept. What the line leaves is done in the corrective phase, elbow fixed.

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

Every user is one function, ``ts_reach``, ``js_reach`` or ``ep_reach(arm, iface, target,
target_name="target", rng=None, dt=DT, user=None) -> Motion``: ``arm`` the subject's model with the
prosthetic elbow, ``iface`` the subject's interface object of that modality (reset at the start of
the reach), ``target`` the standing-frame point (3,) m (``PlannerError`` naming ``target_name`` if
out of reach even with the trunk), ``rng`` the reach's generator, ``dt`` the sample time (s) and
``user`` the calibrated user's :class:`planners.user_parameters.UserParameters` (None: idealised).

Behaviour, one module per modality (all durations scale with a per-reach log-normal timing factor,
all noise from the caller's seeded ``numpy.random.Generator``; ``rng=None`` gives the nominal
noise-free user): :mod:`planners.ts_user`, :mod:`planners.js_user`, :mod:`planners.ep_user`. They
share what is here (the reach's timing and recording, the prosthetic elbow, the calibrated plan),
:mod:`planners.interface_driver` (the measurement and the button), :mod:`planners.posture` (the
final posture the JS/EP users aim for) and :mod:`planners.corrective` (the corrective phase,
elbow fixed). Far is beyond every arm's reach from the standing shoulder, so all three need the
trunk there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from planners.behaviour import Hinge, ReachPlan, plan_reach
from planners.interface_driver import InterfaceDriver
from planners.reach import Motion, check_reachable, clik_velocity, dls_step, geometry, start_posture
from planners.user_parameters import UserParameters
from toolkit.arm.model import ArmModel

REACH_MARGIN = 5.0 * math.pi / 180.0
"""How far from its extension limit the users plan the elbow to stop (rad)."""
TREMOR = 0.003
"""Amplitude of the smooth shoulder tremor (rad)."""
TRUNK_W = np.array([1.0, 0.5, 0.7])
"""Relative weights of trunk flexion, lateral bend and rotation in the users' corrections."""
CORRECTION_SHOULDER_W = 0.3
"""Shoulder weight relative to the trunk in the JS/EP final correction."""
TOLERANCE = 0.01
"""Hand-target distance (m) at which the users stop correcting (release)."""
MAX_CORRECTION = 1.5
"""Longest final correction (s)."""

EMG = Callable[[float, int], tuple[float, float]]
"""The EP user's simulated sEMG A/B (0..100) at a contraction level (0..1) of a site (0: A, 1: B)."""


@dataclass(frozen=True)
class Timing:
    """One reach's timing: the factor every idealised duration scales by, the reaction time (s)."""

    factor: float
    reaction: float


def _timing(rng: np.random.Generator | None) -> Timing:
    if rng is None:
        return Timing(1.0, 0.25)
    return Timing(float(np.exp(rng.normal(0.0, 0.12))), float(rng.uniform(0.15, 0.35)))


def reaction_samples(timing: Timing, plan: ReachPlan | None, dt: float) -> int:
    """Samples the idealised user waits before a press (its reaction time, at least one); none
    for the calibrated user, whose plan times its presses."""
    return max(int(round(timing.reaction / dt)), 1) if plan is None else 0


def tremor(rng: np.random.Generator | None, n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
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


NO_EMG = (0.0, 0.0)


class Recorder:
    """Samples of one simulated reach (joint positions, interface state, sEMG)."""

    def __init__(self, q0: np.ndarray) -> None:
        self.q: list[np.ndarray] = [q0.copy()]
        self.enable: list[bool] = [False]
        self.emg: list[tuple[float, float]] = [NO_EMG]
        self.switch_on: list[int] = []

    def add(self, q: np.ndarray, enable: bool, emg: tuple[float, float] | None = None) -> None:
        """One sample: ``q`` (copied), the interface state, sEMG A/B (2 floats, EP)."""
        if enable and not self.enable[-1]:
            self.switch_on.append(len(self.q))
        self.q.append(q.copy())
        self.enable.append(bool(enable))
        self.emg.append(NO_EMG if emg is None else emg)

    def hold(self, q: np.ndarray, enable: bool, n: int) -> None:
        """``n`` samples (none if ``n <= 0``) of the still posture ``q``, as ``n`` calls of :meth:`add`
        without sEMG (the rows share one copy of ``q``)."""
        if n <= 0:
            return
        if enable and not self.enable[-1]:
            self.switch_on.append(len(self.q))
        self.q += [q.copy()] * n
        self.enable += [bool(enable)] * n
        self.emg += [NO_EMG] * n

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


class Elbow:
    """The prosthetic elbow: the reference itself (idealised users) or the fitted hinge
    (:class:`planners.behaviour.Hinge`, calibrated users)."""

    def __init__(self, user: UserParameters | None, q0: float, dt: float) -> None:
        self.hinge: Hinge | None = None
        if user is not None and user.hinge:
            self.hinge = Hinge(user.hinge["hinge_wn"], user.hinge["hinge_zeta"], dt, q0)

    def follow(self, ref: float) -> float:
        return ref if self.hinge is None else self.hinge.step(ref)


def _plan(arm: ArmModel, user: UserParameters | None, modality: str, q0: np.ndarray, target: np.ndarray,
          rng: np.random.Generator | None, target_name: str) -> ReachPlan | None:
    """The calibrated :class:`planners.behaviour.ReachPlan` of this reach to ``target`` (the
    protocol target ``target_name``; None for the idealised user), from the Start geometry of
    ``arm`` at ``q0``."""
    if user is None:
        return None
    g = geometry(arm)
    arm.update(q0)
    d = float(np.linalg.norm(target - arm.position("hand")))
    r = float(np.linalg.norm(target - arm.position("shoulder"))) / (g.l_u + g.l_l)
    plan = plan_reach(user, modality, d, r, rng, target_name)
    return replace(plan, trunk_c7=max(plan.trunk_c7, reach_lean(arm, q0, target)))


LEAN_GRID = 46
"""Trunk flexion angles (0 to the joint's limit) :func:`reach_lean` tries."""


def reach_lean(arm: ArmModel, q0: np.ndarray, target: np.ndarray) -> float:
    """C7 displacement (m) of the least trunk flexion from ``q0`` that brings ``target`` within
    the arm's reach with the elbow ``REACH_MARGIN`` short of its extension limit (0 when it
    already is; the most the joint allows when no flexion does). The calibrated prosthesis users
    lean at least that far in their main movement: a lean drawn shorter than the arm needs is
    otherwise made up with the elbow fixed in the corrective phase, by a trunk motion that
    corrects the hand's direction as well and overshoots the need (TS Far: C7 0.39 m where the
    law and the arm's need are 0.3 m)."""
    g = geometry(arm)
    e = float(arm.lower[g.elbow]) + REACH_MARGIN
    r_max = math.sqrt(g.l_u**2 + g.l_l**2 + 2 * g.l_u * g.l_l * math.cos(e))
    i = int(g.trunk[0])
    q = np.tile(q0, (LEAN_GRID, 1))
    q[:, i] += np.linspace(0.0, max(float(arm.upper[i] - q0[i]), 0.0), LEAN_GRID)
    frames = arm.placements(q, ("shoulder", "c7"))
    gap = np.linalg.norm(target - frames["shoulder"][0], axis=1) - r_max
    c7 = np.linalg.norm(frames["c7"][0] - frames["c7"][0][0], axis=1)
    if gap[0] <= 0.0:
        return 0.0
    k = int(np.argmax(gap <= 0.0)) if np.any(gap <= 0.0) else int(np.argmin(gap))
    if k == 0 or gap[k] > 0.0:
        return float(c7[k])
    w = gap[k - 1] / (gap[k - 1] - gap[k])  # linear between the grid's last miss and first reach
    return float(c7[k - 1] + w * (c7[k] - c7[k - 1]))


def begin(
    arm: ArmModel, iface, target, target_name: str, rng: np.random.Generator | None, user: UserParameters | None,
    modality: str, dt: float,
) -> tuple[np.ndarray, Timing, np.ndarray, Recorder, ReachPlan | None, Elbow]:
    """Common start of a prosthetic user's reach: the checked target (3,), this reach's timing, the
    Start posture q0 (the interface reset to its elbow angle), a recorder holding q0, the
    calibrated plan (None: idealised ``user``) and the elbow (at q0's angle)."""
    target = np.asarray(target, dtype=float)
    check_reachable(arm, target, target_name)
    timing = _timing(rng)
    q0 = start_posture(arm)
    q_e0 = float(q0[geometry(arm).elbow])
    iface.reset(q_e0=q_e0)
    plan = _plan(arm, user, modality, q0, target, rng, target_name)
    return target, timing, q0, Recorder(q0), plan, Elbow(user, q_e0, dt)


def idle(drive: InterfaceDriver, rec: Recorder, q: np.ndarray, n: int, emg: EMG | None = None) -> None:
    """``n`` samples of the still arm at ``q`` (elbow included: the reference is not followed), the
    interface fed no shoulder motion and, with ``emg`` (EP), the relaxed muscles' sEMG."""
    for _ in range(n):
        drive.update(q)
        x = None if emg is None else emg(0.0, 0)
        drive.step(q, 0.0, x)
        rec.add(q, drive.enabled, x)


def follow_path(arm: ArmModel, rec: Recorder, q: np.ndarray, p_path: np.ndarray, v_path: np.ndarray, w: np.ndarray,
                enable: bool, dt: float) -> np.ndarray:
    """The hand from ``q`` along the desired positions and velocities ``p_path``, ``v_path`` (n, 3)
    by the CLIK of :mod:`planners.reach` with joint weights ``w``, each of the n samples recorded
    with the interface state ``enable``; returns the last joint positions."""
    hand = arm.frame_id("hand")
    kinematics = arm.jacobian_pass(hand)
    for p_d, v_d in zip(p_path.tolist(), v_path.tolist(), strict=True):
        jac = kinematics(q)[:3]
        v = clik_velocity(v_d, p_d, arm.position(hand).tolist())
        q = dls_step(arm, q, jac, v, w, dt=dt, advance=True)
        rec.add(q, enable)
    return q


__all__ = ["Elbow", "Recorder", "Timing", "begin", "follow_path", "idle", "reach_lean", "reaction_samples", "tremor"]

"""The simulated experiment: subjects x modalities x targets x iterations, as VRProEP-like trials.

Results are :class:`toolkit.recordings.trial.Trial` objects in the **log world frame** of the recorded
data, so one reader/metrics pipeline handles both. The VRProEP world is Unity's, which is
*left-handed*: y up, the subject faces -x, and the subject's right is +z (in S1's logs the right
acromion tracker is at larger z than C7, and the Close target, +0.12 m to the right in the table,
at larger z than Far). The map from the standing frame (right-handed: x forward, y up, z right)
is therefore the reflection of the forward axis, not a rotation::

    p_log = (-x, y, z) + LOG_ORIGIN

(a proper rotation about y, (x, y, z) -> (-x, y, -z), would put a right arm on the subject's
left). ``LOG_ORIGIN`` is zero: the standing frame's origin (floor below the hip) sits at the log
origin; metrics only use differences.

Simulated columns, per sample (``dt = 1/90 s``, ``t`` from 0 at the start of the reach, which
stands for the grasp at Start; the log runs 0.3 s past the release as on the platform):

- ``hand``: model frame ``hand`` (grasp point); ``c7``, ``acromion`` trackers: model frames
  ``c7``, ``acromion``; ``upper_arm`` tracker: 60 % of the way from the shoulder joint centre to
  the elbow; ``forearm`` tracker (AB only): half-way from elbow to grasp point.
- Tracker angles ``a, b, g`` (rad, unwrapped) are *not* Unity Euler angles (the trackers'
  mounting is unknown); they are chosen so the platform's conventions hold: for each arm
  segment with direction ``u`` (proximal to distal, standing frame) ``g = atan2(u_y, u_x) - pi/2``
  (so that ``q_s = gUA + pi/2`` is the upper arm's elevation in the sagittal plane, -pi/2
  hanging), ``a = atan2(u_z, -u_y)`` (elevation in the frontal plane, 0 hanging) and ``b`` the
  segment's rotation about its own axis relative to the standing frame, unwrapped. Trunk
  trackers (C7, acromion) carry the trunk joint angles ``(lateral bend, rotation, -flexion)``.
- Tracker angular velocity (rad/s, tracker frame): the segment's angular velocity in its own
  link frame ``omega = (wx, wy, wz)``, logged as ``(-wz, wx, wy)``, so that ``aDotUA`` is minus
  the rotation rate about the elbow axis: ``aDotUA = -d(gUA)/dt`` for sagittal motion, as the
  platform's logs show.
- ``hand_orientation``: roll-pitch-yaw (as ``pinocchio.rpy.matrixToRpy``) of the hand frame in the standing
  frame, wrapped to [0, 2 pi) (the log's 0..360 deg range); not Unity's Euler angles either.
- Extra columns: ``simulated`` (1.0, :data:`toolkit.protocol.SIMULATED`, on every simulated log: the
  reconstruction refuses it, as the angles above are not Unity Euler angles) and, on prosthetic
  trials, the clearance figures (:data:`CLEARANCE_COLUMNS`).
- ``qE = -q_e``, ``qDotE = -qd_e`` (log sign: negative = flexion); ``enable`` is the
  interface's own state delayed by one sample, as the platform logged it; ``emg`` (EP) the
  simulated processed sEMG, columns A (flexor) and B (extensor).
- A left arm (the model of a left-side subject, the z-mirror of the right one) is logged in the
  platform's left-arm convention: its motion mirrored back to the right arm (``z -> -z``,
  rotations ``M R M``), logged as above and mirrored with :meth:`toolkit.recordings.trial.Trial.mirrored`
  about the standing frame's mid-line (``z0 = 0``); positions are then those of the left model.
  A case-study subject (``Subject.is_case_study``) does the AB trials with the sound arm.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from planners.reach import DT, HUMAN_ELBOW, Motion, able_bodied_reach, check_reachable, geometry
from planners.targets import parse_targets, target_position
from planners.users import ep_reach, js_reach, ts_reach
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW, VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError
from toolkit.protocol import MODALITIES, SIMULATED, TARGETS
from toolkit.recordings.trial import Tracker, Trial
from toolkit.runtime.executor import map_tasks

LOG_ORIGIN = np.zeros(3)
"""Standing-frame origin in the log world (m)."""
LOG_MIRROR = np.array([-1.0, 1.0, 1.0])
"""Axis signs of the standing -> log map (module docstring)."""
HEIGHT_RANGE = (1.55, 1.95)
"""Heights (m) :func:`sample_subjects` draws from (uniform), sex drawn 50/50."""
UPPER_ARM_TRACKER = 0.6
"""Upper-arm tracker position as a fraction of the way shoulder -> elbow."""
SESSION = 1


def to_log(p) -> np.ndarray:
    """Standing-frame positions (..., 3) m -> VRProEP log world (module docstring)."""
    return np.asarray(p, dtype=float) * LOG_MIRROR + LOG_ORIGIN


def from_log(p) -> np.ndarray:
    """Inverse of :func:`to_log`."""
    return (np.asarray(p, dtype=float) - LOG_ORIGIN) * LOG_MIRROR


def parse_modalities(spec) -> tuple[str, ...]:
    """Modalities from ``"ab,ts"``, ``"all"`` or a sequence (case-insensitive), in the given order;
    ``PlannerError`` on an unknown or empty list."""
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    names = [str(n).strip().upper() for n in names if str(n).strip()]
    if not names:
        raise PlannerError(
            f"modality: expected one or more of {', '.join(MODALITIES)} or 'all', got {spec!r}"
        )
    if names == ["ALL"]:
        return ("AB", "TS", "JS", "EP")
    for n in names:
        if n not in MODALITIES:
            raise PlannerError(f"modality: {n.lower()!r} is not one of ab, ts, js, ep (or 'all')")
    return tuple(dict.fromkeys(names))


def sample_subjects(n: int, rng: np.random.Generator, height_range=HEIGHT_RANGE) -> list[Subject]:
    """``n`` subjects with heights uniform in ``height_range`` (m), sex 50/50, de Leva lengths
    (:meth:`Subject.from_height`), named ``SIM1..SIMn``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PlannerError(f"subjects: expected an integer >= 1, got {n!r}")
    out = []
    for i in range(int(n)):
        h = float(rng.uniform(*height_range))
        sex = "male" if rng.random() < 0.5 else "female"
        out.append(Subject.from_height(h, sex=sex, name=f"SIM{i + 1}"))
    return out


# --- Motion -> Trial -------------------------------------------------------------------------


def _unwrap(x: np.ndarray) -> np.ndarray:
    """``numpy.unwrap(x, axis=0)``, without its work when no step reaches pi (no turn to undo)."""
    if np.all(np.abs(np.diff(x, axis=0)) < math.pi):
        return x
    return np.unwrap(x, axis=0)


def _segment_angles(u: np.ndarray, rot: np.ndarray, g_offset: float = 0.0) -> np.ndarray:
    """(N, 3) angles a, b, g of a segment with direction u (N, 3) and link rotations (N, 3, 3).

    ``g_offset`` shifts g: the real AB logs put the forearm tracker's g half a turn from the
    upper arm's (the elbow angle is ``gE - gUA - pi`` there), so the forearm passes ``pi``.
    """
    g = np.arctan2(u[:, 1], u[:, 0]) - math.pi / 2 + g_offset
    a = np.arctan2(u[:, 2], -u[:, 1])
    # Rotation about the segment axis: angle of the link's x axis about -y (its long axis).
    b = np.arctan2(-rot[:, 2, 0], rot[:, 0, 0])
    return _unwrap(np.stack([a, b, g], axis=1))


def _angular_velocity(rot: np.ndarray, dt: float) -> np.ndarray:
    """(N, 3) angular velocity in the link frame from rotations (N, 3, 3), logged as (-wz, wx, wy)."""
    w = np.zeros((rot.shape[0], 3))
    if rot.shape[0] > 1:
        rel = np.swapaxes(rot[:-1], 1, 2) @ rot[1:]  # R_k^T R_{k+1}: rotation over one step, link frame
        cos = np.clip((rel[:, 0, 0] + rel[:, 1, 1] + rel[:, 2, 2] - 1.0) / 2.0, -1.0, 1.0)
        theta = np.arccos(cos)
        vee = np.stack(
            [rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], 1
        )
        sin = np.sin(theta)
        scale = np.where(
            theta > 1e-8, theta / (2.0 * np.where(sin > 1e-12, sin, 1.0)), 0.5
        )  # log map, steps << pi
        w[1:] = vee * scale[:, None] / dt
        w[0] = w[1]
    return np.stack([-w[:, 2], w[:, 0], w[:, 1]], axis=1)


def _log_tracker(position: np.ndarray, angles: np.ndarray, omega: np.ndarray) -> Tracker:
    return Tracker(position=to_log(position), angles=angles, angular_velocity=omega)


CLEARANCE_COLUMNS = ("min_clearance", "hand_enters_body")
"""Trial.extra columns of a simulated prosthetic trial: its minimum clearance (m) and 1.0 when
the hand entered the body (constant over the trial)."""


def motion_to_trial(
    arm: ArmModel, motion: Motion, subject: str = "", iteration: int = 0, session: int = SESSION
) -> Trial:
    """The :class:`Trial` (log world frame, log conventions; module docstring) of a simulated
    ``motion`` of the model ``arm``."""
    q, dt = motion.q, float(motion.t[1] - motion.t[0]) if motion.t.shape[0] > 1 else DT
    g = geometry(arm)
    placed = arm.placements(q, ("shoulder", "elbow", "hand", "c7", "acromion"))
    left = arm.subject is not None and arm.subject.side == "left"
    if left:  # the right arm's motion; logged, then mirrored into the left-arm convention
        m = np.diag([1.0, 1.0, -1.0])
        placed = {f: (p * (1.0, 1.0, -1.0), m @ r @ m) for f, (p, r) in placed.items()}
    frames = {f: p for f, (p, _) in placed.items()}
    rots = {f: r for f, (_, r) in placed.items()}
    sh, el, hd = frames["shoulder"], frames["elbow"], frames["hand"]
    trunk_angles = np.stack([q[:, g.trunk[1]], q[:, g.trunk[2]], -q[:, g.trunk[0]]], axis=1)
    trunk_omega = _angular_velocity(rots["c7"], dt)
    ua_dir = el - sh
    trackers = {
        "upper_arm": _log_tracker(
            sh + UPPER_ARM_TRACKER * ua_dir,
            _segment_angles(ua_dir, rots["elbow"]),
            _angular_velocity(rots["elbow"], dt),
        ),
        "acromion": _log_tracker(frames["acromion"], trunk_angles, trunk_omega),
        "c7": _log_tracker(frames["c7"], trunk_angles, trunk_omega),
    }
    prosthetic = motion.modality != "AB"
    if not prosthetic:
        trackers["forearm"] = _log_tracker(
            0.5 * (el + hd), _segment_angles(hd - el, rots["hand"], math.pi), _angular_velocity(rots["hand"], dt)
        )
    rh = rots["hand"]  # roll-pitch-yaw of R = Rz(yaw) Ry(pitch) Rx(roll), as pinocchio.rpy
    orient = np.stack(
        [
            np.arctan2(rh[:, 2, 1], rh[:, 2, 2]),
            np.arctan2(-rh[:, 2, 0], np.hypot(rh[:, 0, 0], rh[:, 1, 0])),
            np.arctan2(rh[:, 1, 0], rh[:, 0, 0]),
        ],
        axis=1,
    ) % (2 * math.pi)
    q_e = q[:, g.elbow]
    enable = None
    if prosthetic:
        state = np.asarray(motion.enable, dtype=bool)
        enable = np.concatenate([[state[0]], state[:-1]])  # logged one step late
    # Per-trial clearance figures (with_clearance), as constant columns so they survive the log.
    extra = {k: np.full(q.shape[0], float(motion.info[k])) for k in CLEARANCE_COLUMNS if k in motion.info}
    extra[SIMULATED] = np.ones(q.shape[0])  # the marker that keeps it from the reconstruction
    trial = Trial(
        extra=extra,
        modality=motion.modality,
        target=motion.target_name,
        t=np.asarray(motion.t, dtype=float).copy(),
        hand=to_log(hd),
        hand_orientation=orient,
        trackers=trackers,
        elbow_angle=-q_e if prosthetic else None,
        elbow_velocity=-np.gradient(q_e, dt) if prosthetic else None,
        emg=None if motion.emg is None else np.asarray(motion.emg, dtype=float),
        enable=enable,
        subject=subject,
        session=session,
        iteration=iteration,
    )
    return trial.mirrored(z0=LOG_ORIGIN[2]) if left else trial


# --- running ---------------------------------------------------------------------------------


@dataclass
class _SubjectSetup:
    """Per subject: models (human elbow for AB, the prosthesis otherwise) and interface objects."""

    subject: Subject
    ab: ArmModel
    prosthetic: ArmModel
    interfaces: dict
    user: object = None

    @classmethod
    def build(
        cls, subject: Subject, prosthesis: Prosthesis, modalities: Sequence[str], dt: float, user=None
    ) -> _SubjectSetup:
        return cls(
            subject,
            ArmModel.from_subject(_ab_subject(subject), HUMAN_ELBOW),
            ArmModel.from_subject(subject, prosthesis),
            cls.build_interfaces(subject, prosthesis, modalities, dt),
            user,
        )

    @staticmethod
    def build_interfaces(subject: Subject, prosthesis: Prosthesis, modalities: Sequence[str], dt: float) -> dict:
        """The interface object of each prosthetic modality in ``modalities``."""
        if not any(m != "AB" for m in modalities):
            return {}
        from toolkit.synergy import interfaces

        makers = {
            "TS": interfaces.TaskSpaceSynergy,
            "JS": interfaces.JointSpaceSynergy,
            "EP": interfaces.EMGProportional,
        }
        return {m: makers[m](subject, prosthesis, dt) for m in modalities if m != "AB"}


def _ab_subject(subject: Subject) -> Subject:
    """The subject with ``side`` the arm of the AB trials (the sound arm of a case study)."""
    side = subject.trial_side("AB")
    return subject if side == subject.side else dataclasses.replace(subject, side=side)


def reach(
    setup: _SubjectSetup, modality: str, target_name: str, rng: np.random.Generator | None, dt: float = DT
) -> Motion:
    """One simulated reach of ``setup.subject`` under ``modality`` to ``target_name``."""
    if modality == "AB":
        target = target_position(_ab_subject(setup.subject), target_name)
        return able_bodied_reach(setup.ab, target, target_name, rng, dt=dt, user=setup.user)
    target = target_position(setup.subject, target_name)
    fn = {"TS": ts_reach, "JS": js_reach, "EP": ep_reach}[modality]
    return with_clearance(setup.prosthetic,
                          fn(setup.prosthetic, setup.interfaces[modality], target, target_name, rng, dt=dt,
                             user=setup.user))


def with_clearance(arm: ArmModel, motion: Motion) -> Motion:
    """``motion`` with ``info["min_clearance"]`` (m, smallest distance of the prosthesis from the
    rest of the body over the reach, ``ArmModel.min_clearance``; < 0: they overlap),
    ``info["clearance_pair"]`` and ``info["hand_enters_body"]`` (the hand's own geometry inside
    the body at some sample)."""
    _, c = arm.min_clearance(motion.q)
    motion.info.update(min_clearance=c.distance, clearance_pair=c.pair, hand_enters_body=c.hand_enters_body)
    return motion


def resolve_model(model):
    """The :class:`planners.population.PopulationModel` meant by ``model``: ``"default"`` (the
    shipped one), a path to a model JSON, a model, or ``None`` (idealised users, no model)."""
    from planners.population import PopulationModel, default_model

    if model is None or isinstance(model, PopulationModel):
        return model
    if isinstance(model, str) and model == "default":
        return default_model()
    if isinstance(model, (str, os.PathLike)):
        return PopulationModel.load(model)
    raise PlannerError(f"model: expected 'default', a model JSON path, a PopulationModel or None, got {model!r}")


def default_prosthesis(model) -> Prosthesis:
    """The elbow simulated by default: the platform's (``VRPROEP_ELBOW``, 0..145 deg, the range
    the recorded people and :mod:`toolkit.recordings.replay` used) for calibrated users, so that their logs
    replay as recorded ones do; the paper's (``PAPER_ELBOW``, 5..140 deg, 3 rad/s) for the
    idealised users (``model`` None)."""
    return PAPER_ELBOW if model is None else VRPROEP_ELBOW


def population_subjects(model, n: int, seed: int = 0) -> tuple[list[Subject], list]:
    """``n`` virtual subjects drawn from the population ``model`` (:func:`resolve_model`):
    anthropometrics and behaviour (:meth:`planners.population.PopulationModel.sample`), named
    ``SIM1..SIMn``, seeded from ``seed`` as :func:`run_experiment` does."""
    population = resolve_model(model)
    if population is None:
        raise PlannerError("population: sampling virtual subjects needs a population model, got None")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PlannerError(f"population: expected an integer >= 1, got {n!r}")
    drawn = population.sample(int(n), np.random.default_rng([int(seed), 0xC0FFEE]))
    return [s for s, _ in drawn], [u for _, u in drawn]


def simulate_reach(subject: Subject, modality: str, target_name: str, prosthesis: Prosthesis | None = None,
                   seed: int | None = None, dt: float = DT, model="default") -> tuple[ArmModel, Motion]:
    """One simulated reach, and the model it was planned on (the human elbow for AB); ``model``
    and ``prosthesis`` as for :func:`run_experiment` (the population-mean user of the model)."""
    modalities = parse_modalities(modality)
    if len(modalities) != 1:
        raise PlannerError(f"modality: expected exactly one of ab, ts, js, ep, got {modality!r}")
    (modality,) = modalities
    if not isinstance(subject, Subject):
        raise PlannerError(f"subject: expected a toolkit Subject, got {type(subject).__name__}")
    population = resolve_model(model)
    user = population.user() if population is not None else None
    prosthesis = default_prosthesis(population) if prosthesis is None else prosthesis
    setup = _SubjectSetup.build(subject, prosthesis, (modality,), dt, user)
    rng = np.random.default_rng(seed) if seed is not None else None
    motion = reach(setup, modality, target_name, rng, dt=dt)
    return (setup.ab if modality == "AB" else setup.prosthetic), motion


@dataclass(frozen=True)
class TrialSummary:
    """The figures of one simulated trial that :func:`summary_table` reports (m, s)."""

    modality: str
    target: str
    completion_time: float
    terminal_error: float
    """Distance of the final hand position from the simulated target."""
    c7_displacement: float
    min_clearance: float | None
    """Smallest clearance of the prosthesis from the body (prosthetic trials), else ``None``."""
    hand_enters_body: bool | None


def summary_row(trial: Trial, subject: Subject) -> TrialSummary:
    """:class:`TrialSummary` of ``trial``, one reach of ``subject``."""
    from toolkit.analysis import metrics

    goal = to_log(target_position(_ab_subject(subject) if trial.modality == "AB" else subject, trial.target))
    clear, inside = None, None
    if all(c in trial.extra for c in CLEARANCE_COLUMNS):
        clear, inside = float(trial.extra["min_clearance"][0]), bool(trial.extra["hand_enters_body"][0])
    return TrialSummary(trial.modality, trial.target, metrics.completion_time(trial.t),
                        metrics.terminal_error(trial.hand[-1], goal), metrics.displacement(trial.c7), clear, inside)


@dataclass(frozen=True)
class TrialLog:
    """A simulated trial as ``synergy simulate`` writes it: its place in the VRProEP layout, the
    log's text and its :class:`TrialSummary`."""

    subject: str
    modality: str
    session: int
    iteration: int
    text: str
    summary: TrialSummary


def trial_log(trial: Trial, subjects: Mapping[str, Subject]) -> TrialLog:
    """``trial``'s :class:`TrialLog` (``subjects``: the run's subjects by name). A ``measure`` of
    :func:`run_experiment`: the log is formatted where the reach ran (most of a log write's cost,
    :func:`toolkit.recordings.vrproep.format_trial`), and only its text comes back."""
    from toolkit.recordings.vrproep import format_trial

    return TrialLog(trial.subject, trial.modality, trial.session, trial.iteration, format_trial(trial),
                    summary_row(trial, subjects[trial.subject]))


def summary_table(rows: Sequence[TrialSummary]) -> str:
    """Per modality and target (in the order the rows first name them): the median completion
    time, the mean terminal error against the simulated target, the mean C7 displacement, and for
    prosthetic trials the smallest clearance of the prosthesis from the body and how many trials
    had the hand enter it, as a text table. ``rows``: :func:`summary_row` of each trial."""
    lines = [f"{'modality':<9}{'target':<7}{'n':>4}{'t_f median (s)':>16}{'terminal error (mm)':>21}"
             f"{'C7 displacement (mm)':>22}{'min clearance (mm)':>20}{'hand in body':>14}"]
    modalities = list(dict.fromkeys(r.modality for r in rows))
    targets = list(dict.fromkeys(r.target for r in rows))
    for modality in modalities:
        for name in targets:
            group = [r for r in rows if r.modality == modality and r.target == name]
            if not group:
                continue
            tf = np.median([r.completion_time for r in group])
            err = np.mean([r.terminal_error for r in group])
            c7 = np.mean([r.c7_displacement for r in group])
            row = f"{modality:<9}{name:<7}{len(group):>4}{tf:>16.2f}{err * 1e3:>21.1f}{c7 * 1e3:>22.1f}"
            if all(r.min_clearance is not None for r in group):
                clear = min(r.min_clearance for r in group)
                inside = sum(bool(r.hand_enters_body) for r in group)
                row += f"{clear * 1e3:>20.1f}{inside:>14d}"
            else:
                row += f"{'-':>20}{'-':>14}"
            lines.append(row)
    return "\n".join(lines)


def _seed_for(seed: int, subject: int, modality: str, target: str, iteration: int) -> np.random.Generator:
    """Independent generator per reach, identical however the work is split across processes."""
    return np.random.default_rng(
        [seed, subject, MODALITIES.index(modality), TARGETS.index(target), iteration]
    )


_WORKER = threading.local()
"""Per worker thread: the last task's (subject, prosthesis, dt, user) and its :class:`_SubjectSetup`."""


def _worker_setup(subject: Subject, prosthesis: Prosthesis, modality: str, dt: float, user) -> _SubjectSetup:
    """The setup of this worker's previous task when it was for the same subject, elbow, ``dt``
    and user (tasks come in subject order), else a new one. Safe because a reach carries no state
    from one to the next on a setup (tests/test_reach_history.py); one per thread, as a setup's
    models are not shareable between threads."""
    key = (subject, prosthesis, float(dt), user)
    last = getattr(_WORKER, "last", None)
    if last is not None and last[0] == key:
        setup = last[1]
    else:
        setup = _SubjectSetup.build(subject, prosthesis, (), dt, user)
        _WORKER.last = (key, setup)
    if modality != "AB" and modality not in setup.interfaces:
        setup.interfaces.update(_SubjectSetup.build_interfaces(subject, prosthesis, (modality,), dt))
    return setup


ITERATIONS_PER_TASK = 30
"""Reaches per task at most: a task is one subject, modality and target, so a run of few of
them still spreads over the workers, and what a task sends back stays small (a sink's memory).
The paper's 30 per target stay one task: a task's dispatch costs about 0.6 ms, which smaller
tasks would add to the full protocol."""


def _run_block(args) -> list[Trial]:
    """One task: the reaches ``first..last`` of ``iterations`` of one subject, modality and target
    (their trials, or ``measure`` of each)."""
    i, subject, prosthesis, targets, modality, name, first, last, iterations, seed, dt, user, measure = args
    setup = _worker_setup(subject, prosthesis, modality, dt, user)
    arm = setup.ab if modality == "AB" else setup.prosthetic
    out = []
    for it in range(first, last + 1):
        motion = reach(setup, modality, name, _seed_for(seed, i, modality, name, it), dt)
        # Trials of one subject and modality are numbered as the platform did: i_1..i_n
        # running over targets.
        number = targets.index(name) * iterations + it
        trial = motion_to_trial(arm, motion, subject.name, number)
        out.append(trial if measure is None else measure(trial))
    return out


def _check_inputs(subjects, targets, modalities, iterations, prosthesis):
    if isinstance(subjects, Subject):
        subjects = [subjects]
    if isinstance(subjects, (str, bytes)) or not hasattr(subjects, "__iter__"):
        raise PlannerError(f"subjects: expected one or more toolkit Subjects, got {type(subjects).__name__}")
    subjects = list(subjects)
    if not subjects or not all(isinstance(s, Subject) for s in subjects):
        raise PlannerError("subjects: expected one or more toolkit Subjects")
    names = [s.name for s in subjects]
    if len(set(names)) != len(names):
        raise PlannerError(f"subjects: names must be unique (they name the output folders), got {names}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise PlannerError(f"iterations: expected an integer >= 1, got {iterations!r}")
    if not isinstance(prosthesis, Prosthesis):
        raise PlannerError(f"prosthesis: expected a toolkit Prosthesis, got {type(prosthesis).__name__}")
    targets, modalities = parse_targets(targets), parse_modalities(modalities)
    for s in subjects:  # fail before any work on a target no modality can reach
        arm = ArmModel.from_subject(s, prosthesis)
        for name in targets:
            check_reachable(arm, target_position(s, name), name)
    return subjects, targets, modalities, int(iterations)


def run_experiment(
    subjects,
    targets="all",
    modalities="all",
    iterations: int = 30,
    seed: int = 0,
    prosthesis: Prosthesis | None = None,
    processes: int = 1,
    dt: float = DT,
    model="default",
    users=None,
    executor: Executor | None = None,
    measure: Callable[[Trial], object] | None = None,
    sink: Callable[[list], None] | None = None,
) -> list | None:
    """Simulate the protocol: every subject reaches every target ``iterations`` times under each
    modality. ``subjects`` is a Subject, a sequence of them, or a count of subjects to sample
    (seeded from ``seed``: from the population ``model``, anthropometrics and behaviour, or
    :func:`sample_subjects` without a model). Returns trials in subject, modality, target,
    iteration order, numbered ``i_1..`` per subject and modality (targets in blocks of
    ``iterations``). ``seed``: an integer >= 0; every reach draws from its own generator seeded
    by (seed, subject, modality, target, iteration).

    ``model`` (:func:`resolve_model`): the calibrated virtual users (:mod:`planners.calibrate`),
    by default the shipped population model fitted on the shared S1-S3 logs; given Subjects
    behave as its population-mean user unless ``users`` (one
    :class:`~planners.population.UserParameters` per subject) says otherwise. ``None``: the
    idealised users of :mod:`planners.reach` and :mod:`planners.users`. ``prosthesis`` (default
    :func:`default_prosthesis`): the elbow of the prosthetic modalities.

    The work is split into tasks of one subject, modality and target, up to
    :data:`ITERATIONS_PER_TASK` reaches each (a worker reuses one subject's models and interfaces
    across its tasks), run on ``executor`` (any
    ``concurrent.futures.Executor``: a Dask ``distributed`` client's ``get_executor()`` for a
    cluster, a Ray pool...) or, by default, a local pool of ``processes`` processes (1: in this
    process). The trials are identical, to the last bit, whatever runs them. On Ctrl-C the local
    pool's workers are terminated and the waiting tasks cancelled.

    ``measure``: a picklable function of one :class:`Trial`, called where its reach ran (a worker
    process, a cluster node); its results come back, in the same order, instead of the trials.
    For sweeps of 10^5-10^6 reaches, whose trials (60-80 KB each, pickled) would not fit in the
    caller's memory, e.g. ``toolkit.analysis.trial_metrics.trial_metrics``.

    ``sink``: a function called in this process with each task's trials (or measures), in the
    order the tasks finish, which is not the return order; they are not kept after it, and
    ``None`` is returned. ``synergy simulate`` writes each task's logs this way, so its memory
    does not grow with the number of trials."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PlannerError(f"seed: expected an integer >= 0, got {seed!r}")
    population = resolve_model(model)
    prosthesis = default_prosthesis(population) if prosthesis is None else prosthesis
    if isinstance(subjects, (int, np.integer)) and not isinstance(subjects, bool):
        if population is not None and users is None:
            subjects, users = population_subjects(population, int(subjects), seed)
        else:
            subjects = sample_subjects(int(subjects), np.random.default_rng([int(seed), 0xC0FFEE]))
    subjects, targets, modalities, iterations = _check_inputs(
        subjects, targets, modalities, iterations, prosthesis
    )
    if users is None:
        users = [population.user() if population is not None else None] * len(subjects)
    users = list(users)
    if len(users) != len(subjects):
        raise PlannerError(f"users: {len(users)} user parameter sets for {len(subjects)} subjects")
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise PlannerError(f"processes: expected an integer >= 1, got {processes!r}")
    if executor is not None and not isinstance(executor, Executor):
        raise PlannerError(f"executor: expected a concurrent.futures.Executor, got {type(executor).__name__}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= 0.1):
        raise PlannerError(f"dt: {dt!r} s is outside the accepted range (0, 0.1] s")
    if measure is not None and not callable(measure):
        raise PlannerError(f"measure: expected a function of one Trial, got {type(measure).__name__}")
    if sink is not None and not callable(sink):
        raise PlannerError(f"sink: expected a function of a list of trials, got {type(sink).__name__}")
    jobs = [(i, s, prosthesis, targets, m, name, first, min(first + ITERATIONS_PER_TASK - 1, iterations), iterations,
             int(seed), float(dt), u, measure)
            for i, (s, u) in enumerate(zip(subjects, users, strict=True)) for m in modalities for name in targets
            for first in range(1, iterations + 1, ITERATIONS_PER_TASK)]
    workers = min(processes, os.cpu_count() or 1) if executor is None else None
    if sink is not None:
        map_tasks(_run_block, jobs, executor=executor, chunksize=1, workers=workers,
                  on_result=lambda _, block: sink(block), keep=False)
        return None
    results = map_tasks(_run_block, jobs, executor=executor, chunksize=1, workers=workers)
    return [t for r in results for t in r]

"""The simulated experiment: subjects x modalities x targets x iterations, as VRProEP-like trials.

:func:`run_experiment` runs the protocol: every subject (given, or drawn by
:mod:`planners.subjects`) reaches every target under each modality, the AB reach of
:mod:`planners.reach` and the prosthesis users of :mod:`planners.ts_user`,
:mod:`planners.js_user` and :mod:`planners.ep_user`, each reach seeded on its own, the work split
into tasks for a local pool or any ``concurrent.futures.Executor``; :func:`simulate_reach` runs one.
The trials come in the log frame of the recorded data (:mod:`planners.log_frame`).
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import cast

import numpy as np

from planners.ep_user import ep_reach
from planners.js_user import js_reach
from planners.log_frame import motion_to_trial
from planners.population import PopulationModel
from planners.reach import DT, Motion, able_bodied_reach, check_reachable
from planners.subjects import ab_subject, population_subjects, resolve_model, sample_subjects
from planners.targets import parse_targets, target_position
from planners.ts_user import ts_reach
from planners.user_parameters import UserParameters
from toolkit.arm.girdle import LITERATURE
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW, PAPER_ELBOW, VRPROEP_ELBOW, Prosthesis
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial import Trial
from toolkit.runtime.executor import map_tasks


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


@dataclass
class _SubjectSetup:
    """Per subject: models (human elbow for AB, the prosthesis otherwise; the shoulder girdle
    coupled as ``user.girdle`` says) and interface objects."""

    subject: Subject
    ab: ArmModel
    prosthetic: ArmModel
    interfaces: dict
    user: UserParameters | None = None

    @classmethod
    def build(
        cls, subject: Subject, prosthesis: Prosthesis, modalities: Sequence[str], dt: float,
        user: UserParameters | None = None,
    ) -> _SubjectSetup:
        # The user's own girdle (a subject's fit, the population's median or the literature's:
        # its source says which); the idealised users take the literature's.
        girdle = user.girdle if user is not None and user.girdle is not None else LITERATURE
        return cls(
            subject,
            ArmModel.from_subject(ab_subject(subject), HUMAN_ELBOW, girdle=girdle),
            ArmModel.from_subject(subject, prosthesis, girdle=girdle),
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


def reach(
    setup: _SubjectSetup, modality: str, target_name: str, rng: np.random.Generator | None, dt: float = DT
) -> Motion:
    """One simulated reach of ``setup.subject`` under ``modality`` to ``target_name``."""
    if modality == "AB":
        target = target_position(ab_subject(setup.subject), target_name)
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


def default_prosthesis(model: PopulationModel | None) -> Prosthesis:
    """The elbow simulated by default: the platform's (``VRPROEP_ELBOW``, 0..145 deg, the range
    the recorded people and :mod:`toolkit.recordings.replay` used) for calibrated users, so that their logs
    replay as recorded ones do; the paper's (``PAPER_ELBOW``, 5..140 deg, 3 rad/s) for the
    idealised users (``model`` None)."""
    return PAPER_ELBOW if model is None else VRPROEP_ELBOW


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
    :func:`planners.subjects.sample_subjects` without a model). Returns trials in subject, modality, target,
    iteration order, numbered ``i_1..`` per subject and modality (targets in blocks of
    ``iterations``). ``seed``: an integer >= 0; every reach draws from its own generator seeded
    by (seed, subject, modality, target, iteration).

    ``model`` (:func:`planners.subjects.resolve_model`): the calibrated virtual users (:mod:`planners.calibrate`),
    by default the shipped population model fitted on the shared S1-S9 logs; given Subjects
    behave as its population-mean user unless ``users`` (one
    :class:`~planners.user_parameters.UserParameters` per subject) says otherwise. ``None``: the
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
                  on_result=lambda _, block: sink(cast(list, block)), keep=False)
        return None
    results = map_tasks(_run_block, jobs, executor=executor, chunksize=1, workers=workers)
    assert results is not None  # (keep=True: the list of the tasks' results)
    return [t for r in results for t in r]

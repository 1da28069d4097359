"""A simulated reach depends only on (subject, modality, target, iteration, seed): not on what was
simulated before on the same models and interfaces (Python API users call ``reach`` repeatedly
on one setup, and ``run_experiment`` reuses one setup per subject and worker)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.experiment import _seed_for, _SubjectSetup, default_prosthesis, reach
from planners.log_frame import motion_to_trial
from planners.reach import DT
from planners.subjects import resolve_model
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import Subject

MODALITIES = ("AB", "TS", "JS", "EP")
SUBJECT = Subject.from_height(1.75, sex="male", name="H")
TASKS = [(m, t, it) for m in MODALITIES for t in ("close", "far", "high") for it in (1, 2)]


def _fields(setup: _SubjectSetup, task) -> dict:
    """Everything a reach produces: the motion (joint path, EMG, enable, info) and its trial."""
    modality, target, it = task
    motion = reach(setup, modality, target, _seed_for(0, 0, modality, target, it))
    trial = motion_to_trial(setup.ab if modality == "AB" else setup.prosthetic, motion, "H", it)
    out = {"q": motion.q, "t": motion.t, "hand": trial.hand, "emg": motion.emg, "enable": motion.enable,
           "switch_on": np.asarray(motion.switch_on)}
    out.update({f"info.{k}": v for k, v in motion.info.items()})
    return out


def _equal(x, y) -> bool:
    """Bit-equal values (NaN equal to NaN), through tuples, lists and dicts."""
    if isinstance(x, dict) or isinstance(y, dict):
        return isinstance(x, dict) and isinstance(y, dict) and x.keys() == y.keys() and all(
            _equal(x[k], y[k]) for k in x)
    if isinstance(x, (tuple, list)) or isinstance(y, (tuple, list)):
        return type(x) is type(y) and len(x) == len(y) and all(_equal(a, b) for a, b in zip(x, y, strict=True))
    if x is None or y is None or isinstance(x, str) or isinstance(y, str):
        return x == y
    a, b = np.asarray(x), np.asarray(y)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _same(a: dict, b: dict) -> list[str]:
    """Keys whose values differ in any bit."""
    return sorted(k for k in a.keys() | b.keys() if not _equal(a.get(k), b.get(k)))


@pytest.fixture(scope="module", params=[None, "default"], ids=["idealised", "calibrated"])
def world(request):
    population = resolve_model(request.param)
    user = population.user() if population is not None else None
    prosthesis = default_prosthesis(population)

    def build():
        return _SubjectSetup.build(SUBJECT, prosthesis, MODALITIES, DT, user)

    fresh = {task: _fields(build(), task) for task in TASKS}  # each on a setup of its own
    return build, fresh


@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(order=st.permutations(TASKS))
def test_reach_is_the_same_whatever_ran_before_on_the_setup(world, order):
    build, fresh = world
    setup = build()
    for task in order[:8]:
        assert _same(_fields(setup, task), fresh[task]) == [], task
    # and the first reach again, after the others
    assert _same(_fields(setup, order[0]), fresh[order[0]]) == [], order[0]


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1))
def test_clearance_depends_on_the_configuration_alone(seed):
    """Coal's GJK started from the previous query's direction gave ~1e-8 m differences for
    penetrating pairs; the distances at q must not depend on what was queried before."""
    rng = np.random.default_rng(seed)
    arm = ArmModel.from_subject(SUBJECT, PAPER_ELBOW)
    lo, hi = arm.lower, arm.upper
    qs = rng.uniform(lo, hi, (6, arm.nq))
    first = [arm.clearance(q) for q in qs]
    path = rng.uniform(lo, hi, (40, arm.nq))
    before = arm.min_clearance(path)
    again = [arm.clearance(q) for q in qs[::-1]][::-1]
    for a, b in zip(first, again, strict=True):
        assert _equal((a.distance, a.hand_distance, a.prosthetic, a.body, a.point_prosthetic),
                      (b.distance, b.hand_distance, b.prosthetic, b.body, b.point_prosthetic))
    fresh = ArmModel.from_subject(SUBJECT, PAPER_ELBOW)
    i, c = fresh.min_clearance(path)
    assert _equal((i, c.distance, c.hand_distance), (before[0], before[1].distance, before[1].hand_distance))


def test_run_experiment_reusing_a_setup_matches_a_new_setup_per_reach():
    from planners.experiment import run_experiment

    population = resolve_model("default")
    targets, modalities = ("close", "high"), ("JS", "EP", "TS")
    trials = run_experiment(SUBJECT, ",".join(targets), ",".join(modalities), 2, seed=3)
    k = 0
    for m in modalities:
        for t in targets:
            for it in (1, 2):
                setup = _SubjectSetup.build(SUBJECT, default_prosthesis(population), (m,), DT, population.user())
                motion = reach(setup, m, t, _seed_for(3, 0, m, t, it))
                assert _equal(trials[k].hand, motion_to_trial(setup.prosthetic, motion).hand)
                assert _equal(trials[k].extra, motion_to_trial(setup.prosthetic, motion).extra), (m, t, it)
                k += 1
    assert k == len(trials)

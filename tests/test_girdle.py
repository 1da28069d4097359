"""The shoulder girdle: the joints and their coupling (toolkit.arm.girdle, JointTable), the planners
following it (planners.reach), and its per-subject fit to the recordings (planners.girdle)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planners.girdle import MIN_TRIALS, fit_girdle, measure, population_coupling, population_entry
from planners.reach import able_bodied_reach, dls_step
from planners.targets import target_position
from tests.conftest import DATA, require_shared
from toolkit.arm.girdle import (
    BLEND,
    FIXED,
    GIRDLE_LIMITS,
    LITERATURE,
    ONSET,
    GirdleCoupling,
    glenohumeral_elevation,
    ramp,
)
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW
from toolkit.arm.subject import Subject
from toolkit.errors import ModelError, PlannerError
from toolkit.recordings.vrproep import read_trials

S1_DIR = DATA / "vrproep" / "Raw" / "S1"


def _s1_trials():
    return read_trials(sorted(S1_DIR.glob("Data/*/Motion/session_3/*.csv")))


def _shared_subject(name: str):
    raw = require_shared("data", "vrproep", "Raw", name)
    trials = read_trials(sorted(raw.glob("Data/*/Motion/session_3/i_*.csv")))
    trials = [t for t in trials if not isinstance(t, Exception)]
    return Subject.from_vrproep(raw / "userInfo.json"), trials


def _trunk_relative(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Acromion relative to C7 in the trunk's axes (the C7 frame's), (N, 3) m."""
    pl = arm.placements(q, ("c7", "acromion"))
    (c, rc), (a, _) = pl["c7"], pl["acromion"]
    return np.einsum("nji,nj->ni", rc, a - c)


def test_ramp_is_continuous_with_its_slope():
    for x in (ONSET, ONSET + BLEND):
        lo, hi = ramp(x - 1e-9), ramp(x + 1e-9)
        assert abs(lo[0] - hi[0]) < 1e-8 and abs(lo[1] - hi[1]) < 1e-6
    assert ramp(ONSET - 0.1) == (0.0, 0.0)
    assert ramp(ONSET + BLEND + 0.3)[1] == 1.0


def test_elevation_is_the_upper_arms_angle_from_the_girdles_down_axis():
    arm = ArmModel.from_subject()
    rng = np.random.default_rng(5)
    _, _, ia, i_f = arm.girdle_q
    for _ in range(20):
        q = arm.random_q(rng)
        arm.update(q)
        u = arm.rotation("shoulder").T @ (arm.position("elbow") - arm.position("shoulder"))
        e, de_a, de_f = glenohumeral_elevation(q[ia], q[i_f])
        assert e == pytest.approx(math.acos(-u[1] / np.linalg.norm(u)), abs=1e-9)
        h = 1e-6
        for i, d in ((ia, de_a), (i_f, de_f)):
            qq = q.copy()
            qq[i] += h
            assert d == pytest.approx((glenohumeral_elevation(qq[ia], qq[i_f])[0] - e) / h, abs=1e-4)


def test_coupled_girdle_stays_within_its_limits():
    arm = ArmModel.from_subject(girdle=GirdleCoupling(-0.5, 0.25, "extreme"))
    ip, ie, _, _ = arm.girdle_q
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = arm.couple_girdle(arm.random_q(rng))
        assert arm.within_limits(q)
        assert GIRDLE_LIMITS["girdle_protraction"][0] <= q[ip] <= GIRDLE_LIMITS["girdle_protraction"][1]
    # the arm overhead drives both to their stops, no further
    q = arm.neutral()
    q[arm.idx_q("shoulder_flexion")] = math.radians(175)
    arm.couple_girdle(q)
    assert q[ip] == GIRDLE_LIMITS["girdle_protraction"][0]
    assert q[ie] == pytest.approx(0.25 * ramp(math.radians(175))[0])
    for bad in (0.6, math.nan, True):
        with pytest.raises(ModelError, match="girdle coupling protraction"):
            GirdleCoupling(bad, 0.1)
    with pytest.raises(ModelError, match="girdle coupling elevation"):
        GirdleCoupling(0.1, -0.1)


def test_girdle_moves_the_shoulder_and_acromion_not_c7():
    arm = ArmModel.from_subject()
    q = arm.neutral()
    before = {f: arm.frame_position(q, f) for f in ("shoulder", "acromion", "c7")}
    q[arm.idx_q("girdle_protraction")] = math.radians(15)
    q[arm.idx_q("girdle_elevation")] = math.radians(10)
    after = {f: arm.frame_position(q, f) for f in before}
    np.testing.assert_array_equal(after["c7"], before["c7"])
    for f in ("shoulder", "acromion"):
        assert after[f][0] - before[f][0] > 0.04  # forwards
        assert after[f][1] - before[f][1] > 0.02  # up
    # the shoulder's reference Jacobian has no girdle columns: {R} moves with the girdle
    j = arm.frame_jacobian(q, "hand", "shoulder")
    np.testing.assert_allclose(j[:, arm.idx_q("girdle")], 0.0, atol=1e-12)


def test_planner_steps_follow_the_coupling_and_fixed_holds_still():
    for cpl in (LITERATURE, FIXED):
        arm = ArmModel.from_subject(girdle=cpl)
        ip, ie, _, _ = arm.girdle_q
        q = arm.neutral()
        q[arm.idx_q("shoulder_flexion")] = math.radians(80)
        arm.couple_girdle(q)
        arm.update(q)
        jac = arm.jacobian("hand")[:3]
        nxt = dls_step(arm, q, jac, np.array([0.0, 0.3, 0.0]), np.ones(arm.nq), advance=True)
        p, e, _ = arm.girdle_angles(nxt)
        assert (nxt[ip], nxt[ie]) == pytest.approx((p, e), abs=1e-12)
        if cpl is FIXED:
            assert nxt[ip] == nxt[ie] == 0.0
        else:
            assert nxt[ie] > q[ie]  # the arm rose, so did the girdle


@pytest.mark.parametrize("target", ["far", "high"])
def test_reach_keeps_every_joint_within_limits_and_reaches(target):
    s = Subject.from_vrproep(S1_DIR / "userInfo.json")
    arm = ArmModel.from_subject(s, HUMAN_ELBOW, girdle=GirdleCoupling(0.3, 0.25, "test"))
    m = able_bodied_reach(arm, target_position(s, target), target, rng=np.random.default_rng(1))
    assert all(arm.within_limits(q) for q in m.q)
    g = m.q[:, arm.idx_q("girdle")]
    assert np.abs(g[-1]).max() > math.radians(5)  # the arm rose past the onset: the girdle moved
    assert np.abs(np.diff(g, axis=0)).max() < 0.02  # smoothly (rad per sample at 90 Hz)


def test_far_with_the_girdle_needs_less_trunk_than_without():
    """On one subject (S7, whose fit protracts the shoulder), the idealised AB reach to Far moves
    C7 less with its fitted girdle than with the girdle fixed, and the acromion more."""
    subject, trials = _shared_subject("S7")
    fit = fit_girdle(trials, subject)
    assert fit.fitted and fit.coupling.protraction > 0.05, fit.line
    target = target_position(subject, "far")
    c7, acromion = {}, {}
    for name, cpl in (("fixed", FIXED), ("fitted", fit.coupling), ("literature", LITERATURE)):
        arm = ArmModel.from_subject(subject, HUMAN_ELBOW, girdle=cpl)
        m = able_bodied_reach(arm, target, "far")
        pl = arm.placements(m.q, ("c7", "acromion", "hand"))
        assert np.linalg.norm(pl["hand"][0][-1] - target) < 0.01
        c7[name] = float(np.linalg.norm(pl["c7"][0][-1] - pl["c7"][0][0]))
        acromion[name] = float(np.linalg.norm(np.diff(_trunk_relative(arm, m.q[[0, -1]]), axis=0)))
    assert c7["fitted"] < c7["fixed"] - 0.01, c7
    assert c7["literature"] < c7["fixed"] - 0.005, c7
    assert acromion["fixed"] < 1e-9 < 0.02 < acromion["fitted"], acromion


def test_acromion_moves_relative_to_c7_as_fitted():
    """The fit explains the recorded acromion-relative-to-C7 travel better than a fixed girdle,
    and a simulated reach moves the model's acromion relative to C7 by what the fitted coupling
    gives for the reach's arm elevation."""
    subject, trials = _shared_subject("S2")
    fit = fit_girdle(trials, subject)
    assert fit.fitted, fit.line
    assert fit.rms < 0.8 * fit.rms_fixed, fit.line
    arm = ArmModel.from_subject(subject, HUMAN_ELBOW, girdle=fit.coupling)
    fixed = ArmModel.from_subject(subject, HUMAN_ELBOW, girdle=FIXED)
    m = able_bodied_reach(arm, target_position(subject, "high"), "high")
    rel = _trunk_relative(arm, m.q)
    # the same postures with the girdle at zero: the acromion would not move relative to C7
    q0 = m.q.copy()
    q0[:, arm.idx_q("girdle")] = 0.0
    np.testing.assert_allclose(_trunk_relative(fixed, q0), rel[:1].repeat(len(q0), 0), atol=1e-12)
    # the girdle's angles at the end are the coupling's, and move the acromion up as recorded
    p, e, gh = arm.girdle_angles(m.q[-1])
    np.testing.assert_allclose(m.q[-1, arm.idx_q("girdle")], (p, e), atol=1e-9)
    assert gh > ONSET + BLEND
    rise = rel[-1, 1] - rel[0, 1]
    recorded = np.median([mm.d[1] for t in trials if t.target == "high" and t.modality != "AB"
                          if (mm := measure(t)) is not None])
    assert 0.02 < rise <= recorded + 0.01, (rise, recorded)


def test_a_subject_that_cannot_be_fitted_says_so():
    subject = Subject.from_vrproep(S1_DIR / "userInfo.json")
    trials = _s1_trials()
    fit = fit_girdle(trials, subject)  # 5 prosthetic trials, only 2 raise the arm past the onset
    assert not fit.fitted and fit.coupling is LITERATURE
    assert fit.line.startswith("S1: girdle not fitted (2 of 5 trials raise the arm past 40 deg; a fit needs 3)")
    assert "fallback: literature" in fit.line
    one = fit_girdle([t for t in trials if t.modality == "TS"][:1], subject)
    assert f"1 usable TS/JS/EP trial(s); a fit needs {MIN_TRIALS}" in one.line
    ab = fit_girdle([t for t in trials if t.modality == "AB"], subject)
    assert "no TS/JS/EP trials" in ab.line
    bare = [dataclasses.replace(t, trackers={k: v for k, v in t.trackers.items() if k != "acromion"}) for t in trials]
    no_acromion = fit_girdle(bare, subject)
    assert "none of its 5 TS/JS/EP trials has finite acromion, C7 and upper-arm tracker data" in no_acromion.line
    with pytest.raises(PlannerError, match="subject: expected a toolkit Subject"):
        fit_girdle(trials, "S1")


def test_population_entry_round_trips_and_falls_back_out_loud():
    fitted = dataclasses.replace(fit_girdle([], Subject.from_height(1.7, name="A")), fitted=True,
                                 coupling=GirdleCoupling(0.1, 0.2, "fit"))
    other = dataclasses.replace(fitted, subject="B", coupling=GirdleCoupling(0.3, 0.1, "fit"))
    failed = fit_girdle([], Subject.from_height(1.7, name="C"))
    entry = population_entry([fitted, other, failed])
    assert entry["fitted"] == ["A", "B"] and list(entry["fallbacks"]) == ["C"]
    cpl, line = population_coupling({"girdle": entry})
    assert (cpl.protraction, cpl.elevation) == pytest.approx((0.2, 0.15))
    assert line == "girdle: population median of 2 fitted subjects (A, B)"
    cpl, line = population_coupling({"girdle": entry}, subject="B")
    assert (cpl.protraction, cpl.elevation, line) == (0.3, 0.1, "girdle: fitted to B's recordings")
    cpl, line = population_coupling({"girdle": entry}, subject="C")  # fell back: the median
    assert (cpl.protraction, cpl.elevation) == pytest.approx((0.2, 0.15))
    cpl, line = population_coupling({})
    assert cpl is LITERATURE and "no 'girdle' entry; fallback: literature" in line
    cpl, line = population_coupling({"girdle": population_entry([failed])})
    assert cpl is LITERATURE and "no subject's girdle was fitted" in line
    with pytest.raises(PlannerError, match="population model 'girdle': girdle coupling protraction: 0.9"):
        population_coupling({"girdle": {"fitted": ["A"], "protraction": 0.9, "elevation": 0.1}})
    with pytest.raises(PlannerError, match="population model 'girdle': missing or malformed 'elevation'"):
        population_coupling({"girdle": {"fitted": ["A"], "protraction": 0.1}})
    with pytest.raises(PlannerError, match="population model 'girdle': expected an object"):
        population_coupling({"girdle": [1]})


def test_left_girdle_is_the_mirror_image():
    right = ArmModel.from_subject()
    left = ArmModel.from_subject(dataclasses.replace(right.subject, side="left"))
    q = right.neutral()
    q[right.idx_q("girdle")] = [0.3, 0.2]
    q[right.idx_q("shoulder")] = [0.2, 0.5, 0.9]
    for frame in ("shoulder", "acromion", "hand"):
        np.testing.assert_allclose(left.frame_position(q, frame), right.frame_position(q, frame) * [1, 1, -1],
                                   atol=1e-12)


ACROMION_RATE = 0.2
"""Fastest change (m/s) of the acromion-to-C7 distance a virtual user may show: the coupled girdle
moves the acromion by a gain of at most 0.25 times the shoulder's elevation rate over a 0.12 h
lever (at 3 rad/s, 0.17 m/s at 1.75 m); the girdle catching up at its speed limit showed
0.7 m/s (a 2-3 cm step within a few samples)."""


@pytest.mark.parametrize("model", ["default", None], ids=["calibrated", "idealised"])
@pytest.mark.parametrize("modality", ["TS", "JS", "EP"])
def test_users_move_the_acromion_smoothly_relative_to_c7(modality, model):
    """Every sample of the prosthesis users' reaches keeps the girdle at its coupling, so the
    acromion's distance from C7 changes at a physiological rate: no step when the corrective
    phase starts (their joint-space paths once left the girdle behind)."""
    from planners.experiment import simulate_reach

    subject = Subject.from_vrproep(S1_DIR / "userInfo.json")
    for target in ("mid", "far", "high"):
        arm, motion = simulate_reach(subject, modality, target, seed=1, model=model)
        pl = arm.placements(motion.q, ("acromion", "c7"))
        dist = np.linalg.norm(pl["acromion"][0] - pl["c7"][0], axis=1)
        rate = np.abs(np.diff(dist)) / np.diff(motion.t)
        assert rate.max() < ACROMION_RATE, (target, float(rate.max()))
        g = arm.idx_q("girdle")
        coupled = np.array([arm.girdle_angles(q)[:2] for q in motion.q])
        # the coupling, within the lag of a step (the idealised TS user overrides the solved shoulder rate)
        assert np.abs(motion.q[:, g] - coupled).max() < 0.02, target


def test_a_population_model_carries_and_checks_its_girdle(tmp_path):
    """The model file keeps the girdle entry, which gives a subject its own fit and others the
    median, and a bad entry is refused naming the field."""
    import json

    from planners.girdle import subset_entry
    from planners.population import CalibrationError, PopulationModel, default_model

    model = default_model()
    fits = [dataclasses.replace(fit_girdle([], Subject.from_height(1.7, name=n)), fitted=True,
                                coupling=GirdleCoupling(p, 0.25, "fit"))
            for n, p in (("A", -0.1), ("B", 0.1), ("C", 0.3))]
    model.girdle = population_entry(fits)
    again = PopulationModel.load(model.save(tmp_path / "m.json"))
    assert again.girdle == model.girdle
    assert again.girdle_coupling().protraction == pytest.approx(0.1)
    assert "population median of 3" in again.girdle_coupling().source
    assert again.girdle_coupling("C").protraction == 0.3
    assert again.user().girdle == again.user_girdle()
    assert subset_entry(again.girdle, ["A", "C"])["protraction"] == pytest.approx(0.1)
    assert subset_entry(again.girdle, ["A", "B"])["protraction"] == pytest.approx(0.0)
    data = json.loads((tmp_path / "m.json").read_text())
    for change, field in ((lambda g: g["subjects"]["C"].update(protraction=0.9), "girdle.subjects['C'].protraction"),
                          (lambda g: g.update(elevation="high"), "girdle.elevation"),
                          (lambda g: g.update(fitted=["A", "B"]), "girdle.subjects"),
                          (lambda g: g.update(fallbacks=[1]), "girdle.fallbacks")):
        bad = json.loads(json.dumps(data))
        change(bad["girdle"])
        with pytest.raises(CalibrationError, match=field.replace("[", r"\[").replace("]", r"\]")):
            PopulationModel.from_dict(bad, "m.json")
    del data["girdle"]
    assert PopulationModel.from_dict(data).girdle_coupling("C") is LITERATURE

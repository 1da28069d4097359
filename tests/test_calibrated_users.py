"""Virtual users calibrated on recorded people (planners.behaviour, the users' ``user=`` mode, the
shipped population model): they keep the fitted laws, their prosthesis has the fitted hinge, the
TS user feeds the platform's inputs so that its logs replay like recorded ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.behaviour import TAIL, Hinge, bounded_factor, plan_reach, tail_mean, tail_sd, trunk_flexion
from planners.calibrate import reach_geometry
from planners.experiment import run_experiment, simulate_reach
from planners.log_frame import motion_to_trial
from planners.population import default_model
from planners.subjects import population_subjects
from toolkit.analysis import metrics
from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.cli import main
from toolkit.recordings.replay import agreement, replay
from toolkit.recordings.subject_files import read_subject


@pytest.fixture(scope="module")
def user():
    return default_model().user()


def test_hinge_lags_a_step_by_the_fitted_delay(user):
    h = Hinge(user.hinge["hinge_wn"], user.hinge["hinge_zeta"], 1 / 90, 0.0)
    y = np.array([h.step(1.0) for _ in range(90)])
    assert np.all(np.diff(y) >= -1e-12) and y[-1] == pytest.approx(1.0, abs=1e-3)  # no overshoot
    # A first-order-like follower reaches 63 % of a step after its lag 2 zeta / wn.
    k63 = int(np.argmax(y >= 1 - math.exp(-1)))
    assert abs((k63 + 1) / 90 - user.hinge["hinge_delay_s"]) <= 1.5 / 90


def test_trunk_flexion_moves_c7_by_the_requested_distance():
    c0, radius = np.array([0.0, 0.55, 0.0]), 0.55
    c1 = np.array([radius * math.sin(0.1), radius * math.cos(0.1), 0.0])
    theta = trunk_flexion(c0, c1, 0.1, 0.08)
    moved = np.array([radius * math.sin(theta), radius * math.cos(theta), 0.0]) - c0
    assert np.linalg.norm(moved) == pytest.approx(0.08, rel=1e-9)


@pytest.mark.parametrize("modality", ["AB", "TS", "JS", "EP"])
def test_nominal_users_keep_the_fitted_completion_time_and_trunk_law(user, modality):
    for name in ("close", "high"):
        arm, motion = simulate_reach(DEFAULT_SUBJECT, modality, name, seed=None)
        trial = motion_to_trial(arm, motion)
        d, r = reach_geometry(DEFAULT_SUBJECT, name)
        # EP's contraction phase lasts what the sEMG takes, estimated beforehand: 0.2 s slack.
        slack = 0.2 if modality == "EP" else 2.5 / 90
        assert metrics.completion_time(trial.t) == pytest.approx(user.completion_time(modality, d), abs=slack)
        if modality == "AB":
            # Close and High are within the arm's reach: the trunk moves as the fitted law says
            # (the prosthetic users' corrective phase adds trunk motion of its own).
            assert metrics.displacement(trial.c7) == pytest.approx(user.c7(modality, r), rel=0.1, abs=0.003)


def test_plan_draws_the_fitted_spread(user):
    rng = np.random.default_rng(0)
    plans = [plan_reach(user, "TS", 0.4, 1.0, rng) for _ in range(2000)]
    totals, c7 = np.array([p.total for p in plans]), np.array([p.trunk_c7 for p in plans])
    law, sd = user.completion_time("TS", 0.4), user.get("TS", "timing_sd")
    low = user.modalities["TS"].get("timing_sd_low") or sd
    # The fitted log-normal spreads above and below the median (the RMS of a half is the whole's),
    # the draws within TAIL s.d. (none beyond the recordings' range).
    x = np.log(totals / law)
    assert np.sqrt(np.mean(x[x > 0] ** 2)) == pytest.approx(sd * tail_sd(), rel=0.1)
    assert np.sqrt(np.mean(x[x < 0] ** 2)) == pytest.approx(low * tail_sd(), rel=0.1)
    assert x.max() <= TAIL * sd + 1e-9 and x.min() >= -TAIL * low - 1e-9
    assert np.median(totals) == pytest.approx(law, rel=0.03)
    # C7: the law is the cells' mean, and the draws keep it.
    assert np.mean(c7) == pytest.approx(user.c7("TS", 1.0), rel=0.03)
    spread = max(user.c7_spread("TS", 1.0), user.c7_spread("TS", 1.0, "lower"))
    assert np.max(np.abs(np.log(c7 / user.c7("TS", 1.0)))) <= TAIL * spread + 0.1


def test_bounded_draws_stay_within_the_recorded_range_and_keep_the_law_as_the_mean():
    up, low, law = 0.4, 0.3, 0.1
    # Unbounded, or with a range the draws never reach, it is the split log-normal of before.
    for bound in (None, (0.001, 10.0)):
        a, b = np.random.default_rng(2), np.random.default_rng(2)
        for _ in range(200):
            z = float(b.normal())
            while abs(z) > TAIL:
                z = float(b.normal())
            assert bounded_factor(a, up, low, law, bound, mean_one=True) == pytest.approx(
                math.exp(z * (low if z < 0 else up)) / tail_mean(up, low), rel=1e-12)
    # A range that cuts the upper tail: every draw inside it, the mean still the law's (the law
    # is the cells' mean), the draws' order kept (each a quantile of the truncated normal).
    bound = (0.05, 0.14)
    rng = np.random.default_rng(3)
    f = np.array([bounded_factor(rng, up, low, law, bound, mean_one=True) for _ in range(6000)])
    assert np.all(law * f >= bound[0] - 1e-12) and np.all(law * f <= bound[1] + 1e-12)
    assert np.mean(f) == pytest.approx(1.0, abs=0.01)
    assert (law * f).max() > 0.135  # the tail up to the bound, not piled below it
    # A completion time (median law, no mean) below the recorded range: all within it; a law far
    # beyond what the draws reach gives the range's nearer end.
    g = np.array([bounded_factor(rng, 0.1, 0.1, 2.0, (2.1, 3.0)) for _ in range(500)])
    assert np.all(2.0 * g >= 2.1 - 1e-12) and np.all(2.0 * g <= 3.0)
    assert bounded_factor(rng, 0.1, 0.1, 5.0, (2.1, 3.0)) * 5.0 == pytest.approx(3.0)
    assert bounded_factor(rng, 0.0, 0.0, 0.5, (2.1, 3.0)) * 0.5 == pytest.approx(2.1)


def test_plans_stay_within_the_models_recorded_ranges(user):
    rng = np.random.default_rng(4)
    for modality, name in (("TS", "mid"), ("JS", "far"), ("AB", "close")):
        d, r = reach_geometry(DEFAULT_SUBJECT, name)
        plans = [plan_reach(user, modality, d, r, rng, name) for _ in range(300)]
        t_lo, t_hi = user.recorded_range(modality, name, "t_f")
        c_lo, c_hi = user.recorded_range(modality, name, "c7")
        assert all(t_lo - 1e-9 <= p.total <= t_hi + 1e-9 for p in plans), modality
        assert all(c_lo - 1e-9 <= p.trunk_c7 <= c_hi + 1e-9 for p in plans), modality
    assert user.recorded_range("TS", "target", "c7") is None  # not a protocol target: unbounded


def test_calibrated_ab_trunk_moves_as_planned_when_that_reaches(user):
    """A lean that brings Far within the arm's reach is all the calibrated AB user's trunk does:
    no lateral bend or rotation, flexion only rising (before, the trunk joined wherever the hand's
    path passed near the arm's reach and a fast reach leaned 0.55 m for a planned 0.37 m)."""
    from dataclasses import replace

    from planners.reach import able_bodied_reach
    from planners.targets import target_position
    from toolkit.arm.model import ArmModel
    from toolkit.arm.prosthesis import HUMAN_ELBOW

    arm = ArmModel.from_subject(DEFAULT_SUBJECT, HUMAN_ELBOW)
    ab = dict(user.modalities["AB"], c7_a=user.get("AB", "c7_a") * 1.6, time_a=0.5)  # a deep, fast lean
    keen = replace(user, modalities={**user.modalities, "AB": ab})
    target = target_position(DEFAULT_SUBJECT, "far")
    top = user.recorded_range("AB", "far", "c7")[1]
    for seed in range(6):
        m = able_bodied_reach(arm, target, "far", np.random.default_rng(seed), user=keen)
        trunk = m.q[:, arm.idx_q("trunk")]
        assert np.all(trunk[:, 1:] == 0.0) and np.all(np.diff(trunk[:, 0]) >= 0.0), seed
        c7 = np.linalg.norm(arm.frame_position(m.q[-1], "c7") - arm.frame_position(m.q[0], "c7"))
        assert c7 <= top + 1e-3, seed
        assert np.linalg.norm(arm.frame_position(m.q[-1], "hand") - target) < 0.03, seed


def test_simulated_ts_and_js_trials_replay_like_recorded_ones():
    trials = run_experiment([DEFAULT_SUBJECT], "all", "ts,js", 2, seed=5)
    for modality in ("TS", "JS"):
        group = [t for t in trials if t.modality == modality]
        reps = [replay(t, DEFAULT_SUBJECT, modality.lower(), prosthesis=VRPROEP_ELBOW) for t in group]
        a = agreement(reps, group)
        # As the recorded logs (data README): <= 1 deg RMS at the best lag, the hinge's ~7 samples.
        assert a.rms_lag_deg <= 1.0, (modality, a)
        assert 5 <= a.lag <= 8, (modality, a)
        assert a.rms_deg > 2 * a.rms_lag_deg  # the hinge really lags


def test_calibrated_ep_users_keep_the_interface_on_as_recorded(user):
    # The recorded EP users left the interface on all along in the fitted share of their trials.
    trials = run_experiment([DEFAULT_SUBJECT], "close", "ep", 30, seed=1)
    always = np.array([bool(t.enable.all()) for t in trials])
    assert all(a or not t.enable[0] for a, t in zip(always, trials, strict=True))  # on all along, or switched
    share = user.get("EP", "starts_on")
    assert abs(always.mean() - share) <= 3 * math.sqrt(share * (1 - share) / len(trials)) + 1e-9


def test_population_sampling_is_seeded_and_varies_subjects():
    a, ua = population_subjects("default", 3, seed=4)
    b, ub = population_subjects("default", 3, seed=4)
    assert [s.height for s in a] == [s.height for s in b] and ua == ub
    assert len({round(s.height, 6) for s in a}) == 3
    assert len({round(u.get("AB", "time_a"), 6) for u in ua}) == 3
    trials = run_experiment(2, "close", "ab", 1, seed=4)
    assert [t.subject for t in trials] == ["SIM1", "SIM2"]


def test_cli_simulate_population_and_model_options(tmp_path, capsys):
    model = tmp_path / "m.json"
    default_model().save(model)
    out = tmp_path / "sim"
    assert main(["simulate", "--population", "2", "--model", str(model), "--target", "close", "--modality", "ab",
                 "--iterations", "1", "-o", str(out)]) == 0
    for name in ("SIM1", "SIM2"):
        assert read_subject(out / "Raw" / name / "userInfo.json").name == name
    assert main(["simulate", "--population", "2", "--idealised", "-o", str(tmp_path / "x")]) == 2
    assert "needs a model" in capsys.readouterr().err
    assert main(["simulate", "--population", "2", "--from-height", "1.7", "-o", str(tmp_path / "x")]) == 2
    assert "drop --from-height" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    assert main(["simulate", "--model", str(bad), "--from-height", "1.7", "-o", str(tmp_path / "y")]) == 2
    assert "bad.json" in capsys.readouterr().err


def test_cli_calibrate_reports_fallbacks_and_refuses_to_overwrite(tmp_path, capsys):
    from tests.conftest import DATA

    out = tmp_path / "m.json"
    assert main(["calibrate", str(DATA / "vrproep"), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "hinge.hinge_delay_s" in text and "spread not estimable from 1 subject" in text
    assert out.is_file()
    assert main(["calibrate", str(DATA / "vrproep"), "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["calibrate", str(DATA / "vrproep"), "--subjects", "S9", "-o", str(tmp_path / "n.json")]) == 2
    assert "S9" in capsys.readouterr().err

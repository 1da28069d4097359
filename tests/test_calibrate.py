"""planners.calibrate: the fits recover known parameters, the model file round-trips and refuses
bad input, data sets that cannot support a parameter fall back explicitly."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from planners.calibrate import calibrate
from planners.features import trial_features
from planners.hinge import fit_follower, follower_matrices
from planners.population import REQUIRED, CalibrationError, PopulationModel, default_model
from tests.conftest import DATA
from toolkit.protocol import TARGETS


def _follow(ref, wn, zeta, x0=(0.0, 0.0)):
    a, b = follower_matrices(wn, zeta)
    x = np.array(x0, dtype=float)
    out = np.empty_like(ref)
    for k, r in enumerate(ref):
        out[k] = x[0]
        x = a @ x + b * r
    return out


@pytest.mark.parametrize("wn, zeta", [(30.0, 0.7), (60.0, 1.5), (15.0, 0.4)])
def test_hinge_fit_recovers_a_known_follower(wn, zeta):
    rng = np.random.default_rng(3)
    segments = []
    for _ in range(4):
        n = 200
        t = np.arange(n) / 90.0
        ref = -1.5 + 0.8 * np.tanh(3 * (t - rng.uniform(0.3, 1.2))) + 0.05 * np.sin(9 * t)
        x0 = (-1.5, 0.0)
        segments.append((ref, _follow(ref, wn, zeta, x0), *x0))
    fit = fit_follower(segments)
    assert fit.wn == pytest.approx(wn, rel=0.02)
    assert fit.zeta == pytest.approx(zeta, rel=0.02)
    assert fit.rms_deg < 1e-3
    assert fit.delay == pytest.approx(2 * zeta / wn, rel=0.03)


@pytest.mark.parametrize("wn", [1.0, 25.0, 300.0, 2700.0])
@pytest.mark.parametrize("zeta", [0.05, 0.7, 1.0 - 1e-7, 1.0, 1.0 + 1e-7, 1.5, 100.0])
def test_follower_matrices_are_the_exact_discretisation(wn, zeta):
    """The closed form against SciPy's matrix exponential of the augmented system, under-,
    critically and over-damped (the fits' zeta of 100 with wn in the thousands)."""
    from scipy.linalg import expm

    m = np.zeros((3, 3))
    m[0, 1], m[1, 0], m[1, 1], m[1, 2] = 1.0, -wn * wn, -2.0 * zeta * wn, wn * wn
    e = expm(m / 90.0)
    a, b = follower_matrices(wn, zeta)
    scale = max(1.0, float(np.abs(e).max()))
    np.testing.assert_allclose(a, e[:2, :2], atol=1e-10 * scale)
    np.testing.assert_allclose(b, e[:2, 2], atol=1e-10 * scale)


def test_follower_settles_on_a_held_reference():
    ref = np.full(400, -0.4)
    y = _follow(ref, 40.0, 0.9, (-1.5, 0.0))
    assert y[-1] == pytest.approx(-0.4, abs=1e-6)


def test_features_of_a_recorded_trial_are_physical():
    from toolkit.recordings.vrproep import read_trial

    trial = read_trial(DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv")
    f = trial_features(trial)
    assert f["t_f"] == pytest.approx(trial.t[-1] - trial.t[0])
    assert 0.0 <= f["reaction"] < f["t_f"]
    assert 0.0 < f["t_on"] < f["t_f"]
    assert f["submovements"] >= 1
    assert 0.0 <= f["curvature"] < 2.0
    assert f["peak_ratio"] > 1.0  # peak speed above the mean speed


def _dataset_without(tmp_path, folder):
    root = tmp_path / "data"
    shutil.copytree(DATA / "vrproep", root)
    shutil.rmtree(root / "Raw/S1/Data" / folder)
    return root


def test_no_ab_trials_falls_back_and_says_so(tmp_path):
    model = calibrate(_dataset_without(tmp_path, "Able"))
    text = " ".join(model.fallbacks)
    assert "AB.time_a" in text and "fallback" in text
    assert model.population["AB.time_a"]["fallback"] is True
    assert model.population["AB.time_a"]["mean"] == default_model().population["AB.time_a"]["mean"]
    # One subject: no spread; the spreads come from the fallback model too, and are flagged.
    assert "spread not estimable from 1 subject" in text
    assert all(k in model.population for k in REQUIRED)


def test_no_ab_trials_without_fallback_names_what_cannot_be_fitted(tmp_path):
    with pytest.raises(CalibrationError, match="cannot fit AB.time_a"):
        calibrate(_dataset_without(tmp_path, "Able"), fallback=None)


def test_one_subject_model_cannot_sample_a_population_without_fallback():
    model = calibrate(DATA / "vrproep", fallback=None)
    assert model.population["AB.time_a"]["sd"] is None
    with pytest.raises(CalibrationError, match="no spread"):
        model.sample(2, np.random.default_rng(0))


def test_model_file_round_trips_and_bad_files_are_named(tmp_path):
    model = default_model()
    path = model.save(tmp_path / "m.json")
    again = PopulationModel.load(path)
    assert again.population == model.population
    with pytest.raises(Exception, match="exists"):
        model.save(path)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(CalibrationError, match="bad.json"):
        PopulationModel.load(bad)
    data = json.loads(path.read_text())
    del data["population"]["TS.time_a"]
    bad.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match="TS.time_a"):
        PopulationModel.load(bad)
    data["population"]["TS.time_a"] = {"mean": "fast"}
    bad.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match="TS.time_a"):
        PopulationModel.load(bad)
    with pytest.raises(CalibrationError, match="not found"):
        PopulationModel.load(tmp_path / "none.json")
    assert again.ranges == model.ranges and again.ranges["TS"]["far"]["c7"][1] > 0
    for bad_range in ({"XX": {}}, {"TS": {"far": {"c7": [0.3, 0.1]}}}, {"TS": {"far": {"c7": [0.1, float("nan")]}}},
                      {"TS": {"far": {"speed": [0.1, 0.2]}}}, {"TS": {"far": {"t_f": [1.0, 100.0]}}}):
        data = json.loads(path.read_text())
        data["ranges"] = bad_range
        bad.write_text(json.dumps(data))
        with pytest.raises(CalibrationError, match=r"bad.json: ranges"):
            PopulationModel.load(bad)


def test_sampled_population_spreads_like_the_model():
    model = default_model()
    users = model.sample(400, np.random.default_rng(1))
    h = np.array([s.height for s, _ in users])
    e = model.population["anthropometry.height"]
    assert h.mean() == pytest.approx(e["mean"], abs=3 * e["sd"] / math.sqrt(400))
    assert h.std() == pytest.approx(e["sd"], rel=0.2)
    wn = np.array([u.hinge["hinge_wn"] for _, u in users])
    delay = np.array([u.hinge["hinge_delay_s"] for _, u in users])
    assert np.all(wn > 0) and np.allclose(2 * np.array([u.hinge["hinge_zeta"] for _, u in users]) / wn, delay)
    # The completion-time laws are drawn jointly: positive over the targets' distances, centred
    # on the subjects' mean log-time.
    for m in ("AB", "TS"):
        t = np.array([[u.completion_time(m, d) for d in (0.15, 0.5)] for _, u in users])
        assert np.all(t > 0)
        mean_log = model.covariance[f"{m}.time"]["mean"]
        assert np.median(np.log(t), axis=0) == pytest.approx(mean_log, abs=0.1)


def test_shared_logs_give_plausible_parameters(shared_fit):
    _, model, _ = shared_fit
    for name, s in model.subjects.items():
        if s["hinge"]:
            # The platform's hinge lags its reference by 40-80 ms (data README: ~7 samples, S16's 4).
            assert 0.03 < s["hinge"]["hinge_delay_s"] < 0.1, name
            assert s["hinge"]["hinge_rms_deg"] < 1.5, name
        for m, p in s["modalities"].items():
            if p["time_a"] is not None and p["time_b"] is not None:
                assert 0.3 < p["time_a"] + p["time_b"] * 0.4 < 15.0, (name, m)
    pop = model.population
    for m in ("AB", "TS", "JS", "EP"):
        if f"{m}.c7_b" in pop:
            # Trunk participation grows with the target's distance relative to the arm's reach.
            assert pop[f"{m}.c7_b"]["mean"] > 0, m
    # The recorded range of each cell is its trials' lowest and highest value, pooled over the
    # subjects; the population of a subset pools the subset's.
    from planners.crossval import submodel

    _, _, recorded = shared_fit
    names = list(model.subjects)
    for (subject_name, m, t), rows in recorded.items():
        assert model.subjects[subject_name]["ranges"][m][t]["c7"] == [min(r[1] for r in rows), max(r[1] for r in rows)]
    for sub in (model, submodel(model, names[1:])):
        for m, t, k in (("TS", "far", 1), ("AB", "close", 0)):
            values = [r[k] for n in sub.subjects for r in recorded[(n, m, t)]]
            assert sub.ranges[m][t]["c7" if k else "t_f"] == pytest.approx([min(values), max(values)], abs=1e-12)
    # Prosthetic users are slower than able-bodied ones at a typical 0.4 m reach.
    if "AB.time_a" in pop:
        ab = pop["AB.time_a"]["mean"] + 0.4 * pop["AB.time_b"]["mean"]
        for m in ("TS", "JS", "EP"):
            if f"{m}.time_a" in pop:
                assert pop[f"{m}.time_a"]["mean"] + 0.4 * pop[f"{m}.time_b"]["mean"] > ab, m


def test_shipped_model_is_what_its_documented_command_fits(shared_fit):
    """The shipped model is refitted whenever the fit or the geometry it is written against changes
    (README: ``synergy calibrate ../shared/data/vrproep -o planners/population_model.json
    --no-fallback --force``). Compared on the subjects the shipped model names, so that more
    subjects in the shared folder do not make it fail; skipped when one of them is missing. A
    subject's parameters are fitted from its own logs only (``calibrate`` fits subject by
    subject), so the fit of the whole folder holds them."""
    root, fresh, _ = shared_fit
    shipped = default_model()
    names = sorted(shipped.subjects)
    missing = [n for n in names if not (root / "Raw" / n).is_dir()]
    if missing:
        pytest.skip(f"the shipped model's subjects {', '.join(missing)} are not in {root}")
    regenerate = "regenerate: synergy calibrate ../shared/data/vrproep -o planners/population_model.json " \
                 "--no-fallback --force"
    for name in names:
        old, new = shipped.subjects[name], fresh.subjects[name]
        groups = [("anthropometry", old["anthropometry"], new["anthropometry"]),
                  ("hinge", old["hinge"] or {}, new["hinge"] or {})]
        groups += [(m, p, new["modalities"][m]) for m, p in old["modalities"].items()]
        assert sorted(old["modalities"]) == sorted(new["modalities"]), (name, regenerate)
        for group, shipped_values, fresh_values in groups:
            assert sorted(shipped_values) == sorted(fresh_values), (name, group, regenerate)
            for key, value in shipped_values.items():
                now = fresh_values[key]
                if value is None or now is None:
                    assert value is None and now is None, (name, group, key, regenerate)
                else:
                    assert now == pytest.approx(value, rel=1e-9, abs=1e-12), (name, group, key, regenerate)


def test_leave_one_subject_out_on_the_shared_logs(shared_fit):
    """Fit on all but one subject, predict the held-out subject's 16 cells; the prediction is
    compared with the best any population model without per-subject data can do: the mean of
    the other subjects' own recorded cells (the issue's bar: within two cells of it, pooled over
    the subjects, for completion time and for C7)."""
    from planners.crossval import C7_TOLERANCE, TIME_TOLERANCE, leave_one_out, with_ceiling

    root, full, recorded = shared_fit
    table = with_ceiling(leave_one_out(root, iterations=10, model=full, processes=2, recorded=recorded))
    for s, g in table.groupby("subject"):
        assert 0 < len(g) <= len(TARGETS) * 4, s
    # The ceiling, checked by hand on one row: the others' mean against the tolerances.
    row = table.iloc[0]
    others = table[(table.subject != row.subject) & (table.modality == row.modality) & (table.target == row.target)]
    assert row.t_f_ceiling_ok == (abs(others.t_f_recorded.mean() / row.t_f_recorded - 1) <= TIME_TOLERANCE)
    assert row.c7_ceiling_ok == (abs(others.c7_recorded.mean() - row.c7_recorded)
                                 <= max(C7_TOLERANCE[0], C7_TOLERANCE[1] * row.c7_recorded))
    ceiling_t, ceiling_c7 = int(table.t_f_ceiling_ok.sum()), int(table.c7_ceiling_ok.sum())
    print(table.round(3).to_string())
    print(f"cells within tolerance: t_f {table.t_f_ok.sum()} (ceiling {ceiling_t}), "
          f"C7 {table.c7_ok.sum()} (ceiling {ceiling_c7}) of {len(table)}")
    assert table.t_f_ok.sum() >= ceiling_t - 2
    assert table.c7_ok.sum() >= ceiling_c7 - 2
    # The completion-time error is not a bias of the simulation: its mean log ratio is near zero.
    assert abs(np.log1p(table.t_f_error).mean()) < 0.1


@pytest.fixture(scope="module")
def in_sample_cells(shared_fit):
    from planners.crossval import in_sample

    root, full, recorded = shared_fit
    cells, sim = in_sample(root, full, iterations=10, processes=2, recorded=recorded)
    print(cells.round(3).to_string())
    assert len(cells) == len(TARGETS) * 4 and len(sim) == cells.n.sum() == len(full.subjects) * 16 * 10
    return cells, len(sim), sim, full


def test_in_sample_fit_in_distribution(in_sample_cells):
    """The issue's in-sample check: calibrated on the shared subjects, each simulated from its own
    ``userInfo.json`` with its own fitted user, 10 reaches per cell; per modality x target (the
    subjects pooled) the median completion time within 20 % in every cell, the mean C7 within
    max(1.5 cm, 30 %) in all but two, and at most 2 % of the simulated trials beyond the
    recordings' own 1st and 99th percentiles (completion time both sides, C7 below; above:
    the next test)."""
    cells, n, _, _ = in_sample_cells
    assert cells.t_f_ok.all()
    assert cells.c7_ok.sum() >= len(cells) - 2
    for column in ("t_f_above", "t_f_below", "c7_below"):
        assert cells[column].sum() <= 0.02 * n, column


def test_in_sample_c7_upper_tail(in_sample_cells):
    cells, n, _, _ = in_sample_cells
    assert cells.c7_above.sum() <= 0.02 * n


def test_in_sample_trials_stay_within_the_recorded_ranges(in_sample_cells):
    """No implausible trial: every simulated completion time within its cell's recorded range (to
    a sample: the plan's bounded draw, in whole samples), and the able-bodied users' C7
    displacement too (their trunk moves as planned: before, a fast reach to Far leaned S9 0.55 m
    where the recordings' largest is 0.40 m); the prosthetic users' corrective phase may add
    trunk, the largest C7 of all stays within the largest recorded."""
    _, _, sim, model = in_sample_cells
    for (m, t), group in sim.groupby(["modality", "target"]):
        lo, hi = model.ranges[m][t]["t_f"]
        assert group.t_f.between(lo - 1 / 90, hi + 1 / 90).all(), (m, t)
        if m == "AB":
            lo, hi = model.ranges[m][t]["c7"]
            assert group.c7.between(lo - 1e-3, hi + 1e-3).all(), (t, group.c7.min(), group.c7.max())
    assert sim.c7.max() <= max(model.ranges[m][t]["c7"][1] for m in model.ranges for t in model.ranges[m])


def test_in_sample_acromion_displacement(in_sample_cells):
    """The issue's in-sample check of the shoulder: the mean acromion displacement within
    max(1.5 cm, 30 %) of the recorded one in at least 12 of the 16 cells."""
    cells, _, _, _ = in_sample_cells
    assert cells.acromion_ok.sum() >= 12


def test_calibration_fits_each_subjects_girdle_and_its_users_take_it(shared_fit):
    """Every shared subject's girdle is fitted (a line each); the model gives a subject its own fit
    and the others the median, a population without a subject the others' median; the users take
    the coupling USER_GIRDLE names (the literature's: it fits the recordings better)."""
    from planners.crossval import submodel
    from planners.population import USER_GIRDLE
    from toolkit.arm.girdle import LITERATURE

    _, model, _ = shared_fit
    assert sorted(model.girdle["fitted"]) == sorted(model.subjects) and not model.girdle["fallbacks"]
    for name in model.subjects:
        own = model.girdle_coupling(name)
        assert (own.protraction, own.elevation) == tuple(model.girdle["subjects"][name].values()), name
        assert model.girdle["lines"][name].startswith(f"{name}: girdle fitted from ")
        assert model.subject_user(name)[0].girdle == (own if USER_GIRDLE == "fitted" else LITERATURE)
    median = model.girdle_coupling()
    assert median.protraction == pytest.approx(np.median([g["protraction"] for g in model.girdle["subjects"].values()]))
    held = next(iter(model.subjects))
    others = submodel(model, [n for n in model.subjects if n != held])
    assert held not in others.girdle["fitted"]
    assert others.girdle_coupling(held).protraction == pytest.approx(
        np.median([g["protraction"] for n, g in model.girdle["subjects"].items() if n != held]))


def _two_subject_copy(tmp_path):
    """The bundled data set with its S1 copied as S2 (the same trials and measurements)."""
    root = tmp_path / "data"
    shutil.copytree(DATA / "vrproep", root)
    shutil.copytree(root / "Raw/S1", root / "Raw/S2")
    info = root / "Raw/S2/userInfo.json"
    info.write_text(info.read_text().replace('"id":"S1"', '"id":"S2"'))
    return root


def test_a_case_study_is_left_out_of_the_population_and_said_so(tmp_path):
    root = _two_subject_copy(tmp_path)
    info = root / "Raw/S2/userInfo.json"
    info.write_text(info.read_text().replace('"type":2', '"type":0'))  # S2 is now a case study
    model = calibrate(root)
    assert list(model.subjects) == ["S1"]
    assert any(line.startswith("S2: case study") and "left out" in line for line in model.fallbacks)
    with pytest.raises(CalibrationError, match="every selected subject is a case study .S2"):
        calibrate(root, subjects=["S2"])


def test_cross_validate_writes_each_cell_beside_its_ceiling(tmp_path, capsys):
    import pandas as pd

    from tests.conftest import one_error
    from toolkit.cli import main

    root, out = _two_subject_copy(tmp_path), tmp_path / "loo.csv"
    argv = ["calibrate", "--cross-validate", str(root), "-o", str(out), "--iterations", "2"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    table = pd.read_csv(out)
    assert sorted(table.subject.unique()) == ["S1", "S2"]
    # Each subject's ceiling is the other's recorded cell: here the same trials, so no error.
    assert np.allclose(table.t_f_ceiling, table.t_f_recorded) and table.t_f_ceiling_ok.all()
    assert np.allclose(table.c7_ceiling_error_m, 0.0) and table.c7_ceiling_ok.all()
    assert np.allclose(table.t_f_error, table.t_f_predicted / table.t_f_recorded - 1, atol=1e-4)  # (6 digits)
    for _, row in table.iterrows():  # every cell printed, simulation | ceiling
        assert f"{row.modality:<9}{row.target:<7}" in text
    assert "fallback: " in text  # what the two copies cannot support, named
    assert main(argv) == 2  # the table exists: --force to overwrite
    assert "exists" in one_error(capsys, "calibrate")


def test_cross_validate_needs_two_subjects(tmp_path, capsys):
    from tests.conftest import one_error
    from toolkit.cli import main

    out = tmp_path / "loo.csv"
    assert main(["calibrate", "--cross-validate", str(DATA / "vrproep"), "-o", str(out)]) == 2
    assert "needs at least 2 subjects" in one_error(capsys, "calibrate")
    assert not out.exists()


def test_cross_validate_names_a_subject_without_prosthetic_trials(tmp_path, capsys):
    from toolkit.cli import main

    root, out = _two_subject_copy(tmp_path), tmp_path / "loo.csv"
    for folder in ("EMG", "Jac", "Lin"):
        shutil.rmtree(root / "Raw/S2/Data" / folder)
    assert main(["calibrate", "--cross-validate", str(root), "-o", str(out), "--iterations", "1"]) == 0
    text = capsys.readouterr().out
    assert "fallback: S2 no TS, JS or EP trials: hinge and prosthetic parameters not fitted" in text
    assert "fallback: S1: the other subjects fit no EP, TS, JS, hinge parameters; EP.time_a" in text  # from S2
    import pandas as pd

    table = pd.read_csv(out)
    assert set(table[table.subject == "S2"].modality) == {"AB"}  # predicted where it has recordings
    assert set(table[table.subject == "S1"].modality) > {"AB"}

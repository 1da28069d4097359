"""The GLM statistics against closed-form sums of squares and statsmodels' one-way Tukey, on the
trial-level model (``model="trials"``, not the paper's; the paper's cell-means model, the default,
is tested in test_paper_stats.py): both share the fit, the ANOVA and the Tukey comparisons."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.multicomp import pairwise_tukeyhsd

from toolkit.analysis.stats import STAT_METRICS, STATS_COLUMNS, glm_tests
from toolkit.errors import SynergyInputError

MODS = ("AB", "EP", "TS", "JS")


def make_tables(n_subjects: int, reps: int = 10, seed: int = 0, effect=(0.0, 0.6, 0.1, 0.15)):
    """Synthetic per-trial and per-group tables: log completion time = subject + modality + noise."""
    rng = np.random.default_rng(seed)
    rows, groups = [], []
    for s in range(n_subjects):
        subject_effect = rng.normal(0, 0.3)
        for m, e in zip(MODS, effect, strict=True):
            for target in ("far",):
                for k in range(reps):
                    y = np.exp(0.7 + subject_effect + e + rng.normal(0, 0.1))
                    rows.append({"subject": f"S{s + 1}", "modality": m, "target": target, "iteration": k,
                                 "in_last_10": True, "completion_time_s": y,
                                 "hand_sparc": -1.5 - e + rng.normal(0, 0.1)})
                groups.append({"subject": f"S{s + 1}", "modality": m, "target": target,
                               "hand_path_variability": np.exp(-2 + e + subject_effect + rng.normal(0, 0.1))})
    return pd.DataFrame(rows), pd.DataFrame(groups)


METRICS = {"completion_time_s": ("trials", True), "hand_sparc": ("trials", False),
           "hand_path_variability": ("summary", True)}


def two_way_f(y: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Modality F, its p and the residual df of a balanced additive two-way layout, by hand."""
    grand = y.mean()
    levels_a, levels_b = np.unique(a), np.unique(b)
    ss_a = sum((a == la).sum() * (y[a == la].mean() - grand) ** 2 for la in levels_a)
    ss_b = sum((b == lb).sum() * (y[b == lb].mean() - grand) ** 2 for lb in levels_b)
    ss_res = ((y - grand) ** 2).sum() - ss_a - ss_b
    df_a, df_res = len(levels_a) - 1, len(y) - len(levels_a) - len(levels_b) + 1
    f = (ss_a / df_a) / (ss_res / df_res)
    return f, sps.f.sf(f, df_a, df_res), df_res


def test_tests_in_worker_processes_give_the_same_table():
    trials, summary = make_tables(n_subjects=4)
    # the same data under every target, shifted per target so that the rows differ
    parts = [(t.assign(target=target, completion_time_s=t["completion_time_s"] * (1 + k)), s.assign(target=target))
             for k, target in enumerate(("close", "mid", "far", "high")) for t, s in [(trials, summary)]]
    trials, summary = pd.concat([p[0] for p in parts]), pd.concat([p[1] for p in parts])
    serial = glm_tests(trials, summary, metrics=METRICS)
    assert serial["target"].nunique() == 4
    pd.testing.assert_frame_equal(glm_tests(trials, summary, metrics=METRICS, workers=2), serial)
    with pytest.raises(SynergyInputError, match="workers: expected an integer >= 1, got 0"):
        glm_tests(trials, summary, metrics=METRICS, workers=0)


def test_two_way_anova_matches_closed_form_sums_of_squares_on_log_data():
    trials, summary = make_tables(n_subjects=5)
    out = glm_tests(trials, summary, metrics=METRICS, model="trials")
    assert tuple(out.columns) == STATS_COLUMNS
    row = out[(out.metric == "completion_time_s") & (out.test == "anova") & (out.term == "modality")].iloc[0]
    f, p, df_res = two_way_f(np.log(trials["completion_time_s"].to_numpy()), trials["modality"].to_numpy(),
                             trials["subject"].to_numpy())
    assert row["statistic"] == pytest.approx(f, rel=1e-9)
    assert row["p_value"] == pytest.approx(p, rel=1e-6)
    assert row["transform"] == "log" and row["model"] == "y ~ C(modality) + C(subject)"
    resid = out[(out.metric == "completion_time_s") & (out.term == "Residual")].iloc[0]
    assert resid["df"] == df_res


def test_smoothness_is_not_log_transformed():
    trials, summary = make_tables(n_subjects=4)
    out = glm_tests(trials, summary, metrics=METRICS, model="trials")
    row = out[(out.metric == "hand_sparc") & (out.term == "modality")].iloc[0]
    f, _, _ = two_way_f(trials["hand_sparc"].to_numpy(), trials["modality"].to_numpy(),
                        trials["subject"].to_numpy())
    assert row["transform"] == "none"
    assert row["statistic"] == pytest.approx(f, rel=1e-9)


def test_paper_transform_choice_is_log_except_smoothness_and_shoulder_displacement():
    not_logged = {m for m, (_, log) in STAT_METRICS.items() if not log}
    assert not_logged == {"hand_sparc", "joint_sparc", "acromion_displacement_m"}


def test_one_subject_drops_the_factor_and_tukey_equals_statsmodels_pairwise_tukeyhsd():
    trials, summary = make_tables(n_subjects=1)
    out = glm_tests(trials, summary, metrics=METRICS, model="trials")
    sub = out[out.metric == "completion_time_s"]
    assert (sub["model"] == "y ~ C(modality)").all()
    assert sub["note"].str.contains("one subject: subject factor dropped").all()
    ref = pairwise_tukeyhsd(np.log(trials["completion_time_s"]), trials["modality"], alpha=0.05)
    pairs = itertools.combinations(ref.groupsunique, 2)  # statsmodels' (triu) pair order
    ref_rows = {(str(a), str(b)): (float(d), float(p), bool(rej))
                for (a, b), d, p, rej in zip(pairs, ref.meandiffs, ref.pvalues, ref.reject, strict=True)}
    tukey = sub[sub.test == "tukey"]
    assert len(tukey) == 6
    for _, r in tukey.iterrows():
        key = (r["group1"], r["group2"])
        sign = 1.0
        if key not in ref_rows:
            key, sign = key[::-1], -1.0
        diff, p, reject = ref_rows[key]
        assert r["statistic"] == pytest.approx(sign * diff, abs=1e-9)
        assert r["p_value"] == pytest.approx(p, abs=1e-6)
        assert r["significant"] == reject


def test_tukey_finds_the_large_effect_and_not_the_small_one():
    trials, summary = make_tables(n_subjects=6, effect=(0.0, 0.6, 0.0, 0.02))
    out = glm_tests(trials, summary, metrics=METRICS)
    tukey = out[(out.metric == "completion_time_s") & (out.test == "tukey")].set_index(["group1", "group2"])
    assert tukey.loc[("AB", "EP"), "significant"]
    assert tukey.loc[("AB", "EP"), "statistic"] == pytest.approx(0.6, abs=0.05)
    assert not tukey.loc[("AB", "TS"), "significant"]


def test_tukey_with_subject_factor_uses_the_glm_residual_df():
    trials, summary = make_tables(n_subjects=3)
    out = glm_tests(trials, summary, metrics=METRICS, model="trials")
    tukey = out[(out.metric == "completion_time_s") & (out.test == "tukey")]
    n = len(trials)
    assert (tukey["df"] == n - 4 - 2).all()
    # Balanced design: adjusted mean differences are raw mean differences.
    means = np.log(trials["completion_time_s"]).groupby(trials["modality"]).mean()
    for a, b in itertools.combinations(MODS, 2):
        r = tukey[(tukey.group1 == a) & (tukey.group2 == b)].iloc[0]
        assert r["statistic"] == pytest.approx(means[b] - means[a], abs=1e-9)


def test_group_metric_with_one_subject_is_reported_untestable_not_crashing():
    trials, summary = make_tables(n_subjects=1)
    out = glm_tests(trials, summary, metrics=METRICS, model="trials")
    row = out[out.metric == "hand_path_variability"]
    assert len(row) == 1 and row.iloc[0]["test"] == "none"
    assert "no residual degrees of freedom" in row.iloc[0]["note"]


def test_group_metric_with_several_subjects_is_tested():
    trials, summary = make_tables(n_subjects=6)
    out = glm_tests(trials, summary, metrics=METRICS)
    row = out[(out.metric == "hand_path_variability") & (out.term == "modality")].iloc[0]
    f, _, _ = two_way_f(np.log(summary["hand_path_variability"].to_numpy()), summary["modality"].to_numpy(),
                        summary["subject"].to_numpy())
    assert row["statistic"] == pytest.approx(f, rel=1e-9)


def test_non_positive_values_of_a_logged_metric_are_reported_not_logged():
    trials, summary = make_tables(n_subjects=2)
    trials.loc[0, "completion_time_s"] = 0.0
    out = glm_tests(trials, summary, metrics=METRICS)
    row = out[out.metric == "completion_time_s"]
    assert len(row) == 1 and "cannot log-transform" in row.iloc[0]["note"]


def test_path_difference_leaves_ab_out_as_not_applicable():
    trials, summary = make_tables(n_subjects=3)
    summary["hand_path_difference"] = np.where(summary["modality"] == "AB", np.nan, 10.0 + np.arange(len(summary)))
    out = glm_tests(trials, summary, metrics={"hand_path_difference": ("summary", True)})
    rows = out[out.term == "modality"]
    assert (rows["n_obs"] == 9).all()
    assert not rows["note"].str.contains("missing").any()


def test_unknown_metric_and_bad_alpha_are_errors():
    trials, summary = make_tables(n_subjects=2)
    with pytest.raises(SynergyInputError, match="nope"):
        glm_tests(trials, summary, metrics={"nope": ("trials", True)})
    with pytest.raises(SynergyInputError, match="alpha"):
        glm_tests(trials, summary, alpha=1.5)


@pytest.mark.parametrize("k", [2, 3, 4])
@pytest.mark.parametrize("df", [2, 7, 45, 470, 6000])
def test_fast_studentized_range_tail_equals_scipy(k, df):
    from scipy.stats import studentized_range

    from toolkit.analysis.stats import studentized_range_sf

    q = np.array([0.01, 0.3, 1.0, 2.2, 3.6, 4.1, 6.0, 9.0])
    np.testing.assert_allclose(studentized_range_sf(q, k, df), studentized_range.sf(q, k, df), rtol=0, atol=1e-11)

"""The paper's statistics (the default ``model="means"``): y ~ subject + modality per target on each
subject's cell mean, and ``synergy stats`` on tables in the authors' format: the published tables
give exactly the paper's significance marks; synthetic tables with a known effect, a null, bad
input and statistics that cannot be computed."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from tests.conftest import one_error, require_shared
from toolkit.analysis.paper_tables import LOGGED, read_tables
from toolkit.analysis.stats import ANOVA_COLUMNS, MODELS, PAIRS_COLUMNS, glm_tests, pairs_table, table_tests
from toolkit.cli import main
from toolkit.cli.analyze import add_model_option
from toolkit.errors import SynergyInputError

MODS = ("AB", "EP", "TS", "JS")
TARGETS = ("Close", "Mid", "Far", "High")


def write_table(path: Path, metric: str, rows) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sub_num", "case_nm", "target", metric])
        w.writerows(rows)
    return path


def synthetic_rows(n_subjects=8, reps=10, effect=(0.0, 0.0, 0.0, 0.0), noise=0.3, seed=1, log=True,
                   targets=("Far",)):
    """Authors'-format rows: y = exp(subject + modality effect + noise) (or without exp)."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(1, n_subjects + 1):
        subject = rng.normal(0, 0.4)
        for target in targets:
            for m, e in zip(MODS, effect, strict=True):
                for _ in range(reps):
                    value = -2.0 + subject + e + rng.normal(0, noise)
                    rows.append([s, m, target, f"{np.exp(value) if log else value:.10g}"])
    return rows


def run_stats(tmp_path, *tables, extra=()) -> tuple[int, Path]:
    out = tmp_path / "out"
    return main(["stats", *map(str, tables), "-o", str(out), *extra]), out


def significant_pairs(pairs: pd.DataFrame) -> set[tuple[str, str, str, str]]:
    return {(r.metric, r.target, *sorted((r.a, r.b))) for r in pairs[pairs["significant"]].itertuples()}


# --- the authors' published tables ------------------------------------------------------------

@pytest.mark.realdata
def test_published_tables_give_exactly_the_papers_61_marks(tmp_path, capsys):
    folder = require_shared("data", "authors-analysis", "Population")
    marks = pd.read_csv(folder.parent / "significance_marks.csv")
    code, out = run_stats(tmp_path, folder)
    assert code == 0, capsys.readouterr().err
    pairs = pd.read_csv(out / "pairs.csv")
    assert tuple(pairs.columns) == PAIRS_COLUMNS
    assert set(pairs["metric"]) == set(LOGGED)  # all eight tables, the authors' names
    # 6 pairs x 4 targets for the four-modality metrics, 3 x 4 for h_diff (no AB rows)
    assert len(pairs) == 7 * 24 + 12
    expected = {(r.metric, r.target, *sorted((r.a, r.b))) for r in marks.itertuples()}
    assert len(expected) == 61
    # The figures that carry marks (time and h_diff carry none): exactly the marked pairs, no other.
    found = {p for p in significant_pairs(pairs) if p[0] in set(marks["metric"])}
    assert found == expected
    anova = pd.read_csv(out / "anova.csv", keep_default_na=False)
    assert tuple(anova.columns) == ANOVA_COLUMNS
    residual = anova[anova["term"] == "Residual"].set_index(["metric", "target"])["df"]
    # 15 subjects: (4 - 1) x (15 - 1) residual df; h_diff (3 modalities) (3 - 1) x 14
    assert (residual.drop("h_diff", level="metric") == 42).all()
    assert (residual.loc["h_diff"] == 28).all()


@pytest.mark.realdata
def test_the_case_study_table_is_not_computable_with_its_reason(tmp_path, capsys):
    folder = require_shared("data", "authors-analysis", "CaseStudy")
    code, out = run_stats(tmp_path, folder)
    assert code == 0
    assert pd.read_csv(out / "pairs.csv").empty
    anova = pd.read_csv(out / "anova.csv", keep_default_na=False)
    assert len(anova) == 8 * 4 and (anova["term"] == "").all()
    assert anova["note"].str.contains("needs at least 2 subjects").all()
    assert "not computable: d_c7 at Close: one subject" in capsys.readouterr().err


# --- synthetic tables ----------------------------------------------------------------------------

def two_way_f(y, a, b):
    """Modality F, its p and the residual df of a balanced additive two-way layout, by hand."""
    grand = y.mean()
    ss_a = sum((a == la).sum() * (y[a == la].mean() - grand) ** 2 for la in np.unique(a))
    ss_b = sum((b == lb).sum() * (y[b == lb].mean() - grand) ** 2 for lb in np.unique(b))
    ss_res = ((y - grand) ** 2).sum() - ss_a - ss_b
    df_a, df_res = len(np.unique(a)) - 1, len(y) - len(np.unique(a)) - len(np.unique(b)) + 1
    f = (ss_a / df_a) / (ss_res / df_res)
    return f, sps.f.sf(f, df_a, df_res), df_res


def test_the_model_is_fitted_on_cell_means_of_the_log(tmp_path):
    table = write_table(tmp_path / "d_c7_table_cat.csv", "d_c7",
                        synthetic_rows(n_subjects=6, effect=(0.0, 0.5, 0.2, 0.3)))
    stats = table_tests(read_tables([table]))
    raw = pd.read_csv(table)
    cells = raw.assign(y=np.log(raw["d_c7"])).groupby(["sub_num", "case_nm"], as_index=False)["y"].mean()
    f, p, df_res = two_way_f(cells["y"].to_numpy(), cells["case_nm"].to_numpy(), cells["sub_num"].to_numpy())
    row = stats[(stats["test"] == "anova") & (stats["term"] == "modality")].iloc[0]
    assert row["statistic"] == pytest.approx(f, rel=1e-9) and row["p_value"] == pytest.approx(p, rel=1e-6)
    assert df_res == 15 and row["n_obs"] == 24 and row["model"].startswith("cell means")
    tukey = stats[stats["test"] == "tukey"]
    assert (tukey["df"] == 15).all()
    means = cells.groupby("case_nm")["y"].mean()
    for r in tukey.itertuples():  # balanced: adjusted differences are the differences of cell-mean averages
        assert r.statistic == pytest.approx(means[r.group2] - means[r.group1], abs=1e-12)
    # the trial-level model, on the same table, has the trials' residual df and a larger F
    trials = table_tests(read_tables([table]), model="trials")
    row_t = trials[(trials["test"] == "anova") & (trials["term"] == "Residual")].iloc[0]
    assert row_t["df"] == 240 - 4 - 5 and row_t["model"] == "y ~ C(modality) + C(subject)"


def test_smoothness_and_shoulder_are_not_logged_the_rest_are():
    assert {m for m, log in LOGGED.items() if not log} == {"s_h", "s_j", "d_sh"}
    assert {m for m, log in LOGGED.items() if log} == {"time", "d_c7", "v_h", "v_j", "h_diff"}


def test_a_known_effect_is_found_and_a_null_is_not(tmp_path, capsys):
    effect = write_table(tmp_path / "time_full_table_cat.csv", "time",
                         synthetic_rows(effect=(0.0, 0.8, 0.0, 0.0), targets=TARGETS))
    null = write_table(tmp_path / "s_h_table_cat.csv", "s_h",
                       synthetic_rows(effect=(0.0, 0.0, 0.0, 0.0), log=False, seed=5, targets=TARGETS))
    code, out = run_stats(tmp_path, effect, null)
    assert code == 0, capsys.readouterr().err
    pairs = pd.read_csv(out / "pairs.csv")
    with_ep = {(t, "AB", "EP") for t in TARGETS} | {(t, "EP", "TS") for t in TARGETS} | {
        (t, "EP", "JS") for t in TARGETS}
    assert {p[1:] for p in significant_pairs(pairs) if p[0] == "time"} == with_ep
    ab_ep = pairs[(pairs["metric"] == "time") & (pairs["a"] == "AB") & (pairs["b"] == "EP")]
    np.testing.assert_allclose(ab_ep["estimate"], 0.8, atol=0.15)  # EP minus AB, a log ratio
    assert not pairs.loc[pairs["metric"] == "s_h", "significant"].any()
    printed = capsys.readouterr().out
    assert "time: 12 of 24 pairs significant" in printed and "s_h: 0 of 24 pairs significant" in printed


def test_zero_residual_variance_is_not_computable_not_a_huge_f(tmp_path, capsys):
    # y = subject + modality exactly (a constant per cell): the additive model fits every value.
    rows = [[s, m, "Mid", f"{-1.5 - 0.1 * s - 0.2 * k:.6g}"] for s in range(1, 5) for k, m in enumerate(MODS)
            for _ in range(3)]
    code, out = run_stats(tmp_path, write_table(tmp_path / "s_j_table_cat.csv", "s_j", rows))
    assert code == 0
    assert pd.read_csv(out / "pairs.csv").empty
    anova = pd.read_csv(out / "anova.csv", keep_default_na=False)
    assert len(anova) == 1 and anova.loc[0, "term"] == "" and anova.loc[0, "F"] == ""
    assert "zero residual variance" in anova.loc[0, "note"]
    assert "not computable: s_j at Mid: zero residual variance" in capsys.readouterr().err


def test_one_subject_is_not_computable():
    trials = pd.DataFrame({"subject": "S1", "modality": list(MODS) * 3, "target": "far",
                           "completion_time_s": np.linspace(1, 2, 12)})
    out = glm_tests(trials, trials.iloc[:0], metrics={"completion_time_s": ("trials", True)})
    assert list(out["test"]) == ["none"] and "at least 2 subjects" in out.loc[0, "note"]


def test_pairs_table_uses_the_authors_names_and_ours_for_the_rest():
    rng = np.random.default_rng(3)
    rows = [{"subject": f"S{s}", "modality": m, "target": "close", "completion_time_s": np.exp(rng.normal()),
             "terminal_error_m": np.exp(rng.normal()), "acromion_minus_c7_m": rng.normal()}
            for s in range(1, 4) for m in MODS for _ in range(2)]
    trials = pd.DataFrame(rows)
    metrics = {"completion_time_s": ("trials", True), "terminal_error_m": ("trials", True),
               "acromion_minus_c7_m": ("trials", False)}  # the scripts' shoulder displacement
    pairs = pairs_table(glm_tests(trials, trials.iloc[:0], metrics=metrics))
    assert tuple(pairs.columns) == PAIRS_COLUMNS
    assert set(pairs["metric"]) == {"time", "terminal_error_m", "d_sh"}
    assert set(pairs["target"]) == {"Close"} and len(pairs) == 3 * 6


def test_the_cli_model_choices_are_the_statistics_models():
    import argparse

    p = argparse.ArgumentParser()
    add_model_option(p)
    assert tuple(p._option_string_actions["--model"].choices) == tuple(MODELS)
    assert p.parse_args([]).model == "means"
    with pytest.raises(SynergyInputError, match="model: 'cells' is not one of means, trials"):
        table_tests({}, model="cells")


def test_stats_refuses_existing_outputs_without_force(tmp_path, capsys):
    table = write_table(tmp_path / "v_h_table_cat.csv", "v_h", synthetic_rows(reps=1))
    assert run_stats(tmp_path, table)[0] == 0
    capsys.readouterr()
    assert run_stats(tmp_path, table)[0] == 2
    assert one_error(capsys, "stats").endswith("pairs.csv: exists; pass --force to overwrite")
    assert run_stats(tmp_path, table, extra=["--force"])[0] == 0


# --- bad input: one line naming the file, the row and the column ------------------------------------

def _bad(tmp_path, capsys, name, metric, rows, header=None) -> str:
    path = tmp_path / name
    if header is None:
        write_table(path, metric, rows)
    else:
        path.write_text("\n".join([",".join(header), *(",".join(map(str, r)) for r in rows)]) + "\n")
    code, out = run_stats(tmp_path, path)
    assert code == 2 and not out.exists()
    line = one_error(capsys, "stats")
    assert str(path) in line
    return line


def test_a_missing_column_is_named(tmp_path, capsys):
    rows = [r[:1] + r[2:] for r in synthetic_rows(n_subjects=2, reps=2)]
    line = _bad(tmp_path, capsys, "d_c7_table_cat.csv", "d_c7", rows, header=["sub_num", "target", "d_c7"])
    assert "row 0 (line 1, the header), column 'case_nm' missing" in line


def test_a_subject_missing_one_modality_is_named(tmp_path, capsys):
    rows = [r for r in synthetic_rows(n_subjects=3, reps=2) if not (r[0] == 2 and r[1] == "TS")]
    line = _bad(tmp_path, capsys, "d_c7_table_cat.csv", "d_c7", rows)
    assert "sub_num 2 (first at row 9, line 10), column case_nm: no TS rows at target Far" in line


def test_a_cell_with_one_trial_is_named(tmp_path, capsys):
    rows = synthetic_rows(n_subjects=3, reps=3)
    del rows[16:18]  # subject 2, EP (rows 16-18): one of its three trials left
    line = _bad(tmp_path, capsys, "time_full_table_cat.csv", "time", rows)
    assert "row 16 (line 17), column time: the only trial of sub_num 2, EP, Far" in line


def test_a_non_numeric_value_is_named(tmp_path, capsys):
    rows = synthetic_rows(n_subjects=2, reps=2)
    rows[4][3] = "abc"
    line = _bad(tmp_path, capsys, "s_h_table_cat.csv", "s_h", rows)
    assert line.endswith("s_h_table_cat.csv: row 5 (line 6), column s_h: 'abc' is not a finite number")


@pytest.mark.parametrize(("field", "value", "expect"), [
    (0, "x", "column sub_num: 'x' is not a subject number"),
    (1, "EMG", "column case_nm: 'EMG' is not a modality; accepted AB, EP, TS, JS"),
    (2, "Low", "column target: 'Low' is not a target; accepted Close, Mid, Far, High"),
    (3, "", "column d_sh: '' is not a finite number"),
    (3, "nan", "column d_sh: 'nan' is not a finite number"),
])
def test_bad_keys_and_values_are_named(tmp_path, capsys, field, value, expect):
    rows = synthetic_rows(n_subjects=2, reps=2, log=False)
    rows[2][field] = value
    assert f"row 3 (line 4), {expect}" in _bad(tmp_path, capsys, "d_sh_table_cat.csv", "d_sh", rows)


def test_unknown_metric_and_empty_folder_are_errors(tmp_path, capsys):
    line = _bad(tmp_path, capsys, "foo_table_cat.csv", "foo", synthetic_rows(n_subjects=2, reps=2))
    assert "column 'foo': not one of the authors' metrics (time, d_c7, d_sh" in line
    (tmp_path / "empty").mkdir()
    assert run_stats(tmp_path, tmp_path / "empty")[0] == 2
    assert "no *_table_cat.csv file in this folder" in one_error(capsys, "stats")
    with pytest.raises(SynergyInputError, match="metric 'time' again"):
        rows = synthetic_rows(n_subjects=2, reps=2)
        read_tables([write_table(tmp_path / "a.csv", "time", rows), write_table(tmp_path / "b.csv", "time", rows)])


def test_every_pair_of_modalities_appears_once_per_metric_and_target(tmp_path):
    table = write_table(tmp_path / "v_j_table_cat.csv", "v_j", synthetic_rows(reps=1, targets=TARGETS))
    pairs = pairs_table(table_tests(read_tables([table])))
    for target in TARGETS:
        mine = pairs[pairs["target"] == target]
        assert sorted(zip(mine["a"], mine["b"], strict=True)) == sorted(itertools.combinations(MODS, 2))


def test_a_byte_order_mark_is_read_and_a_file_csv_cannot_parse_is_one_line(tmp_path, capsys):
    table = write_table(tmp_path / "d_c7_table_cat.csv", "d_c7", synthetic_rows(n_subjects=3, reps=2))
    table.write_bytes(b"\xef\xbb\xbf" + table.read_bytes())  # as a spreadsheet saves UTF-8
    assert read_tables([table])["d_c7"][0]["subject"].nunique() == 3
    table.write_bytes(table.read_bytes().replace(b"AB,Far", b"AB" + b"x" * 200_000 + b",Far", 1))
    assert run_stats(tmp_path, table)[0] == 2
    assert "d_c7_table_cat.csv: line 2: not a CSV table (field larger than field limit" in one_error(capsys, "stats")


def test_analyze_takes_the_model_by_name(tmp_path, capsys):
    data = Path(__file__).resolve().parent / "data" / "vrproep"  # one subject
    stats = {}
    for model in ("means", "trials"):
        out = tmp_path / model
        assert main(["analyze", str(data), "-o", str(out), "--no-cache", "--model", model]) == 0
        assert f"model {model};" in capsys.readouterr().out
        stats[model] = pd.read_csv(out / "stats.csv", keep_default_na=False)
        assert tuple(pd.read_csv(out / "pairs.csv").columns) == PAIRS_COLUMNS
    assert (stats["means"]["test"] == "none").all()  # one subject: no cell-means model
    assert stats["means"]["note"].str.contains("at least 2 subjects").any()
    one_way = stats["trials"][stats["trials"]["test"] != "none"]
    assert len(one_way) and (one_way["model"] == "y ~ C(modality)").all()

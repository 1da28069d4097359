"""The claims' formulas on tables whose answer is known by hand: the trunk reduction of the
compensation above able-bodied, the pooled "lowest" of a sentence that names no target, the
authors' learning slopes, the joint range, the claims the logs cannot test, and the missing logs
named against the protocol's sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toolkit.analysis.dataset import AnalysisResult
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.report.claims import evaluate_claims, load_claims
from toolkit.report.coverage import missing_logs
from toolkit.viz.figures import first_set_slopes

AUTHORS = Path(__file__).resolve().parents[2] / "shared" / "data" / "authors-analysis"
NO_STATS = pd.DataFrame(columns=["metric", "target", "test", "note", "group1", "group2", "statistic", "p_value",
                                 "transform", "significant"])


def _result(summary_rows: list[dict], trials: pd.DataFrame | None = None, mean_paths=None) -> AnalysisResult:
    summary = pd.DataFrame(summary_rows)
    if trials is None:
        trials = summary[["subject", "modality", "target", "group"]].assign(session=3, iteration=1)
    return AnalysisResult(trials=trials, summary=summary, mean_paths=mean_paths or {})


def _claim(claim_id: str) -> dict:
    return next(c for c in load_claims() if c["claim_id"] == claim_id)


def _cells(column: str, values: dict[str, list[float]], target: str = "mid") -> list[dict]:
    """Population summary rows: subject S<k>'s ``column`` is ``values[modality][k-1]``."""
    return [{"subject": f"S{k + 1}", "modality": m, "target": target, "group": "population", "n_trials": 10,
             column: v} for m, vs in values.items() for k, v in enumerate(vs)]


def test_trunk_reduction_is_of_the_compensation_above_able_bodied():
    # AB 0.05, EP 0.10, TS 0.07 (means of two subjects): TS removes 60 % of EP's excess over AB;
    # the old 1 - TS / EP would say 30 %.
    rows = _cells("c7_displacement_m", {"AB": [0.04, 0.06], "EP": [0.09, 0.11], "TS": [0.06, 0.08],
                                        "JS": [0.09, 0.11]})
    claim = _claim("C40")
    assert claim["baseline"] == "AB"
    got = evaluate_claims([claim], _result(rows), NO_STATS).iloc[0]
    assert got["measured_value"] == "60.0%" and got["verdict"] == "reproduced"
    assert "mean(TS) - mean(AB)" in got["comparison"]
    plain = {k: v for k, v in claim.items() if k != "baseline"}
    assert evaluate_claims([plain], _result(rows), NO_STATS).iloc[0]["measured_value"] == "30.0%"


def test_trunk_reductions_on_the_authors_tables_are_the_issues_numbers():
    table = AUTHORS / "Population" / "d_c7_table_cat.csv"
    if not table.is_file():
        pytest.skip("authors' tables not present")
    t = pd.read_csv(table)
    cells = t.groupby(["sub_num", "case_nm", "target"])["d_c7"].mean().reset_index()
    rows = [{"subject": f"S{r.sub_num}", "modality": r.case_nm, "target": r.target.lower(), "group": "population",
             "n_trials": 10, "c7_displacement_m": r.d_c7} for r in cells.itertuples()]
    result = _result(rows)
    got = evaluate_claims([_claim(c) for c in ("C40", "C41", "C42", "C43")], result, NO_STATS)
    assert list(got["measured_value"]) == ["59.1%", "44.6%", "67.5%", "67.7%"]
    assert list(got["verdict"]) == ["reproduced", "reproduced", "reproduced", "reproduced"]


def test_an_equal_baseline_is_not_comparable_not_a_division_by_zero():
    rows = _cells("c7_displacement_m", {"AB": [0.05, 0.05], "EP": [0.05, 0.05], "TS": [0.06, 0.08],
                                        "JS": [0.09, 0.11]})
    got = evaluate_claims([_claim("C40")], _result(rows), NO_STATS).iloc[0]
    assert got["verdict"] == "not comparable" and "no compensation" in got["reason"]


def test_lowest_without_a_target_is_the_mean_over_the_targets():
    # TS is lowest at three targets but not overall (EP is far lower at Close): the sentence
    # names no target, so the verdict follows the mean over the targets, not each target.
    values = {"close": (0.01, 0.30, 0.30), "mid": (0.10, 0.05, 0.10), "far": (0.10, 0.05, 0.10),
              "high": (0.10, 0.05, 0.10)}
    rows = []
    for t, (ep, ts, js) in values.items():
        rows += _cells("c7_displacement_m", {"AB": [0.0, 0.0], "EP": [ep, ep], "TS": [ts, ts], "JS": [js, js]}, t)
    claim = _claim("C34")
    assert claim["pooled"] and claim["targets"] == list(TARGETS)
    got = evaluate_claims([claim], _result(rows), NO_STATS).iloc[0]
    assert got["verdict"] == "not reproduced" and "lowest EP (0.0775)" in got["measured_value"]


def test_terminal_error_claims_cannot_be_tested_and_say_why():
    rows = _cells("terminal_error_m", {m: [0.01, 0.02] for m in MODALITIES}, "far")
    got = evaluate_claims([_claim("C08"), _claim("C09")], _result(rows), NO_STATS)
    assert (got["verdict"] == "not comparable").all()
    assert got["reason"].str.contains("AB's error small by construction").all()
    assert "within 4 cm" in got.loc[1, "reason"]


def _learning_trials(slope: dict[str, float], subjects=("S1", "S2"), sessions=(1, 2, 3)) -> pd.DataFrame:
    """Completion times rising or falling linearly over each set's 10 iterations per target."""
    rows = []
    for s in subjects:
        for m in MODALITIES:
            for k in sessions:
                for j, t in enumerate(TARGETS):
                    for rank in range(1, 11):
                        rows.append({"subject": s, "modality": m, "target": t, "group": "population",
                                     "session": k, "iteration": (rank - 1) * 4 + j + 1,
                                     "completion_time_s": 5.0 + slope[m] * rank + (0.3 if s == "S2" else 0.0)})
    return pd.DataFrame(rows)


def test_learning_slopes_are_the_authors_regression_over_the_first_set():
    trials = _learning_trials({"AB": -0.01, "EP": -0.2, "TS": -0.1, "JS": 0.05})
    fits, lacking = first_set_slopes(trials, "completion_time_s")
    assert lacking == [] and len(fits) == 16
    assert fits.set_index(["modality", "target"]).loc[("EP", "far"), "slope"] == pytest.approx(-0.2)
    assert fits.set_index(["modality", "target"]).loc[("EP", "far"), "intercept"] == pytest.approx(5.15)
    summary = trials.groupby(["subject", "modality", "target", "group"], as_index=False)["completion_time_s"].median()
    claim = _claim("C47")
    got = evaluate_claims([claim], _result(summary.to_dict("records"), trials), NO_STATS).iloc[0]
    assert got["verdict"] == "not reproduced"  # JS rises
    trials = _learning_trials({"AB": -0.01, "EP": -0.2, "TS": -0.1, "JS": -0.05})
    got = evaluate_claims([claim], _result(summary.to_dict("records"), trials), NO_STATS).iloc[0]
    assert got["verdict"] == "reproduced"


def test_learning_slopes_need_every_subjects_first_set():
    trials = pd.concat([_learning_trials({m: -0.1 for m in MODALITIES}, ("S1",)),
                        _learning_trials({m: -0.1 for m in MODALITIES}, ("S2",), sessions=(3,))])
    summary = trials.groupby(["subject", "modality", "target", "group"], as_index=False)["completion_time_s"].median()
    got = evaluate_claims([_claim("C47")], _result(summary.to_dict("records"), trials), NO_STATS).iloc[0]
    assert got["verdict"] == "not comparable" and "absent for S2" in got["reason"]
    assert "EP far: -0.1/iteration" in got["measured_value"]  # shown on S1


def test_the_authors_population_slopes_follow_from_their_complete_tables():
    table = AUTHORS / "Population" / "time_complete.csv"
    if not table.is_file():
        pytest.skip("authors' tables not present")
    t = pd.read_csv(table)
    trials = pd.DataFrame({"subject": "S" + t["sub_num"].astype(str), "modality": t["case_nm"],
                           "target": t["target"].str.lower(), "group": "population",
                           "session": (t["iteration"] - 1) // 10 + 1, "iteration": t["iteration"],
                           "completion_time_s": t["time"]})
    fits, _ = first_set_slopes(trials, "completion_time_s")
    ref = pd.read_csv(AUTHORS / "Population" / "time_table.csv").set_index("target")
    for r in fits.itertuples():
        assert r.slope == pytest.approx(ref.loc[r.target.capitalize(), f"{r.modality.lower()}_slope"], abs=1e-5)
        # the authors number the first set 21-30: their intercept is ours moved by 20 iterations
        assert r.intercept - 20 * r.slope == pytest.approx(
            ref.loc[r.target.capitalize(), f"{r.modality.lower()}_inter"], abs=1e-3)


def test_widest_joint_range_reads_the_mean_joint_paths():
    s = np.linspace(0, 1, 50)
    paths = {}
    for subject in ("S1", "S2"):
        for m, scale in zip(MODALITIES, (1.0, 1.1, 1.5, 1.2), strict=True):
            joint = np.column_stack([scale * s, 0.8 * scale * s])
            paths[(subject, m, "far")] = (np.zeros((50, 3)), joint)
    rows = _cells("completion_time_s", {m: [1.0, 1.0] for m in MODALITIES}, "far")
    got = evaluate_claims([_claim("C50")], _result(rows, mean_paths=paths), NO_STATS).iloc[0]
    assert got["verdict"] == "reproduced"
    assert f"far shoulder: widest TS ({np.degrees(1.5):.0f} deg)" in got["measured_value"]


def test_missing_logs_are_named_against_the_protocols_sequence(tmp_path):
    rows = [{"subject": "S15", "modality": m, "target": TARGETS[(i - 1) % 4], "session": k, "iteration": i,
             "group": "population"}
            for m in MODALITIES for k in (1, 2, 3) for i in range(1, 41) if (m, k, i) != ("EP", 2, 25)]
    rows += [{"subject": "S3", "modality": m, "target": TARGETS[(i - 1) % 4], "session": 3, "iteration": i,
              "group": "population"} for m in MODALITIES for i in range(1, 41) if (m, i) != ("TS", 40)]
    trials = pd.DataFrame(rows)
    bad = tmp_path / "Raw" / "S3" / "Data" / "Jac" / "Motion" / "session_3" / "i_40.csv"
    result = AnalysisResult(trials=trials, summary=pd.DataFrame(), skipped=[(bad, "empty file")])
    assert missing_logs(result) == [
        "S15 EP session_2: log(s) i_25 missing (1 of 40).",
        "S3 AB EP TS JS: set(s) session_1, session_2 absent (80 logs per modality); only session_3 analysed.",
        "S3 TS session_3: log(s) i_40 skipped as unreadable.",
    ]

"""The ``scripts`` definitions against the authors' own tables, trial by trial, on the real logs
of S1-S9 (``../shared``; skipped without it, failed under CI where it is always laid), and the
tables ``synergy analyze`` exports in the authors' format (``paper_tables/``).

Rows are matched by subject, modality, target and trial order (the authors' rows of a cell keep
the order of the logs of ``session_3``, by file index; ours: the last 10 trials by session and
iteration). What is reached is in docs/analysis.md ("The authors' tables, trial by trial"):
every table but the joint smoothness is exact to the tables' rounding; the input of the tables'
joint smoothness (``CalculateSmoothnessPerIteration``) is not published, and the best found leaves
it short of exact.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.conftest import require_shared
from toolkit.analysis.definitions import column_for
from toolkit.analysis.paper_tables import EXPORTS, paper_tables
from toolkit.analysis.stats import AUTHORS_NAMES, SCRIPTS_METRICS, STAT_METRICS
from toolkit.cli import main

SUBJECTS = [f"S{n}" for n in range(1, 10)]
SOURCES = {**STAT_METRICS, **SCRIPTS_METRICS}
# authors' file -> (their metric, our scripts column, the table it is in)
COLUMNS = {name: (AUTHORS_NAMES[paper], column_for(paper, "scripts"), SOURCES[column_for(paper, "scripts")][0])
           for name, paper in EXPORTS}


@pytest.fixture(scope="module")
def analysed(tmp_path_factory, shared_analysis):
    """The output folder of ``synergy analyze`` on S1-S9 with the scripts' definitions (the trials
    from the session's cache of the shared logs; tables only: no test here reads a figure)."""
    raw = require_shared("data", "vrproep")
    out = shared_analysis[1](tmp_path_factory.mktemp("s1-s9"))
    assert main(["analyze", str(raw), "-o", str(out), "--subjects", ",".join(SUBJECTS), "--no-figures",
                 "--definitions", "scripts"]) == 0
    return out


def _authors(name: str) -> pd.DataFrame:
    theirs = pd.read_csv(require_shared("data", "authors-analysis", "Population") / name)
    return theirs[theirs["sub_num"] <= len(SUBJECTS)].reset_index(drop=True)


@pytest.fixture(scope="module")
def matched(analysed):
    """Authors' file -> (their values, ours), row for row."""
    keys = ["subject", "modality", "target"]
    trials = pd.read_csv(analysed / "trials.csv")
    trials = trials[trials["in_last_10"]].sort_values(["session", "iteration"], kind="stable")
    trials = trials.assign(k=trials.groupby(keys).cumcount())
    summary = pd.read_csv(analysed / "summary.csv").assign(k=0)
    out = {}
    for name, (metric, column, source) in COLUMNS.items():
        theirs = _authors(name)
        theirs = theirs.assign(subject="S" + theirs["sub_num"].astype(str), modality=theirs["case_nm"],
                               target=theirs["target"].str.lower(),
                               k=theirs.groupby(["sub_num", "case_nm", "target"]).cumcount())
        ours = trials if source == "trials" else summary
        both = theirs.merge(ours[[*keys, "k", column]], on=[*keys, "k"], how="left", validate="one_to_one")
        assert both[column].notna().all(), f"{name}: rows without a trial of ours"
        out[name] = (both[metric].to_numpy(), both[column].to_numpy())
    return out


def _agreement(theirs: np.ndarray, ours: np.ndarray) -> tuple[float, float, float]:
    """(correlation, median relative difference, median absolute difference)."""
    d = np.abs(ours - theirs)
    return float(np.corrcoef(ours, theirs)[0, 1]), float(np.median(d / np.abs(theirs))), float(np.median(d))


@pytest.mark.parametrize("name", ["time_full_table_cat.csv", "d_c7_table_cat.csv", "d_sh_table_cat.csv",
                                  "v_j_table_cat.csv", "v_h_table_cat.csv", "hdiff_full_table_cat.csv",
                                  "s_h_table_cat.csv"])
def test_exact_metrics_match_the_tables_to_their_rounding(matched, name):
    theirs, ours = matched[name]
    # the tables carry 5 significant digits; time is the log's own last time stamp
    np.testing.assert_allclose(ours, theirs, rtol=1e-4, atol=6e-5)


# What the best input found reaches (docs/analysis.md), with a small margin: (r, median abs. diff).
# Short of the target (r >= 0.95 and <= 0.03): CalculateSmoothnessPerIteration is unpublished.
REACHED = {
    "s_j_table_cat.csv": (0.91, 0.095),
}


@pytest.mark.parametrize("name", sorted(REACHED))
def test_reconstructed_metrics_agree_with_the_tables(matched, name):
    theirs, ours = matched[name]
    r, rel, absolute = _agreement(theirs, ours)
    min_r, max_median = REACHED[name]
    assert r >= min_r, (name, r)
    assert absolute <= max_median, (name, rel, absolute)


def test_exported_tables_have_the_authors_files_columns_and_row_order(analysed, matched):
    folder = analysed / "paper_tables" / "Population"
    assert sorted(p.name for p in folder.iterdir()) == sorted(name for name, _ in EXPORTS)
    assert not (analysed / "paper_tables" / "CaseStudy").exists()  # S1-S9 are all able-bodied
    for name, _ in EXPORTS:
        ours, theirs = pd.read_csv(folder / name), _authors(name)
        assert list(ours.columns) == list(theirs.columns), name
        # the same rows in the same order: a researcher's notebook indexing the authors' tables works
        pd.testing.assert_frame_equal(ours.iloc[:, :3], theirs.iloc[:, :3], check_dtype=False)
        np.testing.assert_allclose(ours.iloc[:, 3], matched[name][1], rtol=1e-9)


def test_stats_on_the_exported_tables_gives_the_pairs_of_the_analysis(analysed, tmp_path, capsys):
    assert main(["stats", str(analysed / "paper_tables" / "Population"), "-o", str(tmp_path)]) == 0
    capsys.readouterr()
    from_tables = pd.read_csv(tmp_path / "pairs.csv")
    from_analysis = pd.read_csv(analysed / "pairs.csv")
    from_analysis = from_analysis[from_analysis["metric"].isin(set(from_tables["metric"]))]
    keys = ["metric", "target", "a", "b"]
    both = from_tables.merge(from_analysis, on=keys, how="outer", suffixes=("_tables", "_analysis"),
                             validate="one_to_one", indicator=True)
    # 8 metrics x 4 targets x 6 pairs of modalities, but h_diff (no AB) has 3 pairs
    assert (both["_merge"] == "both").all() and len(both) == 7 * 4 * 6 + 4 * 3
    assert (both["significant_tables"] == both["significant_analysis"]).all()
    np.testing.assert_allclose(both["estimate_tables"], both["estimate_analysis"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(both["p_adj_tables"], both["p_adj_analysis"], rtol=1e-5, atol=1e-9)


def _frames():
    """A two-subject analysis (one able-bodied, one case study) with one trial too many per cell
    and two sessions, as the summary and trial tables of ``analyze``."""
    rows, cells = [], []
    for subject, group in (("S10", "population"), ("S2", "case study")):
        for modality in ("JS", "AB", "TS", "EP"):
            for target in ("high", "close", "far", "mid"):
                for session, iteration in ((2, 3), (1, 7), (2, 1)):
                    rows.append({"subject": subject, "modality": modality, "target": target, "session": session,
                                 "iteration": iteration, "in_last_10": (session, iteration) != (1, 7),
                                 "group": group, "completion_time_s": 10 * session + iteration,
                                 "hand_path_difference_iter": np.nan if modality == "AB" else 1.0})
                cells.append({"subject": subject, "modality": modality, "target": target, "group": group,
                              "hand_path_variability": 0.1, "hand_path_difference": np.nan if modality == "AB"
                              else 2.0})
    return pd.DataFrame(rows), pd.DataFrame(cells)


def test_paper_tables_order_rows_as_the_authors_and_split_the_groups():
    trials, summary = _frames()
    for col in ("c7_displacement_m", "acromion_displacement_m", "hand_sparc", "joint_sparc"):
        trials[col] = 1.0
    summary["joint_path_variability_rad"] = 0.2
    tables = paper_tables(trials, summary, definitions="paper")
    assert set(tables) == {f"{g}/{name}" for g in ("Population", "CaseStudy") for name, _ in EXPORTS}
    time = tables["Population/time_full_table_cat.csv"]
    assert list(time.columns) == ["sub_num", "case_nm", "target", "time"]
    assert time["sub_num"].eq(10).all()
    assert list(time["target"].drop_duplicates()) == ["Close", "Mid", "Far", "High"]
    assert list(time["case_nm"].iloc[:8]) == ["AB", "AB", "EP", "EP", "TS", "TS", "JS", "JS"]
    assert list(time["time"].iloc[:2]) == [21, 23]  # the last trials, by session and iteration
    assert tables["CaseStudy/time_full_table_cat.csv"]["sub_num"].eq(2).all()
    for name in ("hdiff_full_table_cat.csv",):  # per cell under the paper's definitions; no AB rows
        h = tables[f"Population/{name}"]
        assert list(h.columns)[-1] == "h_diff" and "AB" not in set(h["case_nm"]) and len(h) == 12
    scripts = paper_tables(trials, summary, definitions="paper,path_difference=scripts")
    assert len(scripts["Population/hdiff_full_table_cat.csv"]) == 3 * 4 * 2  # per trial, EP/TS/JS only

"""The ``scripts`` definitions against the authors' own tables, trial by trial, on the real logs
of S1-S9 (``../shared``; skipped without it, failed under CI where it is always laid).

Rows are matched by subject, modality, target and trial order (the authors' rows of a cell keep
the order of the logs of ``session_3``, by file index; ours: the last 10 trials by session and
iteration). What is reached, and why some tolerances are loose, is in docs/analysis.md ("The
authors' tables, trial by trial"): time, C7, shoulder and joint path variability are exact to
the tables' rounding; the planar hand path (``NormalizePaths``) and the tables' smoothness inputs
are not published, and the best reconstruction found leaves the rest short of exact.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.conftest import require_shared
from toolkit.analysis.dataset import analyze

SUBJECTS = [f"S{n}" for n in range(1, 10)]
# authors' file and metric -> (our column, table, exact?)
COLUMNS = {
    "time_full_table_cat.csv": ("time", "completion_time_s", "trials"),
    "d_c7_table_cat.csv": ("d_c7", "c7_displacement_m", "trials"),
    "d_sh_table_cat.csv": ("d_sh", "acromion_minus_c7_m", "trials"),
    "s_h_table_cat.csv": ("s_h", "hand_sparc_scripts", "trials"),
    "s_j_table_cat.csv": ("s_j", "joint_sparc_scripts", "trials"),
    "v_h_table_cat.csv": ("v_h", "hand_path_variability_xy", "summary"),
    "v_j_table_cat.csv": ("v_j", "joint_path_variability_xy_rad", "summary"),
    "hdiff_full_table_cat.csv": ("h_diff", "hand_path_difference_iter", "trials"),
}


@pytest.fixture(scope="module")
def matched(tmp_path_factory):
    """Authors' file -> (their values, ours), row for row."""
    raw = require_shared("data", "vrproep")
    tables = require_shared("data", "authors-analysis", "Population")
    result = analyze(raw, subjects=SUBJECTS, cache_dir=tmp_path_factory.mktemp("cache"))
    keys = ["subject", "modality", "target"]
    trials = result.trials[result.trials["in_last_10"]].sort_values(["session", "iteration"], kind="stable")
    trials = trials.assign(k=trials.groupby(keys).cumcount())
    summary = result.summary.assign(k=0)
    out = {}
    for name, (metric, column, source) in COLUMNS.items():
        theirs = pd.read_csv(tables / name)
        theirs = theirs[theirs["sub_num"] <= len(SUBJECTS)]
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
                                  "v_j_table_cat.csv"])
def test_exact_metrics_match_the_tables_to_their_rounding(matched, name):
    theirs, ours = matched[name]
    # the tables carry 5 significant digits; time is the log's own last time stamp
    np.testing.assert_allclose(ours, theirs, rtol=1e-4, atol=6e-5)


# What the best reconstruction reaches (docs/analysis.md), with a small margin: (r, median rel. diff)
# for the path metrics, (r, median abs. diff) for smoothness. Short of the targets (r >= 0.97
# and <= 3 %; r >= 0.95 and <= 0.03): NormalizePaths and CalculateSmoothnessPerIteration are unpublished.
REACHED = {
    "v_h_table_cat.csv": (0.93, 0.15),
    "hdiff_full_table_cat.csv": (0.92, 0.24),
    "s_h_table_cat.csv": (0.96, 0.08),
    "s_j_table_cat.csv": (0.90, 0.10),
}


@pytest.mark.parametrize("name", sorted(REACHED))
def test_reconstructed_metrics_agree_with_the_tables(matched, name):
    theirs, ours = matched[name]
    r, rel, absolute = _agreement(theirs, ours)
    min_r, max_median = REACHED[name]
    assert r >= min_r, (name, r)
    assert (absolute if name.startswith("s_") else rel) <= max_median, (name, rel, absolute)

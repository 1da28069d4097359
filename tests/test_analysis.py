"""Analysis of recorded trials: per-trial values against independent recomputation from the CSV
files, summary aggregates, the cache, bad input, the CLI and its figures."""

from __future__ import annotations

import csv
import math
import shutil
import statistics
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import require_shared
from toolkit.analysis.dataset import analyze, print_progress
from toolkit.analysis.tables import TRIAL_COLUMNS
from toolkit.cli import main
from toolkit.errors import LogFormatError
from toolkit.viz.figures import FIGURES, figure_data, figure_files, plot_summary
from toolkit.viz.publication import FORMATS

HERE = Path(__file__).resolve().parent
SMALL = HERE / "data" / "vrproep"
STABLE = ("subject", "modality", "target", "session", "iteration", "completion_time_s", "release_time_s",
          "terminal_error_m", "hand_sparc", "c7_displacement_m", "acromion_displacement_m")
FOLDER = {"Able": "AB", "EMG": "EP", "Jac": "TS", "Lin": "JS"}
TARGET = ["close", "mid", "far", "high"]


def shared_root() -> Path:
    return require_shared("data", "vrproep")


_ENDS: dict = {}


def read_ends(path: Path) -> tuple[dict[str, str], dict[str, str], int]:
    """The first and last rows of a log (by the header's names, parsed with the csv module) and its
    row count (its lines, blank ones skipped as ``csv.DictReader`` does: a log's numeric fields hold
    no line break); a log is read once per session."""
    if path not in _ENDS:
        with open(path, newline="") as fh:
            lines = [line for line in fh if line.rstrip("\r\n")]
        header, first, last = (next(csv.reader([line])) for line in (lines[0], lines[1], lines[-1]))
        _ENDS[path] = dict(zip(header, first, strict=True)), dict(zip(header, last, strict=True)), len(lines) - 1
    return _ENDS[path]


def point(row: dict[str, str], suffix: str) -> tuple[float, float, float]:
    return tuple(float(row[f"{c}{suffix}"]) for c in "xyz")


@pytest.fixture(scope="module")
def shared_result(shared_analysis):
    return shared_analysis[0]


# --- the shared S1 data, end to end --------------------------------------------------------

@pytest.mark.realdata
def test_trials_table_starts_with_the_stable_schema(shared_result):
    assert tuple(shared_result.trials.columns[: len(STABLE)]) == STABLE
    assert tuple(shared_result.trials.columns) == TRIAL_COLUMNS
    assert len(shared_result.trials) == len(list(shared_root().glob("Raw/*/Data/*/Motion/session_*/i_*.csv")))


@pytest.mark.realdata
def test_per_trial_values_match_a_recomputation_with_the_csv_module(shared_result):
    trials = shared_result.trials.set_index("file")
    checked = 0
    for path in sorted(shared_root().glob("Raw/*/Data/*/Motion/session_*/i_*.csv")):
        first, last, n_rows = read_ends(path)
        got = trials.loc[str(path)]
        assert got["modality"] == FOLDER[path.parts[-4]]
        assert got["subject"] == path.parts[-6]
        assert got["session"] == int(path.parent.name.split("_")[1])
        assert got["iteration"] == int(path.stem.split("_")[1])
        assert got["target"] == TARGET[int(first["loc"])]
        assert got["completion_time_s"] == pytest.approx(float(last["t"]) - float(first["t"]), abs=1e-12)
        assert got["c7_displacement_m"] == pytest.approx(math.dist(point(first, "UB"), point(last, "UB")),
                                                         abs=1e-12)
        assert got["acromion_displacement_m"] == pytest.approx(
            math.dist(point(first, "SH"), point(last, "SH")), abs=1e-12)
        assert got["n_samples"] == n_rows
        checked += 1
    assert checked == len(trials) > 0  # every analysed trial was recomputed


@pytest.mark.realdata
def test_terminal_error_is_distance_to_the_median_ab_end_point_of_the_target(shared_result):
    ends: dict[str, list] = {t: [] for t in TARGET}
    for path in shared_root().glob("Raw/S1/Data/Able/Motion/session_3/i_*.csv"):
        first, last, _ = read_ends(path)
        ends[TARGET[int(first["loc"])]].append(point(last, "Hand"))
    p_d = {t: tuple(statistics.median(e[k] for e in v) for k in range(3)) for t, v in ends.items()}
    trials = shared_result.trials.set_index("file")
    for path in shared_root().glob("Raw/S1/Data/*/Motion/session_3/i_*.csv"):
        first, last, _ = read_ends(path)
        target = TARGET[int(first["loc"])]
        expected = math.dist(point(last, "Hand"), p_d[target])
        assert trials.loc[str(path), "terminal_error_m"] == pytest.approx(expected, abs=1e-12)


@pytest.mark.realdata
def test_release_is_detected_about_0_3_s_before_the_end_of_most_logs(shared_result):
    trials = shared_result.trials
    assert trials["release_detected"].mean() > 0.8
    tail = (trials["completion_time_s"] - trials["release_time_s"]).dropna()
    assert tail.median() == pytest.approx(0.3, abs=0.05)
    assert (tail > 0).all()


@pytest.mark.realdata
def test_summary_uses_medians_of_time_and_means_of_displacement_over_the_last_10(shared_result):
    trials, summary = shared_result.trials, shared_result.summary
    groups = trials.groupby(["subject", "modality", "target"])
    assert len(summary) == groups.ngroups
    for _, row in summary.iterrows():
        group = groups.get_group((row["subject"], row["modality"], row["target"]))
        # The last 10 by (session, iteration): the paper's last set.
        expected = group.sort_values(["session", "iteration"]).tail(10)
        sub = group[group["in_last_10"]]
        assert sorted(sub["file"]) == sorted(expected["file"])
        assert row["n_trials"] == len(sub) == min(10, len(group))
        assert row["completion_time_s"] == pytest.approx(statistics.median(sub["completion_time_s"]), abs=1e-12)
        assert row["c7_displacement_m"] == pytest.approx(statistics.fmean(sub["c7_displacement_m"]), abs=1e-12)
    ab = summary["modality"] == "AB"
    assert summary.loc[ab, "hand_path_difference"].isna().all()
    assert (summary.loc[~ab, "hand_path_difference"] > 0).all()
    assert (summary["hand_path_variability"] > 0).all()


@pytest.mark.realdata
def test_mean_joint_path_starts_at_the_logged_shoulder_and_elbow_angles(shared_result):
    # Resampling keeps the first sample: the mean path's start is the mean of the logged starts.
    for folder, modality in FOLDER.items():
        for target in ("far", "high"):
            q_s, q_e = [], []
            for path in shared_root().glob(f"Raw/S1/Data/{folder}/Motion/session_3/i_*.csv"):
                r = read_ends(path)[0]
                if TARGET[int(r["loc"])] != target:
                    continue
                q_s.append(math.remainder(float(r["gUA"]) + math.pi / 2, 2 * math.pi))
                if modality == "AB":
                    q_e.append(math.remainder(float(r["gE"]) - float(r["gUA"]) - math.pi, 2 * math.pi))
                else:
                    q_e.append(-float(r["qE"]))
            joint = shared_result.mean_paths[("S1", modality, target)][1]
            assert joint[0, 0] == pytest.approx(statistics.fmean(q_s), abs=1e-9)
            assert joint[0, 1] == pytest.approx(statistics.fmean(q_e), abs=1e-9)


@pytest.mark.realdata
def test_normalised_mean_hand_paths_run_from_origin_to_unit_x(shared_result):
    for hand, _ in shared_result.mean_paths.values():
        np.testing.assert_allclose(hand[0], 0, atol=1e-12)
        np.testing.assert_allclose(hand[-1], [1, 0, 0], atol=1e-12)


@pytest.mark.realdata
def test_cli_analyze_on_shared_data_writes_the_tables(tmp_path, shared_analysis):
    # The trials from the session's cache, no figures: every figure file analyze writes is checked in
    # test_cli_processes_option_gives_the_same_tables, and test_report draws them on the shared data.
    out = shared_analysis[1](tmp_path / "results")
    assert main(["analyze", str(shared_root()), "-o", str(out), "--no-figures"]) == 0
    for name in ("trials.csv", "summary.csv", "stats.csv", "pairs.csv"):
        assert (out / name).stat().st_size > 0
    # the paper's model on S1-S9: cell means, (4 - 1) x (9 - 1) residual df; pairs.csv in the authors' names
    stats = pd.read_csv(out / "stats.csv")
    tukey = stats[(stats["test"] == "tukey") & (stats["metric"] == "c7_displacement_m")]
    assert len(tukey) == 24 and (tukey["df"] == 24).all() and tukey["model"].str.startswith("cell means").all()
    pairs = pd.read_csv(out / "pairs.csv")
    assert list(pairs.columns) == ["metric", "target", "a", "b", "estimate", "p_adj", "significant"]
    assert {"time", "d_c7", "d_sh", "s_h", "s_j", "v_h", "v_j", "h_diff", "terminal_error_m"} <= set(pairs["metric"])
    assert len(pairs) == (stats["test"] == "tukey").sum()
    summary = pd.read_csv(out / "summary.csv")
    for subject, rows in summary[summary["target"] == "far"].groupby("subject"):
        far = rows.set_index("modality")
        assert far.loc["AB", "completion_time_s"] < far.loc[["EP", "TS", "JS"], "completion_time_s"].min(), subject


# --- small copies, cache, CLI --------------------------------------------------------------

@pytest.fixture()
def small_tree(tmp_path) -> Path:
    root = tmp_path / "vrproep"
    shutil.copytree(SMALL, root)
    return root


def test_small_tree_is_analysed_and_progress_reaches_the_total(small_tree):
    calls = []
    result = analyze(small_tree, progress=lambda done, total: calls.append((done, total)))
    assert len(result.trials) == 6
    assert calls[-1] == (6, 6)
    assert set(result.trials["modality"]) == {"AB", "EP", "TS", "JS"}


def test_cached_rerun_gives_identical_tables_and_recomputes_changed_files(small_tree, tmp_path):
    cache = tmp_path / "cache"
    first = analyze(small_tree, cache_dir=cache)
    second = analyze(small_tree, cache_dir=cache)
    assert first.cache_hits == 0 and second.cache_hits == 6
    pd.testing.assert_frame_equal(first.trials, second.trials)
    pd.testing.assert_frame_equal(first.summary, second.summary)
    # Change one file (drop its last row): its key changes, it is recomputed.
    path = next(small_tree.glob("Raw/S1/Data/Jac/Motion/session_3/i_1.csv"))
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-1]))
    third = analyze(small_tree, cache_dir=cache)
    assert third.cache_hits == 5
    row = third.trials.set_index("file").loc[str(path)]
    assert row["n_samples"] == len(lines) - 2


def test_corrupt_cache_is_ignored_and_rewritten(small_tree, tmp_path):
    cache = tmp_path / "cache"
    first = analyze(small_tree, cache_dir=cache)
    (npz,) = cache.glob("*.npz")
    npz.write_bytes(b"not a zip file")
    again = analyze(small_tree, cache_dir=cache)
    assert again.cache_hits == 0
    pd.testing.assert_frame_equal(first.trials, again.trials)
    assert analyze(small_tree, cache_dir=cache).cache_hits == 6


@pytest.fixture(scope="module")
def small_figures(tmp_path_factory):
    """``(summary, drawn)``: the small tree's summary and its figures drawn in this process."""
    summary = analyze(SMALL).summary
    return summary, plot_summary(summary, tmp_path_factory.mktemp("figures") / "one")


def test_figures_plot_exactly_the_summary_values(small_figures):
    summary, drawn = small_figures
    for name, column in figure_files().items():  # the column each figure draws by default
        info = drawn[name]
        assert info["path"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        for _, row in summary.iterrows():
            i = ["AB", "EP", "TS", "JS"].index(row["modality"])
            j = TARGET.index(row["target"])
            if not np.isnan(row[column]):  # path differences are not defined for AB
                assert info["mean"][i, j] == row[column]
        mean, _ = figure_data(summary, column)
        np.testing.assert_array_equal(mean, info["mean"])


def test_figures_drawn_in_worker_processes_are_the_same_files(small_figures, tmp_path):
    summary, serial = small_figures
    parallel = plot_summary(summary, tmp_path / "two", workers=2)
    assert list(parallel) == list(serial) == list(FIGURES)
    for name, info in parallel.items():
        assert "figure" not in info and "figure" in serial[name]
        assert info["path"] == tmp_path / "two" / f"{name}.png"
        assert info["path"].read_bytes() == serial[name]["path"].read_bytes()
        np.testing.assert_array_equal(info["mean"], serial[name]["mean"])
        assert info["marks"] == serial[name]["marks"]


def test_cli_refuses_to_overwrite_without_force(small_tree, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "completion_time.png").write_bytes(b"mine")  # --no-figures: an earlier figure is not in the way
    assert main(["analyze", str(small_tree), "-o", str(out), "--no-cache", "--no-figures"]) == 0
    assert not (out / ".cache").exists()
    assert [p.name for p in out.glob("*.png")] == ["completion_time.png"]  # the tables only
    assert (out / "completion_time.png").read_bytes() == b"mine"
    before = (out / "trials.csv").read_bytes()
    assert main(["analyze", str(small_tree), "-o", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["analyze", str(small_tree), "-o", str(out), "--force", "--no-figures"]) == 0
    assert (out / "trials.csv").read_bytes() == before


def test_progress_bar_ends_with_the_total_and_a_newline():
    import io

    buf = io.StringIO()
    for k in range(1, 51):
        print_progress(k, 50, buf)
    assert buf.getvalue().endswith("] 50/50 trials\n")
    assert buf.getvalue().count("\r") <= 31


# --- bad input -----------------------------------------------------------------------------

def _one_file(small_tree: Path) -> Path:
    return next(small_tree.glob("Raw/S1/Data/EMG/Motion/session_3/i_*.csv"))


def _rewrite(path: Path, edit) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")


def _drop_column(name: str):
    def edit(lines):
        k = lines[0].split(",").index(name)
        return [",".join(c for i, c in enumerate(line.split(",")) if i != k) for line in lines]
    return edit


def _nan_cell(lines):
    cells = lines[5].split(",")
    cells[3] = "NaN"
    return [*lines[:5], ",".join(cells), *lines[6:]]


def _truncate_last_row(lines):
    return [*lines[:-1], ",".join(lines[-1].split(",")[:7])]


@pytest.mark.parametrize("edit, message", [
    (_drop_column("xUB"), "missing column"),
    (_nan_cell, "not finite"),
    (_truncate_last_row, "truncated"),
])
def test_bad_file_stops_the_run_with_its_name(small_tree, edit, message):
    path = _one_file(small_tree)
    _rewrite(path, edit)
    with pytest.raises(LogFormatError, match=message) as err:
        analyze(small_tree)
    assert str(path) in str(err.value)


def test_skip_bad_leaves_the_file_out_and_reports_it(small_tree):
    path = _one_file(small_tree)
    _rewrite(path, _drop_column("zHand"))
    result = analyze(small_tree, skip_bad=True)
    assert len(result.trials) == 5
    assert [p for p, _ in result.skipped] == [path]
    assert "zHand" in result.skipped[0][1]


def test_good_trials_are_cached_even_when_a_bad_file_stops_the_run(small_tree, tmp_path):
    _rewrite(_one_file(small_tree), _nan_cell)
    with pytest.raises(LogFormatError):
        analyze(small_tree, cache_dir=tmp_path / "cache")
    assert analyze(small_tree, cache_dir=tmp_path / "cache", skip_bad=True).cache_hits == 5


def test_several_bad_files_are_counted_in_the_error(small_tree):
    for path in list(small_tree.glob("Raw/S1/Data/*/Motion/session_3/i_*.csv"))[:3]:
        _rewrite(path, _drop_column("xUB"))
    with pytest.raises(LogFormatError, match=r"and 2 more bad file\(s\)"):
        analyze(small_tree)


def test_cli_skip_bad_reports_the_skipped_file(small_tree, tmp_path, capsys):
    path = _one_file(small_tree)
    _rewrite(path, _nan_cell)
    assert main(["analyze", str(small_tree), "-o", str(tmp_path / "o")]) == 2
    assert str(path) in capsys.readouterr().err
    assert main(["analyze", str(small_tree), "-o", str(tmp_path / "o2"), "--skip-bad", "--no-figures"]) == 0
    assert f"skipped {path}" in capsys.readouterr().err


def test_empty_folder_is_an_error_naming_it(tmp_path):
    (tmp_path / "Raw" / "S1" / "Data" / "Able" / "Motion").mkdir(parents=True)
    with pytest.raises(LogFormatError, match="no trial logs found") as err:
        analyze(tmp_path)
    assert str(tmp_path) in str(err.value)


def test_unknown_modality_folder_is_an_error_naming_it(small_tree):
    bad = small_tree / "Raw" / "S1" / "Data" / "Myo" / "Motion" / "session_1"
    bad.mkdir(parents=True)
    shutil.copy(_one_file(small_tree), bad / "i_1.csv")
    with pytest.raises(LogFormatError, match="unknown modality folder 'Myo'") as err:
        analyze(small_tree)
    assert "Myo" in str(err.value)


def test_a_hand_that_never_moves_is_reported_as_a_bad_file(small_tree):
    path = _one_file(small_tree)

    def freeze_hand(lines):
        header = lines[0].split(",")
        cols = [header.index(c) for c in ("xHand", "yHand", "zHand")]
        first = lines[1].split(",")
        out = [lines[0]]
        for line in lines[1:]:
            cells = line.split(",")
            for c in cols:
                cells[c] = first[c]
            out.append(",".join(cells))
        return out

    _rewrite(path, freeze_hand)
    with pytest.raises(LogFormatError) as err:
        analyze(small_tree)
    assert str(path) in str(err.value)


def test_cli_processes_option_gives_the_same_tables(tmp_path):
    # 72 logs (above the 64 from which a local pool is used): each small-tree log under 12 iteration numbers.
    root = tmp_path / "many"
    for log in SMALL.glob("Raw/*/Data/*/Motion/session_*/i_*.csv"):
        rel = log.relative_to(SMALL)
        for k in range(12):
            dest = root / rel.parent / f"i_{int(log.stem[2:]) + 100 * k}.csv"
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(log, dest)
    shutil.copy(SMALL / "Raw/S1/userInfo.json", root / "Raw/S1/userInfo.json")
    outs = {}
    for p in ("1", "3"):
        out = tmp_path / f"out{p}"
        assert main(["analyze", str(root), "-o", str(out), "--no-cache", "--processes", p]) == 0
        outs[p] = {path.name: path.read_bytes() for path in sorted(out.iterdir()) if path.is_file()}
    # tables, and figures drawn in worker processes with P = 3: the same bytes
    assert {*outs["1"]} == {"trials.csv", "summary.csv", "stats.csv", "pairs.csv", "subjects.csv",
                            *(f"{f}.{fmt}" for f in FIGURES for fmt in FORMATS)}
    assert outs["1"] == outs["3"] and all(outs["1"].values())  # none empty
    assert outs["1"]["trials.csv"].count(b"\n") == 72 + 1


def _mallopt_calls(_=None) -> list:
    """The ``mallopt`` calls ``_keep_freed_memory`` makes in this process (libc faked)."""
    import ctypes

    from toolkit.analysis import dataset as analysis

    calls: list = []

    class FakeLibc:
        def __init__(self, name):
            pass

        def mallopt(self, *args):
            calls.append(args)
            return 1

    analysis._keep_freed_memory.cache_clear()
    real, ctypes.CDLL = ctypes.CDLL, FakeLibc
    try:
        analysis._keep_freed_memory()
    finally:
        ctypes.CDLL = real
        analysis._keep_freed_memory.cache_clear()
    return calls


def test_freed_memory_is_kept_in_local_pool_workers_only():
    """The glibc setting that saves the batches' page faults is process-wide: a worker of the
    toolkit's own pool takes it; the caller's session (a notebook running analyze with one worker)
    and any other executor's process (a Dask worker) do not."""
    import platform
    from concurrent.futures import ProcessPoolExecutor

    from toolkit.runtime.executor import local_pool

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("the setting is glibc's")
    assert _mallopt_calls() == []
    with ProcessPoolExecutor(1) as other:
        assert other.submit(_mallopt_calls).result() == []
    pool = local_pool(1)
    try:
        assert pool.submit(_mallopt_calls).result() == [(-1, 1 << 30), (-3, 1 << 26)]
    finally:
        pool.shutdown()

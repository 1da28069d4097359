"""``synergy report``: every figure and the claims table on the shared data, figures that carry the
numbers of the CSV files, verdicts that follow the data, the definition switches, case studies and
data sets too small to test."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import require_shared
from toolkit.analysis import definitions as defs
from toolkit.analysis.dataset import analyze
from toolkit.analysis.stats import glm_tests
from toolkit.cli import main
from toolkit.errors import LogFormatError, OutputExistsError, SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.report.claims import CLAIM_COLUMNS, VERDICTS, evaluate_claims, load_claims
from toolkit.report.document import build_report
from toolkit.viz.figures import FIGURES, figure_files

HERE = Path(__file__).resolve().parent
SMALL = HERE / "data" / "vrproep"


@pytest.fixture(scope="module")
def shared_report(tmp_path_factory):
    root = require_shared("data", "vrproep")
    out = tmp_path_factory.mktemp("report") / "rep"
    return build_report(root, out, workers=2)


# --- the shared data ------------------------------------------------------------------------

@pytest.mark.realdata
def test_report_writes_every_figure_and_a_claims_table(shared_report):
    out = shared_report.out_dir
    for name in ("claims.csv", "stats.csv", "summary.csv", "trials.csv", "subjects.csv", "report.md",
                 "report.html"):
        assert (out / name).stat().st_size > 0, name
    figures = {p.stem for p in (out / "figures").glob("*.png")}
    assert set(FIGURES) <= figures
    for target in TARGETS:
        assert {f"hand_paths_{target}", f"joint_paths_{target}"} <= figures
    sets = pd.read_csv(out / "trials.csv").groupby("subject")["session"].nunique()
    assert ("learning_completion_time_s" in figures) == (sets.max() > 1)
    claims = pd.read_csv(out / "claims.csv")
    assert tuple(claims.columns) == CLAIM_COLUMNS
    assert list(claims["claim_id"]) == [c["claim_id"] for c in load_claims()]
    assert set(claims["verdict"]) <= set(VERDICTS)
    assert (claims["verdict"] != "not comparable").sum() > len(claims) // 2
    assert not list(out.parent.glob(".rep.*"))  # no temporary folder left beside it


def _boxes(fig) -> dict[tuple[str, str], tuple[float, float]]:
    """(modality, target) -> (lower, upper quartile) of each box drawn."""
    out = {}
    for ax in fig.axes:
        for patch in ax.patches:
            gid = patch.get_gid() or ""
            if gid.startswith("box:"):
                _, m, t = gid.split(":")
                ys = patch.get_path().vertices[:, 1]
                out[(m, t)] = (float(ys.min()), float(ys.max()))
    return out


def _brackets(fig) -> set[tuple[str, str, str]]:
    return {tuple(line.get_gid().split(":")[1:]) for ax in fig.axes for line in ax.lines
            if (line.get_gid() or "").startswith("tukey:")}


@pytest.mark.realdata
def test_box_figures_carry_the_numbers_of_trials_summary_and_stats_csv(shared_report):
    out = shared_report.out_dir
    summary = pd.read_csv(out / "summary.csv")
    trials = pd.read_csv(out / "trials.csv")
    stats = pd.read_csv(out / "stats.csv")
    population = summary[summary["group"] == "population"]
    last = trials[(trials["group"] == "population") & trials["in_last_10"]]
    for name, column in figure_files(shared_report.definitions).items():  # the column each draws
        info = shared_report.figures[name]
        fig = info["figure"]
        rows = last if column in last and last[column].notna().any() else population
        expected = {key: np.percentile(g[column].dropna(), [25, 75])
                    for key, g in rows.groupby(["modality", "target"]) if g[column].notna().any()}
        boxes = _boxes(fig)
        assert set(boxes) == set(expected), name
        for key, quartiles in expected.items():
            assert boxes[key] == pytest.approx(tuple(quartiles), rel=1e-9, abs=1e-12), (name, key)
        tukey = stats[(stats["metric"] == column) & (stats["test"] == "tukey") & (stats["significant"] == True)]  # noqa: E712
        assert _brackets(fig) == {(r.target, r.group1, r.group2) for r in tukey.itertuples()}, name
        caption = info["caption"]
        valid = population[population[column].notna()]
        assert f"{int(valid['n_trials'].sum())} trials" in caption
        assert " ".join(sorted(valid["subject"].unique())) in caption
        assert ("one value per trial" in caption) == (rows is last)


@pytest.mark.realdata
def test_report_on_the_shared_data_says_what_it_cannot_test(shared_report):
    md = (shared_report.out_dir / "report.md").read_text()
    assert "Nothing" not in md
    claims = shared_report.claims.set_index("claim_id")
    for cid in ("C08", "C09"):
        assert claims.loc[cid, "verdict"] == "not comparable"
    assert "within 4 cm" in claims.loc["C09", "reason"]
    for cid in ("C46", "C47"):  # the first set is S1's only
        assert claims.loc[cid, "verdict"] == "not comparable" and "absent for S2" in claims.loc[cid, "reason"]
    section = md[md.index("## Missing and skipped logs"):md.index("## Claims")]
    for subject in [s for s in shared_report.result.population if s != "S1"]:
        assert f"{subject} AB EP TS JS: set(s) session_1, session_2 absent" in section
    assert "S1 " not in section
    cannot = md[md.index("## What this data set cannot test"):md.index("## Missing and skipped logs")]
    for r in shared_report.claims[shared_report.claims["verdict"] == "not comparable"].itertuples():
        assert f"Claim {r.claim_id} not comparable" in cannot


@pytest.mark.realdata
def test_report_html_is_offline_with_figures_embedded(shared_report):
    text = (shared_report.out_dir / "report.html").read_text()
    assert text.count("data:image/png;base64,") == len(list((shared_report.out_dir / "figures").glob("*.png")))
    assert not re.search(r"""(src|href)=["']?(https?:|//)""", text)
    md = (shared_report.out_dir / "report.md").read_text()
    assert f"Definitions: **{defs.DEFAULT}**" in md
    for subject in shared_report.result.population:
        assert subject in md
    for line in shared_report.untestable:
        assert line in md


@pytest.mark.realdata
def test_perturbing_one_modality_changes_the_verdicts(tmp_path):
    root = require_shared("data", "vrproep")
    subjects = sorted({p.parts[-6] for p in root.glob("Raw/*/Data/EMG/Motion/session_*/i_*.csv")})[-2:]
    copy = tmp_path / "perturbed"
    for f in root.glob("Raw/*/**/*"):
        if f.is_dir() or f.relative_to(root).parts[1] not in subjects:
            continue
        dst = copy / f.relative_to(root)
        dst.parent.mkdir(parents=True, exist_ok=True)
        if "EMG" in f.parts and f.suffix == ".csv":  # EP trials 2.5 times as fast
            lines = f.read_text().splitlines()
            k = lines[0].split(",").index("t")
            rows = [lines[0]]
            for line in lines[1:]:
                cells = line.split(",")
                cells[k] = repr(float(cells[k]) * 0.4)
                rows.append(",".join(cells))
            dst.write_text("\n".join(rows) + "\n")
        else:
            os.symlink(f, dst)
    verdicts = {}
    for name, data in (("original", root), ("perturbed", copy)):
        result = analyze(data, subjects=subjects)
        stats = glm_tests(result.trials, result.summary)
        verdicts[name] = evaluate_claims(load_claims(), result, stats).set_index("claim_id")
    before, after = verdicts["original"], verdicts["perturbed"]
    # Faster EP: "TS and JS are faster than EP at Far" and "20 % shorter" cannot both survive.
    ep_time = ["C04", "C05", "C06"]
    assert (before.loc[ep_time, "verdict"] != after.loc[ep_time, "verdict"]).any()
    assert (after.loc[["C04", "C05"], "verdict"] == "not reproduced").all()
    assert float(after.loc["C06", "measured_value"].rstrip("%")) < 0  # EP now the fastest
    # Claims on metrics EP's time scale does not enter are unchanged.
    same = ["C01", "C10", "C34", "C35", "C40"]
    pd.testing.assert_series_equal(before.loc[same, "measured_value"], after.loc[same, "measured_value"])


@pytest.fixture(scope="module")
def far_paper(shared_report):
    """The shared data's far trials and summary, their tests under the paper's definitions and
    the claims evaluated on those: the reference every definition switch is compared with."""
    result = shared_report.result
    far = result.trials[result.trials["target"] == "far"], result.summary[result.summary["target"] == "far"]
    paper = glm_tests(*far, definitions="paper")
    return far, paper, evaluate_claims(load_claims(), result, paper, definitions="paper")


@pytest.mark.realdata
@pytest.mark.parametrize("name", list(defs.SWITCHED))
def test_each_definition_switch_changes_exactly_its_metric(shared_report, far_paper, name):
    result = shared_report.result
    far, paper, c_paper = far_paper
    one = f"paper,{name}=scripts"  # the paper's definitions but this one
    switched = glm_tests(*far, definitions=one)
    d = defs.SWITCHED[name]
    assert set(paper["metric"]) - set(switched["metric"]) == set(d.paper_columns)
    assert set(switched["metric"]) - set(paper["metric"]) == set(d.scripts_columns)
    others = sorted(set(paper["metric"]) - set(d.paper_columns))
    keep = ["metric", "test", "term", "group1", "group2", "statistic", "p_value"]
    pd.testing.assert_frame_equal(paper[paper["metric"].isin(others)][keep].reset_index(drop=True),
                                  switched[switched["metric"].isin(others)][keep].reset_index(drop=True))
    for old, new in zip(d.paper_columns, d.scripts_columns, strict=True):
        a = paper[(paper["metric"] == old) & (paper["test"] != "none")]["statistic"].to_numpy()
        b = switched[(switched["metric"] == new) & (switched["test"] != "none")]["statistic"].to_numpy()
        assert a.shape != b.shape or not np.allclose(a, b), (old, new)
    c_switch = evaluate_claims(load_claims(), result, switched, definitions=one)
    moved = c_paper["metric"] != c_switch["metric"]
    assert set(c_paper.loc[moved, "metric"]) <= set(d.paper_columns)
    assert set(c_switch.loc[moved, "metric"]) <= set(d.scripts_columns)


# --- small data sets: case study, one subject, one modality, bad input ---------------------

def _tree(tmp_path: Path, subjects: dict[str, int | None], folders=("Able", "EMG", "Jac", "Lin")) -> Path:
    """The small S1 copy under several subject names, ``type`` set as given (None: no field), with
    its logs of ``folders`` (Able: AB at Close; EMG: EP at Mid; Jac: TS at Far and High; Lin: JS at
    Close)."""
    root = tmp_path / "data"
    for name, kind in subjects.items():
        dst = root / "Raw" / name
        shutil.copytree(SMALL / "Raw" / "S1", dst)
        for folder in {"Able", "EMG", "Jac", "Lin"} - set(folders):
            shutil.rmtree(dst / "Data" / folder)
        info = json.loads((dst / "userInfo.json").read_text())
        info.pop("type", None)
        if kind is not None:
            info["type"] = kind
        (dst / "userInfo.json").write_text(json.dumps(info))
    return root


def _logs(root: Path) -> int:
    return len(list(root.rglob("i_*.csv")))


@pytest.fixture(scope="module")
def case_tree(tmp_path_factory) -> Path:
    """S1 and S2 in the population, S9 a case study: read, never changed, by the tests below. Their
    AB and JS logs only, all at Close (13 figures to draw instead of 23, the same kinds but the
    path figures at Far, which tests/test_figure_text.py checks)."""
    return _tree(tmp_path_factory.mktemp("case"), {"S1": 2, "S2": 2, "S9": 0}, folders=("Able", "Lin"))


@pytest.fixture(scope="module")
def case_report(case_tree):
    """The case-study tree's report drawn on one process without the cache (the two-process test
    compares its own drawing with this one)."""
    return build_report(case_tree, case_tree.parent / "one", workers=1, use_cache=False)


def test_case_study_subject_is_reported_apart_from_the_population(case_tree, case_report):
    root, report = case_tree, case_report
    r = report.result
    assert r.population == ["S1", "S2"] and r.case_studies == ["S9"]
    assert set(r.summary.loc[r.summary["subject"] == "S9", "group"]) == {"case study"}
    # S1 and S2 are copies of one subject: on their cell means the model fits exactly (not testable,
    # said in the note); on the trials it is tested. Either way S9 is not among the subjects.
    counted = report.stats[report.stats["n_subjects"] > 0]
    assert len(counted) and set(counted["subjects"]) == {"S1 S2"}
    assert report.stats["note"].str.contains("zero residual variance").any()
    assert "Statistics (model means): the paper's model" in (case_tree.parent / "one" / "report.md").read_text()
    tested = glm_tests(r.trials, r.summary, model="trials")
    tested = tested[tested["test"] != "none"]
    assert len(tested) and set(tested["subjects"]) == {"S1 S2"}
    info = report.figures["case_study_S9"]
    own = r.summary[r.summary["subject"] == "S9"]
    markers = {line.get_gid(): line.get_ydata()[0] for ax in info["figure"].axes for line in ax.lines
               if (line.get_gid() or "").startswith("case:")}
    checked = 0
    for column in set(info["table"]["metric"]):
        for row in own.dropna(subset=[column]).itertuples():
            assert markers[f"case:{column}:{row.modality}:{row.target}"] == pytest.approx(getattr(row, column))
            checked += 1
    assert checked == len(markers) > 0
    claims = report.claims.set_index("claim_id")
    assert "no case-study subject" not in claims.loc["C45", "reason"]
    assert "Case study S9" in (report.out_dir / "report.md").read_text()
    pooled = analyze(root, pool_case_studies=True)
    assert pooled.population == ["S1", "S2", "S9"] and pooled.case_studies == []


def test_one_subject_report_says_what_it_could_not_test(tmp_path):
    root = _tree(tmp_path, {"S1": 2}, folders=("Able", "Jac"))
    report = build_report(root, tmp_path / "rep")
    text = " ".join(report.untestable)
    assert "The population has 1 subject(s)" in text
    assert "one set" in text and "No case-study subject" in text
    assert set(report.claims["verdict"]) <= set(VERDICTS)
    not_comparable = report.claims[report.claims["verdict"] == "not comparable"]
    assert (not_comparable["reason"].str.len() > 0).all()
    assert "C02" in set(not_comparable["claim_id"])  # learning needs several sets


def test_one_modality_report_names_the_missing_modalities(tmp_path):
    root = _tree(tmp_path, {"S1": 2, "S2": 2}, folders=("Jac",))
    report = build_report(root, tmp_path / "rep")
    text = " ".join(report.untestable)
    for m in ("AB", "EP", "JS"):
        assert f"Modality {m} is absent" in text
    assert "fewer than 2 modalities" in text
    assert (report.claims["verdict"] == "not comparable").all()
    assert (tmp_path / "rep" / "figures" / "completion_time.png").is_file()


def test_subject_selection_and_its_errors(tmp_path):
    root = _tree(tmp_path, {"S1": 2, "S2": None, "S3": 2})
    r = analyze(root, exclude=["S3"])
    assert r.population == ["S1", "S2"]
    assert "taken as able-bodied" in r.subjects.set_index("subject").loc["S2", "type_source"]
    assert analyze(root, subjects=["S3"]).population == ["S3"]
    with pytest.raises(SynergyInputError, match="S7.*found S1, S2, S3"):
        analyze(root, subjects=["S7"])
    with pytest.raises(SynergyInputError, match="leaves no subject"):
        analyze(root, subjects=["S1"], exclude=["S1"])
    (root / "Raw" / "S3" / "userInfo.json").write_text(json.dumps({"type": 5}))
    with pytest.raises(LogFormatError, match=r"S3/userInfo.json: field type is 5"):
        analyze(root)


@pytest.mark.parametrize(("text", "message"), [
    ('{"claims": 5}', r"bad.json: claims: expected a list of claims, got int"),
    ("[1, 2]", r"bad.json: cannot read the claims \(list indices"),
    ('{"claims": [{"kind": "best"}]}', r"bad.json: claim \{'kind': 'best'\}: kind must be one of tukey, "),
    ('{"claims": [{"kind": "lowest", "claim_id": "X1"}]}', r"bad.json: claim X1: missing field\(s\) claim, metric"),
])
def test_a_bad_claims_file_is_one_error_naming_it(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SynergyInputError, match=message):
        load_claims(path)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_cli_report_is_written_as_a_set_and_never_clobbered(tmp_path, capsys, monkeypatch):
    """Also the progress bar of ``report``: none on captured stderr, the bar on a terminal. One
    modality of two subjects: what is checked is how the set is written, not what it says."""
    root = _tree(tmp_path, {"S1": 2, "S2": 2}, folders=("Jac",))
    n = _logs(root)
    out = tmp_path / "rep"
    assert main(["report", str(root), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert "definitions scripts" in captured.out  # the default
    assert f"/{n} trials" not in captured.err  # stderr is captured: not a terminal
    before = (out / "claims.csv").read_bytes()
    assert main(["report", str(root), "-o", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert (out / "claims.csv").read_bytes() == before
    with monkeypatch.context() as m:
        terminal = _Terminal()
        m.setattr(sys, "stderr", terminal)
        assert main(["report", str(root), "-o", str(out), "--force", "--definitions", "paper"]) == 0
    assert f"] {n}/{n} trials\n" in terminal.getvalue()
    printed = capsys.readouterr().out
    assert f"{n} trials ({n} from cache)" in printed and "definitions paper" in printed and (out / ".cache").is_dir()
    assert "acromion_displacement_m" in (out / "claims.csv").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "rep"]
    with pytest.raises(OutputExistsError):
        build_report(root, out)
    assert main(["report", str(root), "-o", str(tmp_path / "x"), "--definitions", "terminal_error=maybe"]) == 2
    assert "terminal_error='maybe'" in capsys.readouterr().err
    assert main(["analyze", str(root), "-o", str(tmp_path / "a"), "--subjects", "S1,S4"]) == 2
    assert "S4" in capsys.readouterr().err


def test_claims_data_names_known_metrics_modalities_and_targets():
    columns = set(FIGURES[name][0] for name in FIGURES) | {"hand_path_difference_iter"}
    for claim in load_claims():
        # a joint-range claim reads the mean joint paths, not a table column
        assert claim["metric"] == "joint_range_deg" if claim["kind"] == "joint_range" else claim["metric"] in columns, \
            claim["claim_id"]
        named = [m for pair in claim.get("pairs", []) for m in pair] + list(claim.get("among", []))
        named += claim.get("a", []) if isinstance(claim.get("a"), list) else [claim.get("a")] if "a" in claim else []
        named += [claim["baseline"]] if "baseline" in claim else []
        assert set(named) <= set(MODALITIES), claim["claim_id"]


def test_rerun_on_unchanged_data_reuses_figures_and_redraws_changed_ones(tmp_path):
    """Also: the report lists the files the scan did not read (a stray file beside the logs). AB
    (Close) and TS (Far, High) logs only: the figures at Far and High do not draw the changed log."""
    root = _tree(tmp_path, {"S1": 2, "S2": 2}, folders=("Able", "Jac"))
    stray = root / "Raw" / "S2" / "notes.txt"
    stray.write_text("not a log")
    out = tmp_path / "rep"
    first = build_report(root, out)
    assert f"ignored {stray}" in (out / "report.md").read_text()
    assert [p for p, _ in first.result.ignored] == [stray]
    pngs = {p.name: p.read_bytes() for p in (out / "figures").glob("*.png")}
    md = (out / "report.md").read_text()
    again = build_report(root, out, force=True)
    assert first.figure_cache_hits == 0 and again.figure_cache_hits == len(pngs)
    assert {p.name: p.read_bytes() for p in (out / "figures").glob("*.png")} == pngs
    assert (out / "report.md").read_text() == md
    # One AB log of S2 loses its last rows: every figure drawing AB data of S2 at that target changes.
    log = next((root / "Raw" / "S2" / "Data" / "Able").rglob("i_*.csv"))
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:-20]) + "\n")
    third = build_report(root, out, force=True)
    assert 0 < third.figure_cache_hits < len(pngs)
    assert (out / "figures" / "completion_time.png").read_bytes() != pngs["completion_time.png"]


def test_figures_drawn_on_two_processes_are_those_of_one(case_tree, case_report, tmp_path):
    """The figures are drawn on forked workers (the slowest, a case study's, first): the same PNG
    files and records as drawn here, their Matplotlib figures pickled back."""
    one, one_dir = case_report, case_report.out_dir
    two = build_report(case_tree, tmp_path / "two", workers=2, use_cache=False)
    pngs = sorted(p.name for p in (one_dir / "figures").glob("*.png"))
    assert len(pngs) > 10 and "case_study_S9.png" in pngs
    for name in pngs:
        assert (tmp_path / "two" / "figures" / name).read_bytes() == (one_dir / "figures" / name).read_bytes()
    assert list(one.figures) == list(two.figures)  # the report's order, whatever finished first
    for name, info in one.figures.items():
        assert set(two.figures[name]) == set(info), name
        if "figure" in info:
            assert _boxes(two.figures[name]["figure"]) == _boxes(info["figure"]), name
    assert (tmp_path / "two" / "report.md").read_text() == (one_dir / "report.md").read_text()


def test_analyze_and_plot_leave_the_case_study_out_of_the_population(case_tree, tmp_path, capsys):
    """Also: ``analyze`` draws no progress bar on a captured stderr (the terminal's: below)."""
    from toolkit.viz import plots

    root = case_tree
    out = tmp_path / "a"
    assert main(["analyze", str(root), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert "case studies: S9" in captured.out
    assert f"/{_logs(root)} trials" not in captured.err  # stderr is captured: not a terminal
    subjects = pd.read_csv(out / "subjects.csv").set_index("subject")
    assert subjects.loc["S9", "group"] == "case study" and subjects.loc["S1", "group"] == "population"
    stats = pd.read_csv(out / "stats.csv")
    counted = stats[stats["n_subjects"] > 0]  # tested or not (S1 and S2 are copies)
    assert len(counted) and set(counted["subjects"]) == {"S1 S2"}
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary.loc[summary["subject"] == "S9", "group"]) == {"case study"}
    target = analyze(root).trials["target"].iloc[0]
    assert {tr.subject for tr in plots.last_trials(root, target)} == {"S1", "S2"}
    assert {tr.subject for tr in plots.last_trials(root, target, subjects=["S9"])} == {"S9"}
    assert {tr.subject for tr in plots.last_trials(root, target, pool_case_studies=True)} == {"S1", "S2", "S9"}


def test_a_failed_report_leaves_nothing_behind(tmp_path, capsys):
    root = _tree(tmp_path, {"S1": 2})
    (root / "Raw" / "S1" / "userInfo.json").write_text(json.dumps({"type": "x"}))
    out = tmp_path / "new" / "deeper" / "rep"
    assert main(["report", str(root), "-o", str(out)]) == 2
    assert "field type is 'x'" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_progress_bar_only_on_a_terminal(case_tree, tmp_path, monkeypatch):
    """``analyze``'s bar on a terminal (none on a captured stderr: in the test above; ``report``'s:
    in the test of the CLI report)."""
    n = _logs(case_tree)
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(["analyze", str(case_tree), "-o", str(tmp_path / "tty")]) == 0
    assert f"] {n}/{n} trials\n" in terminal.getvalue()

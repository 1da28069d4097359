"""``synergy demo``: the model, the simulated trials, the preview and the figures it writes, and a
rerun's outputs replaced as a set (only with --force), on one run of the demo shared by the tests."""

import re
import shutil

import matplotlib.image as mpimg
import numpy as np
import pytest

from tests.conftest import one_error
from toolkit.analysis import metrics
from toolkit.analysis.trial_metrics import joint_angles
from toolkit.arm.model import ArmModel
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.arm.urdf import build_urdf
from toolkit.cli import main
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import read_trial


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> tuple:
    """``(folder, stdout)`` of ``synergy demo --iterations 2``; tests that change the folder use a copy."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo") / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["demo", "-o", str(out), "--iterations", "2"]) == 0
    return out, printed.getvalue()


def _files(root) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_demo_writes_model_trials_preview_and_figures(demo_run):
    out, text = demo_run
    rows = {m: re.search(rf"^{m}\s+far\s+2\s", text, flags=re.M) for m in ("AB", "TS", "JS", "EP")}
    assert all(rows.values()), text
    # One statistic per column, named in its header.
    assert re.search(r"^modality\s+target\s+trials\s+t_f median \(s\)\s+C7 median \(mm\)\s+terminal error median "
                     r"\(mm\)\s+min clearance \(mm\)\s+hand in body \(trials\)$", text, flags=re.M), text
    assert (out / "default_subject.urdf").read_text() == build_urdf(DEFAULT_SUBJECT)
    files = find_trials(out / "sim")
    assert sorted({f.modality for f in files}) == ["AB", "EP", "JS", "TS"] and len(files) == 8
    trial = read_trial(files[0].path)
    assert trial.target == "far"
    for f in files:  # no implausible trial: C7 within the recordings' range, joints within their limits
        tr = read_trial(f.path)
        q_s, q_e = joint_angles(tr)
        assert 0.1 < metrics.displacement(tr.c7) < 0.43, (f.modality, f.iteration)
        assert np.all(np.abs(np.degrees(q_s)) <= 95.0), f.modality  # 0 = upper arm horizontal
        if f.modality != "AB":
            assert np.all((np.degrees(q_e) >= -0.5) & (np.degrees(q_e) <= 145.5)), f.modality  # VRProEP's 0..145
    html = (out / "preview.html").read_text()
    assert "<script" in html and "https://" not in html.split("<script", 1)[0]
    for name in ("hand_paths_far.png", "joint_paths_far.png", "summary_far.png"):
        assert mpimg.imread(out / name).shape[2] in (3, 4)
    assert ArmModel.from_urdf(out / "default_subject.urdf").nq == 9  # 3 trunk, 2 girdle, 3 shoulder, elbow
    # A rerun needs --force (make demo passes it) and replaces the outputs as a set: asserted once, below.


def test_demo_refuses_an_earlier_run_s_outputs_and_force_replaces_them_as_a_set(demo_run, tmp_path, capsys):
    out = tmp_path / "dm"
    shutil.copytree(demo_run[0], out)  # an earlier run's outputs: two iterations, seed 0
    mine = out / "notes.txt"
    mine.write_text("mine")
    before = {p: (out / p).read_bytes() for p in _files(out)}
    capsys.readouterr()
    assert main(["demo", "-o", str(out), "--iterations", "1", "--seed", "5"]) == 2
    assert "pass --force" in one_error(capsys, "demo")
    assert {p: (out / p).read_bytes() for p in _files(out)} == before  # nothing touched
    assert main(["demo", "-o", str(out), "--iterations", "1", "--seed", "5", "--force"]) == 0
    trials = find_trials(out / "sim")
    assert sorted((f.modality, f.iteration) for f in trials) == [("AB", 1), ("EP", 1), ("JS", 1), ("TS", 1)]
    assert mine.read_text() == "mine"  # not the demo's: kept
    assert not list(out.rglob(".*"))  # no staging or old-tree folder left
    assert (out / "preview.html").read_bytes() != before["preview.html"]  # seed 5's reach, not seed 0's

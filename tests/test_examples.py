"""The scripts in examples/ run as their docstrings say, from any folder, on the test data, and
print what they claim (one check of physics or behaviour each)."""

from __future__ import annotations

import re
import subprocess
import sys

from tests.conftest import DATA, ROOT

S1 = DATA / "vrproep/Raw/S1"


def _run(tmp_path, script: str, *args, ok: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / script), *map(str, args)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    if ok:
        assert proc.returncode == 0, proc.stderr
    return proc


def _number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return float(m.group(1))


def test_replay_trial_uses_the_trials_own_interface(tmp_path):
    out = _run(tmp_path, "replay_trial.py", S1 / "Data/Lin/Motion/session_3/i_2.csv").stdout
    assert "JS trial, interface js" in out
    # The platform's hinge lags its reference by ~7 samples; at that lag the replay agrees.
    assert _number(r"best lag +\d+ samples: RMS ([\d.]+) deg", out) < 1.0
    ab = _run(tmp_path, "replay_trial.py", S1 / "Data/Able/Motion/session_3/i_19.csv", ok=False)
    assert ab.returncode != 0 and ab.stderr.strip().count("\n") == 0 and "AB trial" in ab.stderr


def test_analyze_shared_data_example_on_one_subject(tmp_path):
    out = _run(tmp_path, "analyze_shared_data.py", DATA / "vrproep").stdout
    assert "6 trials, subjects: S1" in out
    assert re.search(r"^S1\s+TS\s+3\.\d+", out, re.M)  # the Far TS row, labelled by subject


def test_preview_model_example_reaches_the_target(tmp_path):
    out = _run(tmp_path, "preview_model.py", 1.75, tmp_path / "p.html").stdout
    assert _number(r"hand ends ([\d.]+) mm from the target", out) < 5.0
    assert (tmp_path / "p.html").stat().st_size > 100_000


def test_simulate_far_reach_example_optimal_reach_halves_the_trunk_travel(tmp_path):
    out = _run(tmp_path, "simulate_far_reach.py").stdout
    ts = _number(r"TS user .* C7 travel +([\d.]+) mm", out)
    optimal = _number(r"TS optimal .* C7 travel +([\d.]+) mm", out)
    assert optimal < 0.6 * ts


def test_general_synergy_3d_example_closed_loop_keeps_the_hand_closer(tmp_path):
    out = _run(tmp_path, "general_synergy_3d.py").stdout
    open_mm = _number(r"open loop .* max perpendicular deviation ([\d.]+) mm", out)
    closed_mm = _number(r"closed loop .* max perpendicular deviation ([\d.]+) mm", out)
    assert closed_mm < open_mm / 5
    assert list(tmp_path.iterdir()) == []  # the C step goes to a temporary folder


def test_counterfactual_trial_example(tmp_path):
    fig = tmp_path / "cf.png"
    out = _run(tmp_path, "counterfactual_trial.py", S1 / "Data/Jac/Motion/session_3/i_1.csv", S1 / "userInfo.json",
               fig).stdout
    recorded = _number(r"TS +recorded +\d+ +([\d.]+)", out)
    general = _number(r"TS +general +\d+ +([\d.]+)", out)
    assert general < recorded / 5  # the general synergy keeps the hand near the line in the plane
    assert fig.stat().st_size > 10_000


def test_preview_robot_example_writes_both_previews(tmp_path):
    _run(tmp_path, "preview_robot.py", tmp_path / "robots")
    names = sorted(p.name for p in (tmp_path / "robots").glob("*.html"))
    assert any("ur5" in n for n in names) and any("human" in n for n in names), names

"""VRProEP log I/O speed (run by ``make bench``): one line per figure, target beside it."""

from __future__ import annotations

from pathlib import Path

from tests.benchmarks.timing import best_time
from toolkit.recordings.log_writer import write_trial
from toolkit.recordings.vrproep import read_trial

JAC = Path(__file__).resolve().parents[1] / "data/vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"


def _best_ms(fn, number: int, repeat: int = 5) -> float:
    return best_time(fn, number, repeat) * 1e3


def _line(label: str, ms: float, target_ms: float) -> None:
    status = "ok" if ms <= target_ms else "MISSED"
    print(f"{label}: {ms:.2f} ms (target <= {target_ms:g} ms) {status}")


def test_read_trial_time_per_trial():
    trial = read_trial(JAC)
    _line(f"read_trial, real Jac trial ({trial.n} rows)", _best_ms(lambda: read_trial(JAC), 50), 2.0)


def test_write_trial_time_per_trial(tmp_path):
    trial = read_trial(JAC)
    out = tmp_path / "i_1.csv"
    ms = _best_ms(lambda: write_trial(trial, out, force=True), 10)
    _line(f"write_trial, real Jac trial ({trial.n} rows)", ms, 20.0)

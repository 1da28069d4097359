"""Synergy core speed (run by ``make bench``): one line per figure, target beside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.benchmarks.timing import best_time
from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.recordings.replay import DT, replay
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial
from toolkit.synergy.interfaces import EMGProportional, JointSpaceSynergy, Measurement, TaskSpaceSynergy
from toolkit.synergy.planar import elbow_velocity, elbow_velocity_scalar

S1 = Path(__file__).resolve().parents[1] / "data/vrproep/Raw/S1"
JAC = S1 / "Data/Jac/Motion/session_3/i_1.csv"




def _line(label: str, value: float, unit: str, target: float, higher_is_better: bool = False) -> None:
    ok = value >= target if higher_is_better else value <= target
    sign = ">=" if higher_is_better else "<="
    print(f"{label}: {value:.3g} {unit} (target {sign} {target:g} {unit}) {'ok' if ok else 'MISSED'}")


def test_scalar_closed_form_per_call():
    f = elbow_velocity_scalar

    def batch():
        for _ in range(1000):
            f(-0.9, 1.4, 0.7, 0.28, 0.3125, 20.0)

    _line("elbow_velocity_scalar, per call", best_time(batch, 20) / 1000 * 1e6, "us", 1.0)


def test_vectorised_closed_form_throughput():
    rng = np.random.default_rng(0)
    n = 1_000_000
    q_s, q_e, qd_s = rng.uniform(-1.5, 1.5, (3, n))
    t = best_time(lambda: elbow_velocity(q_s, q_e, qd_s, 0.28, 0.3125, 20.0), 3)
    _line(f"elbow_velocity, vectorised over {n} samples", n / t, "evals/s", 1e7, higher_is_better=True)


def test_interface_step_per_call():
    subject = read_subject(S1 / "userInfo.json")
    for cls in (TaskSpaceSynergy, JointSpaceSynergy, EMGProportional):
        iface = cls(subject, VRPROEP_ELBOW, DT)
        iface.step(Measurement(button=True, q_s=-1.2, q_e=1.4, qd_s=0.0, emg_a=10.0, emg_b=40.0))
        m = Measurement(button=False, q_s=-1.2, q_e=1.4, qd_s=1e-6, emg_a=10.0, emg_b=40.0)
        step = iface.step

        def batch(step=step, m=m):
            for _ in range(1000):
                step(m)

        _line(f"{cls.__name__}.step, per call", best_time(batch, 20) / 1000 * 1e6, "us", 5.0)


def test_replay_one_trial():
    subject = read_subject(S1 / "userInfo.json")
    trial = read_trial(JAC)
    t = best_time(lambda: replay(trial, subject, "ts"), 20)
    _line(f"replay (ts) of one trial ({trial.n} samples), read excluded", t * 1e3, "ms", 5.0)

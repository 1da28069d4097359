"""Reconstruction and counterfactual speed (run by ``make bench``): one line per figure, target
beside it. The machine is shared: each figure is also given relative to a reference measured in
the same run (Pinocchio forward kinematics of the same model, 1000 calls)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tests.benchmarks.timing import best_time
from tests.conftest import DATA
from toolkit.recordings.counterfactual import SYNERGIES, counterfactual
from toolkit.recordings.reconstruct import reconstruct
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial

TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
USER = DATA / "vrproep/Raw/S1/userInfo.json"


def _reference(rec) -> float:
    model, data, q = rec.model.model, rec.model.data, rec.q
    return best_time(lambda: [pin.framesForwardKinematics(model, data, q[k % q.shape[0]]) for k in range(1000)], 1)


def test_reconstruction_speed_against_real_time():
    trial, subject = read_trial(TRIAL), read_subject(USER)
    rec = reconstruct(trial, subject)
    t = best_time(lambda: reconstruct(trial, subject), 1, repeat=3)
    duration = trial.n / 90.0
    ref = _reference(rec)
    print(f"reconstruction, {trial.n} samples ({duration:.1f} s of motion): {t:.3f} s = {duration / t:.1f}x real "
          f"time (target >= 20x, <= {duration / 20:.2f} s) {'ok' if duration / t >= 20 else 'MISSED'}; "
          f"{t / ref:.0f} x the reference ({ref * 1e3:.1f} ms)")
    print(f"  median hand residual {np.median(rec.hand_residual) * 1e3:.1f} mm, worst tracker {rec.worst_tracker()}")


def test_counterfactual_of_one_trial():
    from planners.targets import target_position

    trial, subject = read_trial(TRIAL), read_subject(USER)
    rec = reconstruct(trial, subject)
    target = target_position(subject, trial.target)  # the CLI's target: the subject's table, model world
    ref = _reference(rec)
    n = sum(b - a for a, b in counterfactual(rec, ["planar"]).stretches)
    for synergies in (("planar", "general"), SYNERGIES):  # SYNERGIES: the CLI's default set
        t = best_time(lambda s=synergies: counterfactual(rec, s, target=target), 1, repeat=9)
        print(f"counterfactual of one trial ({n} enabled samples), {'+'.join(synergies)}: {t * 1e3:.1f} ms "
              f"(target <= 50 ms) {'ok' if t <= 0.05 else 'MISSED'}; {t / ref:.1f} x the reference "
              f"({ref * 1e3:.2f} ms)")

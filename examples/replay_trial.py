"""Replay one recorded prosthetic trial through the toolkit's interface of its modality (TS, JS or
EP) and print how closely the replayed elbow reference matches the logged prosthetic elbow.

    .venv/bin/python examples/replay_trial.py [TRIAL.csv]

Defaults to S1's Jac trial i_1 in ../shared/data/vrproep (or the copy in tests/data when the
shared data is absent). Same output: ``synergy replay TRIAL.csv``.
"""

import sys
from pathlib import Path

import numpy as np

from toolkit.recordings.replay import agreement, replay
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial

repo = Path(__file__).resolve().parents[1]
relative = "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
if len(sys.argv) > 1:
    path = Path(sys.argv[1])
else:
    path = repo.parent / "shared/data" / relative
    if not path.exists():
        path = repo / "tests/data" / relative
user = path.parents[4] / "userInfo.json"  # Raw/<S>/userInfo.json

trial = read_trial(path)
subject = read_subject(user)
interface = {"TS": "ts", "JS": "js", "EP": "ep"}.get(trial.modality)
if interface is None:
    sys.exit(f"{path}: {trial.modality} trial: no prosthetic interface to replay (TS, JS or EP logs only)")
ref = replay(trial, subject, interface)  # log convention: radians, negative = flexion, NaN while off
a = agreement(ref, trial)

print(f"{path}: {trial.modality} trial, interface {interface}")
print(f"subject {subject.name}: l_u = {subject.l_u:.3f} m, l_l = {subject.l_l:.3f} m")
print(f"{trial.n} samples, interface on for {int(np.isfinite(ref).sum())}")
print(f"sample-aligned:      RMS {a.rms_deg:.2f} deg, max {a.max_deg:.2f} deg")
print(f"best lag {a.lag:2d} samples: RMS {a.rms_lag_deg:.2f} deg, max {a.max_lag_deg:.2f} deg "
      f"(the logged hinge follows the reference {a.lag / 90 * 1000:.0f} ms later)")

"""Reconstruct one recorded TS trial and replay its person's motion through the platform's planar
synergy and the general one (open loop: the person would have adapted to a different elbow).

    .venv/bin/python examples/counterfactual_trial.py [TRIAL.csv USERINFO.json] [FIGURE.png]

Defaults to S1's TS trial copied into tests/data. The whole S1-S3 table comes from
``synergy counterfactual ../shared/data/vrproep --sessions 3 -o results/counterfactual``.
"""

import sys
from pathlib import Path

import numpy as np

from planners.targets import target_position
from toolkit.recordings.counterfactual import counterfactual
from toolkit.recordings.counterfactual_summary import plot_paths, summary_table
from toolkit.recordings.reconstruct import reconstruct
from toolkit.recordings.replay import agreement
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial

data = Path(__file__).resolve().parents[1] / "tests/data/vrproep/Raw/S1"
trial_path = Path(sys.argv[1]) if len(sys.argv) > 2 else data / "Data/Jac/Motion/session_3/i_1.csv"
user_path = Path(sys.argv[2]) if len(sys.argv) > 2 else data / "userInfo.json"
trial, subject = read_trial(trial_path), read_subject(user_path)

rec = reconstruct(trial, subject)
print(rec.summary())

cf = counterfactual(rec, ["planar", "general", "closed", "target", "wrist"],
                    target=target_position(subject, trial.target))
ref = np.full(trial.n, np.nan)
for (_, name), path in cf.paths.items():
    if name == "planar":
        ref[path.start:path.stop] = -path.q_p[:, 0]
print("planar (reconstructed motion) vs the logged elbow:", agreement(ref, trial))
print(summary_table(cf.rows()))

if len(sys.argv) in (2, 4):
    paths = [{"synergy": n, "target": trial.target, "along": p.along - p.along[0], "in_plane": p.in_plane,
              "out_of_plane": p.out_of_plane} for (_, n), p in cf.paths.items()]
    plot_paths(paths, trial.target).savefig(sys.argv[-1], dpi=110)
    print(f"wrote {sys.argv[-1]}")

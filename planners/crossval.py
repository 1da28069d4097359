"""Validation of a population model by leaving one subject out: simulate each recorded subject from a
model fitted on the others and compare per cell with the recordings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planners.calibrate import calibrate, last_per_cell
from planners.population import CalibrationError, PopulationModel
from toolkit.protocol import MODALITIES, TARGETS

# --- validation -------------------------------------------------------------------------------


TIME_TOLERANCE = 0.2
"""Leave-one-out criterion: predicted completion time within 20 % of the recorded one."""
C7_TOLERANCE = (0.015, 0.3)
"""Leave-one-out criterion: predicted C7 displacement within max(1.5 cm, 30 %) of the recorded."""


def submodel(model: PopulationModel, names: Sequence[str]) -> PopulationModel:
    """The population of ``model`` restricted to the subjects ``names`` (statistics recomputed)."""
    missing = [n for n in names if n not in model.subjects]
    if missing:
        raise CalibrationError(f"subjects: {', '.join(missing)} not in the model ({', '.join(model.subjects)})")
    sub = PopulationModel({n: model.subjects[n] for n in names}, source=f"{model.source}; subjects {', '.join(names)}")
    sub._summarise()
    return sub


def leave_one_out(dataset_root: str | Path, iterations: int = 10, seed: int = 0, model: PopulationModel | None = None,
                  processes: int = 1, idealised: bool = False):
    """Leave-one-subject-out validation: for each subject of the data set, a population fitted on
    the others predicts its 16 cells (modality x target) by simulating it (its own
    ``userInfo.json``, the population-mean user, ``iterations`` reaches per cell, the platform's
    elbow ``VRPROEP_ELBOW``); compared with its recorded cells (median completion time, mean C7
    displacement of the last 10 trials, as :func:`toolkit.analysis.dataset.analyze`). Returns a
    ``pandas.DataFrame``, one row per subject x modality x target: recorded and predicted values,
    relative errors and whether each meets :data:`TIME_TOLERANCE` / :data:`C7_TOLERANCE`.
    ``model``: the full fit, if already computed (``calibrate(dataset_root, fallback=None)``).
    ``idealised``: predict with the uncalibrated users instead (the baseline calibration has to
    beat)."""
    import pandas as pd

    from planners.experiment import run_experiment
    from toolkit.analysis import metrics
    from toolkit.arm.prosthesis import VRPROEP_ELBOW
    from toolkit.recordings.subject_files import find_user_info, read_subject

    root = Path(dataset_root)
    full = model if model is not None else calibrate(root, fallback=None)
    names = list(full.subjects)
    if len(names) < 2:
        raise CalibrationError(f"leave-one-out: needs at least 2 subjects, {root} has {len(names)}")
    recorded = _recorded_cells(root)
    rows = []
    for held in names:
        sub = submodel(full, [n for n in names if n != held])
        subject = read_subject(find_user_info(root / "Raw" / held))
        trials = run_experiment([subject], "all", "all", iterations, seed=seed, prosthesis=VRPROEP_ELBOW,
                                model=None if idealised else sub, processes=processes)
        assert trials is not None  # no sink: the trials are returned
        for m in MODALITIES:
            for t in TARGETS:
                group = [tr for tr in trials if tr.modality == m and tr.target == t]
                rec = recorded.get((held, m, t))
                if rec is None or not group:
                    continue
                tf = float(np.median([metrics.completion_time(tr.t) for tr in group]))
                c7 = float(np.mean([metrics.displacement(tr.c7) for tr in group]))
                rows.append({"subject": held, "modality": m, "target": t,
                             "t_f_recorded": rec[0], "t_f_predicted": tf, "t_f_error": tf / rec[0] - 1.0,
                             "c7_recorded": rec[1], "c7_predicted": c7, "c7_error_m": c7 - rec[1]})
    out = pd.DataFrame(rows)
    out["t_f_ok"] = out["t_f_error"].abs() <= TIME_TOLERANCE
    out["c7_ok"] = out["c7_error_m"].abs() <= np.maximum(C7_TOLERANCE[0], C7_TOLERANCE[1] * out["c7_recorded"])
    return out


def _recorded_cells(root: Path) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(subject, modality, target) -> (median t_f, mean C7) of the last LAST_TRIALS trials."""
    from toolkit.recordings.trial_files import find_trials

    groups: dict[tuple, list] = {}
    for key, trial in last_per_cell(find_trials(root)):
        groups.setdefault(key, []).append(trial)
    return {k: (float(np.median([t.t[-1] - t.t[0] for t in v])),
                float(np.mean([np.linalg.norm(t.c7[-1] - t.c7[0]) for t in v]))) for k, v in groups.items()}


def ordering_agreement(table) -> dict[str, float]:
    """Share of (subject, target) pairs whose modality ordering by completion time, and by C7,
    is the same in the prediction as in the recording (from a :func:`leave_one_out` table)."""
    out = {}
    for col in ("t_f", "c7"):
        same = []
        for _, g in table.groupby(["subject", "target"]):
            rec = list(g.sort_values(f"{col}_recorded")["modality"])
            pred = list(g.sort_values(f"{col}_predicted")["modality"])
            same.append(rec == pred)
        out[col] = float(np.mean(same)) if same else math.nan
    return out



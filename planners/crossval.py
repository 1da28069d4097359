"""Validation of a population model by leaving one subject out: simulate each recorded subject from a
model fitted on the others and compare per cell with the recordings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planners.calibrate import calibrate, last_per_cell
from planners.girdle import subset_entry
from planners.population import REQUIRED, CalibrationError, PopulationModel, default_model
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
    sub.girdle = subset_entry(model.girdle, names)
    # What these subjects cannot give (a modality none of them did) stays the model's fallback.
    taken = [k for k, e in model.population.items() if e.get("fallback") and k not in sub.population]
    for k in taken:
        sub.population[k] = dict(model.population[k])
    if taken:
        sub.fallbacks.append(f"{', '.join(taken)}: not fitted on {', '.join(names)}; the model's fallback")
    return sub


def leave_one_out(dataset_root: str | Path, iterations: int = 10, seed: int = 0, model: PopulationModel | None = None,
                  processes: int = 1, idealised: bool = False, recorded=None):
    """Leave-one-subject-out validation: for each subject of the data set, a population fitted on
    the others predicts its 16 cells (modality x target) by simulating it (its own
    ``userInfo.json``, the population-mean user, ``iterations`` reaches per cell, the platform's
    elbow ``VRPROEP_ELBOW``); compared with its recorded cells (median completion time, mean C7
    displacement of the last 10 trials, as :func:`toolkit.analysis.dataset.analyze`). Returns a
    ``pandas.DataFrame``, one row per subject x modality x target: recorded and predicted values,
    relative errors and whether each meets :data:`TIME_TOLERANCE` / :data:`C7_TOLERANCE`.
    ``model``: the full fit, if already computed (``calibrate(dataset_root, fallback=None)``).
    ``idealised``: predict with the uncalibrated users instead (the baseline calibration has to
    beat). All subjects run in one :func:`planners.experiment.run_experiment` (seed ``seed``), so
    that each has its own reaches' draws: with the same draws for every held-out subject, a few
    reaches per cell shifted all nine predictions of a cell together. ``recorded``: the data set's
    :func:`recorded_trials`, if already read. A modality no other subject did is predicted with the
    shipped model's parameters, listed in the table's ``attrs["fallbacks"]``."""
    from planners.experiment import run_experiment
    from toolkit.arm.prosthesis import VRPROEP_ELBOW
    from toolkit.recordings.subject_files import find_user_info, read_subject

    root = Path(dataset_root)
    full = model if model is not None else calibrate(root, fallback=None)
    names = list(full.subjects)
    if len(names) < 2:
        raise CalibrationError(f"leave-one-out: needs at least 2 subjects, {root} has {len(names)}")
    recorded = _recorded_cells(root, recorded)
    subjects = [read_subject(find_user_info(root / "Raw" / n)) for n in names]
    users, notes = None, []
    if not idealised:
        users = []
        for held in names:
            sub = submodel(full, [n for n in names if n != held])
            missing = [k for k in REQUIRED if sub.population.get(k, {}).get("mean") is None]
            if missing:  # no other subject did that modality: the shipped model's values, said
                shipped = default_model().population
                sub.population.update({k: dict(shipped[k], fallback=True) for k in missing})
                groups = ", ".join(dict.fromkeys(k.split(".")[0] for k in missing))
                notes.append(f"{held}: the other subjects fit no {groups} parameters; {', '.join(missing)} taken "
                             "from the shipped model to predict it")
            users.append(sub.user())
    trials = run_experiment(subjects, "all", "all", iterations, seed=seed, prosthesis=VRPROEP_ELBOW,
                            model=None if idealised else full, users=users, processes=processes)
    assert trials is not None  # no sink: the trials are returned
    out = compare_cells(trials, recorded, {s.name: n for s, n in zip(subjects, names, strict=True)})
    out.attrs["fallbacks"] = notes
    return out


def compare_cells(trials, recorded: dict[tuple[str, str, str], tuple[float, float]], names: dict[str, str]):
    """Per subject x modality x target: the simulated ``trials``' median completion time and mean
    C7 displacement beside the ``recorded`` ones (:func:`_recorded_cells`), the errors and whether
    they meet the tolerances (:func:`leave_one_out`'s table); ``names`` maps a simulated subject's
    name to its recorded one."""
    import pandas as pd

    from toolkit.analysis import metrics

    groups: dict[tuple[str, str, str], list] = {}
    for tr in trials:
        groups.setdefault((names[tr.subject], tr.modality, tr.target), []).append(tr)
    rows = []
    for held in dict.fromkeys(names.values()):
        for m in MODALITIES:
            for t in TARGETS:
                group, rec = groups.get((held, m, t)), recorded.get((held, m, t))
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


def with_ceiling(table):
    """:func:`leave_one_out`'s ``table`` with the ceiling beside each prediction: the mean of the
    other subjects' own recorded values of the cell (``t_f_ceiling``, ``c7_ceiling``), its errors
    (``t_f_ceiling_error`` relative, ``c7_ceiling_error_m``) and whether it meets the tolerances
    (``t_f_ceiling_ok``, ``c7_ceiling_ok``): the best a population model without data on the
    left-out person can do. A cell no other subject has gets NaN and counts as not met."""
    out = table.copy()
    t_f, c7 = [], []
    for _, row in out.iterrows():
        others = out[(out.subject != row.subject) & (out.modality == row.modality) & (out.target == row.target)]
        t_f.append(others.t_f_recorded.mean() if len(others) else math.nan)
        c7.append(others.c7_recorded.mean() if len(others) else math.nan)
    out["t_f_ceiling"], out["c7_ceiling"] = t_f, c7
    out["t_f_ceiling_error"] = out["t_f_ceiling"] / out["t_f_recorded"] - 1.0
    out["c7_ceiling_error_m"] = out["c7_ceiling"] - out["c7_recorded"]
    out["t_f_ceiling_ok"] = out["t_f_ceiling_error"].abs() <= TIME_TOLERANCE
    out["c7_ceiling_ok"] = out["c7_ceiling_error_m"].abs() <= np.maximum(C7_TOLERANCE[0],
                                                                         C7_TOLERANCE[1] * out["c7_recorded"])
    return out


def recorded_trials(root: str | Path, selected: list | None = None
                    ) -> dict[tuple[str, str, str], list[tuple[float, float, float]]]:
    """(subject, modality, target) -> (t_f (s), C7 displacement (m), acromion displacement (m; NaN
    without acromion data)) of each of the last LAST_TRIALS trials, as the calibration reads them
    (``selected``: :func:`planners.calibrate.last_per_cell` of ``root``, if already read)."""
    from toolkit.recordings.trial_files import find_trials

    out: dict[tuple[str, str, str], list[tuple[float, float, float]]] = {}
    for key, t in (last_per_cell(find_trials(Path(root))) if selected is None else selected):
        acromion = float(np.linalg.norm(t.acromion[-1] - t.acromion[0])) if "acromion" in t.trackers else math.nan
        out.setdefault(key, []).append((float(t.t[-1] - t.t[0]), float(np.linalg.norm(t.c7[-1] - t.c7[0])),
                                        acromion))
    return out


def _recorded_cells(root: str | Path, trials=None) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(subject, modality, target) -> (median t_f, mean C7) of the last LAST_TRIALS trials
    (``trials``: :func:`recorded_trials` of ``root``, if already read)."""
    trials = recorded_trials(root) if trials is None else trials
    return {k: (float(np.median([x[0] for x in v])), float(np.mean([x[1] for x in v]))) for k, v in trials.items()}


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




def in_sample(dataset_root: str | Path, model: PopulationModel, iterations: int = 10, seed: int = 0,
              processes: int = 1, recorded=None):
    """The model against the subjects it was fitted on: each subject of ``model`` simulated from
    its own ``userInfo.json`` with its own fitted user (:meth:`PopulationModel.subject_user`),
    ``iterations`` reaches per cell, seed ``seed``. Returns ``(cells, trials)``: ``cells`` one row
    per modality x target, the nine subjects' trials pooled: recorded and simulated median
    completion time and mean C7 and acromion displacement (world frame, first to last sample),
    whether they meet :data:`TIME_TOLERANCE` / :data:`C7_TOLERANCE` (the acromion the C7 one), and
    how many simulated trials lie above the recordings' 99th percentile or below their 1st
    (``t_f_above``, ``t_f_below``, ``c7_above``, ``c7_below``, ``acromion_above``,
    ``acromion_below``; ``n`` simulated trials; recorded trials without acromion data left out of
    its columns); ``trials`` one row per simulated trial (subject, modality, target, t_f, c7,
    acromion).
    ``recorded``: the data set's :func:`recorded_trials`, if already read."""
    import pandas as pd

    from planners.experiment import run_experiment
    from toolkit.analysis import metrics
    from toolkit.arm.prosthesis import VRPROEP_ELBOW
    from toolkit.recordings.subject_files import find_user_info, read_subject

    root = Path(dataset_root)
    recorded = recorded_trials(root) if recorded is None else recorded
    names = list(model.subjects)
    subjects = [read_subject(find_user_info(root / "Raw" / n)) for n in names]
    users = [model.subject_user(n)[0] for n in names]
    trials = run_experiment(subjects, "all", "all", iterations, seed=seed, prosthesis=VRPROEP_ELBOW, model=model,
                            users=users, processes=processes)
    assert trials is not None
    sim = pd.DataFrame([{"subject": tr.subject, "modality": tr.modality, "target": tr.target,
                         "t_f": metrics.completion_time(tr.t), "c7": metrics.displacement(tr.c7),
                         "acromion": metrics.displacement(tr.acromion)} for tr in trials])
    rows = []
    for m in MODALITIES:
        for t in TARGETS:
            rec = np.array([x for n in names for x in recorded.get((n, m, t), [])])
            got = sim[(sim.modality == m) & (sim.target == t)]
            if rec.size == 0 or got.empty:
                continue
            row: dict = {"modality": m, "target": t, "n": len(got)}
            for k, col in enumerate(("t_f", "c7", "acromion")):
                values, kept = got[col].to_numpy(), rec[:, k][np.isfinite(rec[:, k])]
                if kept.size == 0:  # (no acromion data recorded in this cell)
                    row.update({f"{col}_{x}": math.nan for x in ("recorded", "simulated", "above", "below")})
                    continue
                stat = np.median if col == "t_f" else np.mean  # as the cells of the analysis
                row[f"{col}_recorded"], row[f"{col}_simulated"] = float(stat(kept)), float(stat(values))
                low, high = np.percentile(kept, [1, 99])
                row[f"{col}_above"], row[f"{col}_below"] = int((values > high).sum()), int((values < low).sum())
            row["t_f_ok"] = abs(row["t_f_simulated"] / row["t_f_recorded"] - 1.0) <= TIME_TOLERANCE
            for col in ("c7", "acromion"):  # NaN (no recorded acromion) compares as not met
                row[f"{col}_ok"] = bool(abs(row[f"{col}_simulated"] - row[f"{col}_recorded"]) <= max(
                    C7_TOLERANCE[0], C7_TOLERANCE[1] * row[f"{col}_recorded"]))
            rows.append(row)
    return pd.DataFrame(rows), sim

"""A data set's tables from its trials' numbers and paths (:mod:`toolkit.analysis.trial_metrics`):
one row per trial (:func:`trial_table`), then per subject x modality x target aggregates over the
last 10 trials of each target (:func:`summary_table`). What needs other trials:

- ``terminal_error_m``: distance from the final logged hand position to the target estimate
  ``p_d`` = per-axis median of the final hand positions of the same subject's last 10 AB trials
  at that target (the AB hand is the tracked real hand, placed in the target: on S1 these end
  points scatter by 2-8 mm per axis). For AB trials this is therefore the end-point scatter about
  their own median, a lower bound of the true error. Empty when the subject has no AB trial for
  the target (``terminal_error_reference`` says which). ``terminal_error_release_m``: the same at
  the detected release sample.
- Path variability and difference are computed per subject x modality x target over the last 10
  trials; the path difference compares the mean prosthetic path with the same subject's mean AB
  path at the target.
- The authors' scripts' variants of five metrics are extra columns (``toolkit.analysis.definitions``):
  ``acromion_minus_c7_m``, ``terminal_error_norm`` (end point vs ``p_d`` in the sagittal plane,
  normalised by the start-to-``p_d`` distance), ``hand_path_difference_iter`` (per trial: against
  the AB trial of the same rank at that target in the same set, first two normalised
  coordinates), ``hand_path_variability_xy`` and ``joint_path_variability_xy_rad``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from toolkit.analysis import metrics
from toolkit.analysis.trial_metrics import TrialPaths
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.tracker_quality import flag_names

if TYPE_CHECKING:
    import pandas as pd

LAST_TRIALS = 10
"""Trials per subject x modality x target used for the aggregates (the paper: the last set)."""

TRIAL_COLUMNS = (
    "subject", "modality", "target", "session", "iteration",
    "completion_time_s", "release_time_s", "terminal_error_m", "hand_sparc",
    "c7_displacement_m", "acromion_displacement_m",
    "release_detected", "terminal_error_release_m", "terminal_error_reference", "joint_sparc",
    "hand_path_length_m", "reach_length_m", "peak_hand_speed_m_s", "n_samples", "in_last_10", "file",
    "acromion_minus_c7_m", "terminal_error_norm", "hand_path_difference_iter", "group",
    "hand_sparc_scripts", "joint_sparc_scripts", "quality_flag",
)
"""Schema of ``AnalysisResult.trials`` (``trials.csv``); the first eleven columns are stable.
``quality_flag``: empty, or the kinds of tracker samples excluded and bridged
(:mod:`toolkit.recordings.tracker_quality`) and where, e.g. ``dropout (10 samples in 40-49)``."""

SUMMARY_COLUMNS = (
    "subject", "modality", "target", "n_trials",
    "completion_time_s", "release_time_s", "terminal_error_m", "hand_sparc",
    "c7_displacement_m", "acromion_displacement_m", "joint_sparc",
    "hand_path_variability", "hand_path_difference", "joint_path_variability_rad",
    "joint_path_difference_rad",
    "acromion_minus_c7_m", "terminal_error_norm", "hand_path_variability_xy", "joint_path_variability_xy_rad",
    "hand_path_difference_iter", "group", "hand_sparc_scripts", "joint_sparc_scripts",
)
"""Schema of ``AnalysisResult.summary`` (``summary.csv``): medians of the times (the paper's
median completion time), means of the other per-trial metrics; path variability (normalised
units / rad) and difference from the same subject's AB mean path (empty for AB rows)."""


def trial_table(rows: list[dict], paths: list[TrialPaths], groups: pd.DataFrame) -> pd.DataFrame:
    """The trials table (``TRIAL_COLUMNS``) of per-trial ``rows`` (file fields and the numbers of
    ``trial_metrics``) and their ``paths``: the last-10 flags, the terminal errors, the scripts'
    variants and each subject's ``group`` (``groups``: :func:`~toolkit.analysis.subjects.subject_groups`)."""
    import pandas as pd

    trials = pd.DataFrame(rows)
    trials["in_last_10"] = _last_trials(trials)
    _terminal_errors(trials, paths)
    trials["release_detected"] = trials["release_time_s"].notna()
    trials["n_samples"] = trials["n_samples"].astype(int)
    trials["acromion_minus_c7_m"] = trials["acromion_displacement_m"] - trials["c7_displacement_m"]
    trials["hand_path_difference_iter"] = _iteration_differences(trials, paths)
    trials["group"] = trials["subject"].map(groups.set_index("subject")["group"])
    cols = ("quality_bits", "quality_excluded_samples", "quality_first_sample", "quality_last_sample")
    trials["quality_flag"] = [quality_flag(*v) for v in zip(*(trials[c].tolist() for c in cols), strict=True)]
    return trials[list(TRIAL_COLUMNS)]


def quality_flag(bits: float, n: float, first: float, last: float) -> str:
    """The ``quality_flag`` of a trial from the ``quality_*`` numbers of ``trial_metrics``."""
    if not bits:
        return ""
    return f"{flag_names(int(bits))} ({int(n)} sample{'s' if n > 1 else ''} in {int(first)}-{int(last)})"


def _iteration_differences(trials: pd.DataFrame, paths: list[TrialPaths]) -> np.ndarray:
    """The scripts' per-iteration hand path difference (``metrics.path_difference_xy`` of the
    raw-length planar paths ``TrialPaths.raw``) of each prosthetic trial against the AB trial of
    the same subject, target, set and rank within the set (by iteration); NaN for AB trials and
    where no such AB trial exists."""
    out = np.full(len(trials), np.nan)
    rank = trials.groupby(["subject", "modality", "target", "session"])["iteration"].rank(method="first")
    key = list(zip(trials["subject"], trials["target"], trials["session"], rank.astype(int), strict=True))
    is_ab = (trials["modality"] == "AB").to_numpy()
    ab = {k: i for i, k in enumerate(key) if is_ab[i]}
    for i, k in enumerate(key):
        if not is_ab[i] and k in ab:
            out[i] = metrics.path_difference_xy(paths[ab[k]].raw[:, :2], paths[i].raw[:, :2])
    return out


def _last_trials(trials: pd.DataFrame) -> np.ndarray:
    """True for the last ``LAST_TRIALS`` trials (by session, iteration) of each subject x modality x
    target."""
    order = trials.sort_values(["session", "iteration"]).groupby(["subject", "modality", "target"],
                                                                 sort=False)
    rank_from_end = order.cumcount(ascending=False)
    return (rank_from_end.reindex(trials.index) < LAST_TRIALS).to_numpy()


def _terminal_errors(trials: pd.DataFrame, paths: list[TrialPaths]) -> None:
    ends = np.array([p.end for p in paths])
    releases = np.array([p.release for p in paths])
    starts = trials[["hand_start_x", "hand_start_y", "hand_start_z"]].to_numpy()
    err_norm = np.full(len(trials), np.nan)
    err = np.full(len(trials), np.nan)
    err_rel = np.full(len(trials), np.nan)
    ref = np.full(len(trials), "none: no AB trials for this subject and target", dtype=object)
    ab = trials["modality"].eq("AB") & trials["in_last_10"]
    for idx in trials.groupby(["subject", "target"]).groups.values():
        idx = np.asarray(idx)
        ref_rows = idx[ab.to_numpy()[idx]]
        if ref_rows.size == 0:
            continue
        p_d = np.median(ends[ref_rows], axis=0)
        err[idx] = np.linalg.norm(ends[idx] - p_d, axis=1)
        err_rel[idx] = np.linalg.norm(releases[idx] - p_d, axis=1)
        # Sagittal plane of the log world: x (the subject faces -x) and y (up).
        reach = np.linalg.norm(p_d[:2] - starts[idx, :2], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            err_norm[idx] = np.where(reach > 1e-6, np.linalg.norm(ends[idx, :2] - p_d[:2], axis=1) / reach, np.nan)
        ref[idx] = f"median end of {ref_rows.size} AB trials"
    trials["terminal_error_norm"] = err_norm
    trials["terminal_error_m"] = err
    trials["terminal_error_release_m"] = err_rel
    trials["terminal_error_reference"] = ref


def summary_table(trials: pd.DataFrame, paths: list[TrialPaths]) -> tuple[
        pd.DataFrame, dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]]]:
    """The summary table (``SUMMARY_COLUMNS``) of the last 10 trials of each subject x modality x
    target, and their mean paths (``AnalysisResult.mean_paths``)."""
    last = trials[trials["in_last_10"]]
    keys = ["subject", "modality", "target"]
    means = ["terminal_error_m", "hand_sparc", "c7_displacement_m", "acromion_displacement_m", "joint_sparc",
             "acromion_minus_c7_m", "terminal_error_norm", "hand_path_difference_iter", "hand_sparc_scripts",
             "joint_sparc_scripts"]
    grouped = last.groupby(keys, sort=False)
    agg = grouped[["completion_time_s", "release_time_s"]].median().join(grouped[means].mean())
    agg["n_trials"] = grouped.size()
    order = {m: k for k, m in enumerate(MODALITIES)}
    torder = {t: k for k, t in enumerate(TARGETS)}
    groups = sorted(grouped.indices.items(), key=lambda kv: (kv[0][0], order[kv[0][1]], torder[kv[0][2]]))
    positions = last.index.to_numpy()
    cells = agg.to_dict("index")
    mean_paths: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]] = {}
    rows = []
    for key, pos in groups:
        idx = positions[pos]
        hand = np.stack([paths[i].hand for i in idx])
        joint = np.stack([paths[i].joint for i in idx])
        mean_paths[key] = (hand.mean(axis=0), joint.mean(axis=0))
        several = len(idx) > 1
        rows.append({
            "subject": key[0], "modality": key[1], "target": key[2], **cells[key],
            "hand_path_variability": metrics.path_variability(hand) if several else math.nan,
            "joint_path_variability_rad": metrics.path_variability(joint) if several else math.nan,
            "hand_path_variability_xy": metrics.path_variability_xy([paths[i].raw[:, :2] for i in idx])
            if several else math.nan,
            "joint_path_variability_xy_rad": metrics.path_variability_xy([paths[i].raw[:, 2:] for i in idx])
            if several else math.nan,
            "group": last["group"].iloc[pos[0]],
        })
    for row in rows:
        key = (row["subject"], row["modality"], row["target"])
        ab = mean_paths.get((row["subject"], "AB", row["target"]))
        if row["modality"] == "AB" or ab is None:
            row["hand_path_difference"] = row["joint_path_difference_rad"] = math.nan
        else:
            row["hand_path_difference"] = metrics.path_difference(ab[0], mean_paths[key][0])
            row["joint_path_difference_rad"] = metrics.path_difference(ab[1], mean_paths[key][1])
    import pandas as pd

    summary = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    summary["n_trials"] = summary["n_trials"].astype(int)
    return summary, mean_paths

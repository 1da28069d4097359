"""Paper-style figures of reaches to one target, per modality (matplotlib, Agg; PNG, PDF, SVG).

Each ``plot_*`` function writes one figure (a 300-dpi PNG, and PDF and SVG beside it:
:mod:`toolkit.viz.publication`) atomically and returns the arrays it drew, so a caller
(or a test) can check them against the metrics they stand for:

- :func:`plot_hand_paths`: mean +- std (across trials, per sample, ddof=1) of the spatially
  normalised hand paths (``metrics.normalise_path``: start at 0, end of the reach at (1, 0, 0);
  axes along the reach, along the largest deviation, out of that plane), resampled to 200
  samples (``metrics.resample`` over time). Dimensionless.
- :func:`plot_joint_paths`: shoulder ``q_s`` vs elbow ``q_e`` (``analysis.joint_angles``: the
  platform's sagittal shoulder angle, 0 = upper arm horizontal; elbow 0 = straight, + flexion),
  each trial resampled to 200 samples (drawn thin up to ``TRIAL_LINES`` per modality), and the
  mean; beside it each angle over the progress, mean +- std; returned in rad, drawn in degrees.
- :func:`plot_summary`: per-trial completion time (s), hand SPARC, C7 and acromion displacement
  (m) as boxplots per modality, and per modality the path variability ``sigma_mu`` and the path
  difference ``Delta_mu`` from the mean AB path (normalised units) as bars.

Trials are grouped by modality in the order of ``toolkit.protocol.MODALITIES``; only those reaching the
requested target are used. No pyplot: figures are built with ``matplotlib.figure.Figure`` and
rendered by the Agg canvas, so nothing global is changed.
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from toolkit.analysis import metrics
from toolkit.analysis.subjects import POPULATION, select_subjects, subject_groups
from toolkit.analysis.tables import LAST_TRIALS
from toolkit.analysis.trial_metrics import joint_angles
from toolkit.errors import LogFormatError, OutputExistsError, SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial import Trial
from toolkit.recordings.trial_files import find_trials
from toolkit.recordings.vrproep import iter_trials
from toolkit.viz.publication import save_figure

COLORS = {"AB": "#4d4d4d", "EP": "#d95f02", "TS": "#1b9e77", "JS": "#7570b3"}
"""One colour per modality (the same in every figure)."""
BOXPLOT_METRICS = {
    "completion_time_s": "completion time (s)",
    "hand_sparc": "hand smoothness, SPARC (-)",
    "c7_displacement_m": "C7 displacement (m)",
    "acromion_displacement_m": "acromion displacement (m)",
}
"""Per-trial metrics of :func:`plot_summary` (key -> axis label)."""
BAR_METRICS = {
    "hand_path_variability": "hand path variability (-)",
    "hand_path_difference": "hand path difference from AB (-)",
}


def group_trials(trials: Iterable[Trial], target: str) -> dict[str, list[Trial]]:
    """Trials reaching ``target``, by modality, in ``MODALITIES`` order (empty modalities left out)."""
    if target not in TARGETS:
        raise SynergyInputError(f"target: {target!r} is not one of {', '.join(TARGETS)}")
    groups: dict[str, list[Trial]] = {m: [] for m in MODALITIES}
    for tr in trials:
        if not isinstance(tr, Trial):
            raise SynergyInputError(f"trials: expected toolkit Trial objects, got {type(tr).__name__}")
        if tr.modality not in groups:
            raise SynergyInputError(f"trial {tr.source}: modality {tr.modality!r} is not one of {MODALITIES}")
        if tr.target == target:
            groups[tr.modality].append(tr)
    groups = {m: g for m, g in groups.items() if g}
    if not groups:
        raise SynergyInputError(f"trials: none reaches target {target!r}")
    return groups


MIN_SAMPLES = 2
"""Samples a trial needs to be drawn: a hand path from its start to its end, one time step."""


def _long_enough(trial: Trial) -> None:
    """``LogFormatError`` naming the log when ``trial`` is shorter than :data:`MIN_SAMPLES`."""
    if trial.n < MIN_SAMPLES:
        where = trial.source if trial.source is not None else f"trial {trial.modality}/{trial.target}"
        raise LogFormatError(f"{where}: the log is too short: {trial.n} sample(s); a figure needs at least "
                             f"{MIN_SAMPLES}")


def hand_paths(trial: Trial, n: int = metrics.N_SAMPLES) -> np.ndarray:
    """Normalised hand path (n, 3) of one trial (module docstring)."""
    _long_enough(trial)
    return metrics.resample(metrics.normalise_path(trial.hand), n, t=trial.t)


def joint_paths(trial: Trial, n: int = metrics.N_SAMPLES) -> np.ndarray:
    """Joint path (n, 2) [q_s, q_e] rad of one trial, resampled over time."""
    _long_enough(trial)
    q_s, q_e = joint_angles(trial)
    return metrics.resample(np.column_stack([q_s, q_e]), n, t=trial.t)


def _stats(paths: np.ndarray) -> dict[str, np.ndarray]:
    std = paths.std(axis=0, ddof=1) if paths.shape[0] > 1 else np.full(paths.shape[1:], np.nan)
    return {"paths": paths, "mean": paths.mean(axis=0), "std": std}


def _save(fig: Figure, path: str | Path, force: bool) -> Path:
    return save_figure(fig, path, force)


def _title(target: str, groups: Mapping[str, list[Trial]]) -> str:
    counts = ", ".join(f"{m} {len(g)}" for m, g in groups.items())
    subjects = sorted({tr.subject for g in groups.values() for tr in g if tr.subject},
                      key=lambda s: (len(s), s))
    who = f"; subjects: {' '.join(subjects)}" if subjects else ""
    return f"target {target} (trials: {counts}{who})"


def plot_hand_paths(trials: Iterable[Trial], target: str, path: str | Path, force: bool = False,
                    n: int = metrics.N_SAMPLES) -> dict[str, dict[str, np.ndarray]]:
    """Mean +- std normalised hand paths per modality for ``target``; writes the figure to ``path``
    (PNG, with PDF and SVG beside it: ``toolkit.viz.publication``).

    Left: the reach plane (along the reach vs the largest deviation), mean path with a band of
    +- std of the deviation. Right: out-of-plane component vs normalised progress.
    Returns ``{modality: {"paths": (K, n, 3), "mean": (n, 3), "std": (n, 3)}}``.
    """
    groups = group_trials(trials, target)
    data = {m: np.stack([hand_paths(tr, n) for tr in g]) for m, g in groups.items()}
    return draw_hand_paths(data, _title(target, groups), path, force)


def _wrapped(title: str, width: int) -> str:
    return "\n".join(textwrap.wrap(title, width))


def hand_paths_figure(paths: Mapping[str, np.ndarray], title: str,
                      reference: Mapping[str, np.ndarray] | None = None) -> tuple[dict, Figure]:
    """The figure of :func:`plot_hand_paths` from normalised paths ``{modality: (K, n, 3)}``, and
    ``reference`` mean paths ``{modality: (n, 3)}`` drawn dashed (the population beside one
    subject). Returns (``{modality: {"paths", "mean", "std"}}``, std across the K paths with
    ddof=1, the figure)."""
    data = {m: _stats(np.asarray(p)) for m, p in paths.items()}
    n = next(iter(data.values()))["mean"].shape[0]
    fig = Figure(figsize=(10, 4.4), layout="constrained")
    ax_plane, ax_out = fig.subplots(1, 2)
    s = np.linspace(0.0, 1.0, n)
    for m, d in data.items():
        mean, std = d["mean"], d["std"]
        ax_plane.plot(mean[:, 0], mean[:, 1], color=COLORS[m], label=m, gid=f"mean:{m}")
        ax_out.plot(s, mean[:, 2], color=COLORS[m], label=m)
        if np.all(np.isfinite(std)):
            ax_plane.fill_between(mean[:, 0], mean[:, 1] - std[:, 1], mean[:, 1] + std[:, 1],
                                  color=COLORS[m], alpha=0.2, linewidth=0, gid=f"band:{m}")
            ax_out.fill_between(s, mean[:, 2] - std[:, 2], mean[:, 2] + std[:, 2], color=COLORS[m], alpha=0.2,
                                linewidth=0)
    for m, mean in (reference or {}).items():
        ax_plane.plot(mean[:, 0], mean[:, 1], "--", color=COLORS[m], linewidth=1, label=f"{m} population",
                      gid=f"reference:{m}")
        ax_out.plot(np.linspace(0.0, 1.0, len(mean)), mean[:, 2], "--", color=COLORS[m], linewidth=1)
    ax_plane.set(xlabel="along the reach (normalised)", ylabel="largest deviation (normalised)",
                 title="reach plane: mean +- sd")
    ax_out.set(xlabel="progress (resampled, 0..1)", ylabel="out of plane (normalised)", title="out of plane")
    for ax in (ax_plane, ax_out):
        ax.title.set_fontsize(9)
        ax.grid(alpha=0.3)
    ax_plane.legend(frameon=False, fontsize=7, ncols=2 if reference else 1)
    fig.suptitle(_wrapped(title, 110), fontsize=10)
    return data, fig


def draw_hand_paths(paths: Mapping[str, np.ndarray], title: str, path: str | Path, force: bool = False,
                    ) -> dict[str, dict[str, np.ndarray]]:
    """:func:`hand_paths_figure` written to ``path``; returns its data."""
    data, fig = hand_paths_figure(paths, title)
    _save(fig, path, force)
    return data


def plot_joint_paths(trials: Iterable[Trial], target: str, path: str | Path, force: bool = False,
                     n: int = metrics.N_SAMPLES) -> dict[str, dict[str, np.ndarray]]:
    """Shoulder and elbow angle per modality for ``target`` (mean +- sd, degrees); writes the
    figure. Returns ``{modality: {"paths": (K, n, 2), "mean": (n, 2), "std": (n, 2)}}`` in rad."""
    groups = group_trials(trials, target)
    data = {m: np.stack([joint_paths(tr, n) for tr in g]) for m, g in groups.items()}
    return draw_joint_paths(data, f"joint paths, {_title(target, groups)}", path, force)


TRIAL_LINES = 40
"""At most this many trials per modality are drawn thin behind a joint path's mean: more (a
population pooled) would only blur it and weigh down the vector files."""


def joint_paths_figure(paths: Mapping[str, np.ndarray], title: str,
                       reference: Mapping[str, np.ndarray] | None = None) -> tuple[dict, Figure]:
    """Joint paths ``{modality: (K, n, 2)}`` rad: left, elbow against shoulder (each trial thin
    when K <= ``TRIAL_LINES``, the mean thick, ``reference`` means dashed); right, the shoulder
    and the elbow angle over the resampled progress, mean +- sd (ddof=1) bands. Degrees. Returns
    (data as :func:`hand_paths_figure`, the figure)."""
    data = {m: _stats(np.asarray(p)) for m, p in paths.items()}
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    ax, ax_s, ax_e = fig.subplots(1, 3, width_ratios=(1.3, 1, 1))
    for m, d in data.items():
        deg = np.degrees(d["paths"])
        if len(deg) <= TRIAL_LINES:  # one collection per modality: separate lines are slow to draw
            ax.add_collection(LineCollection(list(deg), colors=COLORS[m], alpha=0.2, linewidths=0.6))
        mean, std = np.degrees(d["mean"]), np.degrees(d["std"])
        ax.plot(mean[:, 0], mean[:, 1], color=COLORS[m], linewidth=2.2, label=m)
        ax.plot(mean[0, 0], mean[0, 1], "o", color=COLORS[m], markersize=4)
        s = np.linspace(0.0, 1.0, len(mean))
        for k, axis in enumerate((ax_s, ax_e)):
            axis.plot(s, mean[:, k], color=COLORS[m], label=m)
            if np.all(np.isfinite(std)):
                axis.fill_between(s, mean[:, k] - std[:, k], mean[:, k] + std[:, k], color=COLORS[m], alpha=0.2,
                                  linewidth=0, gid=f"band:{m}:{'shoulder' if k == 0 else 'elbow'}")
    for m, mean_rad in (reference or {}).items():
        mean = np.degrees(mean_rad)
        ax.plot(mean[:, 0], mean[:, 1], "--", color=COLORS[m], linewidth=1, label=f"{m} population",
                gid=f"reference:{m}")
        s = np.linspace(0.0, 1.0, len(mean))
        for k, axis in enumerate((ax_s, ax_e)):
            axis.plot(s, mean[:, k], "--", color=COLORS[m], linewidth=1)
    ax.set(xlabel="shoulder q_s (deg, 0 = upper arm horizontal)", ylabel="elbow q_e (deg, 0 = straight)",
           title="elbow against shoulder")
    ax_s.set(xlabel="progress (resampled, 0..1)", ylabel="shoulder q_s (deg)", title="shoulder: mean +- sd")
    ax_e.set(xlabel="progress (resampled, 0..1)", ylabel="elbow q_e (deg)", title="elbow: mean +- sd")
    for axis in (ax, ax_s, ax_e):
        axis.title.set_fontsize(9)
        axis.grid(alpha=0.3)
    ax.legend(frameon=False, fontsize=7, ncols=2 if reference else 1)
    ax.autoscale_view()
    fig.suptitle(_wrapped(title, 120), fontsize=10)
    return data, fig


def draw_joint_paths(paths: Mapping[str, np.ndarray], title: str, path: str | Path, force: bool = False,
                     ) -> dict[str, dict[str, np.ndarray]]:
    """:func:`joint_paths_figure` written to ``path``; returns its data."""
    data, fig = joint_paths_figure(paths, title)
    _save(fig, path, force)
    return data


def trial_summary(trial: Trial) -> dict[str, float]:
    """The per-trial metrics of :data:`BOXPLOT_METRICS` for one trial."""
    _long_enough(trial)
    fs = 1.0 / float(np.median(np.diff(trial.t)))
    return {
        "completion_time_s": metrics.completion_time(trial.t),
        "hand_sparc": metrics.sparc(metrics.speed(trial.hand, trial.t), fs),
        "c7_displacement_m": metrics.displacement(trial.c7),
        "acromion_displacement_m": metrics.displacement(trial.acromion),
    }


def plot_summary(trials: Iterable[Trial], target: str, path: str | Path, force: bool = False,
                 n: int = metrics.N_SAMPLES) -> dict[str, dict[str, np.ndarray | float]]:
    """Metric summary per modality for ``target``: boxplots of the per-trial metrics and bars of
    the path variability and the path difference from AB (NaN, no bar, when AB is absent or a
    modality has one trial). Writes a PNG. Returns ``{metric: {modality: (K,) values | float}}``."""
    groups = group_trials(trials, target)
    per_trial = {m: [trial_summary(tr) for tr in g] for m, g in groups.items()}
    data: dict[str, dict] = {k: {m: np.array([row[k] for row in rows]) for m, rows in per_trial.items()}
                             for k in BOXPLOT_METRICS}
    paths = {m: np.stack([hand_paths(tr, n) for tr in g]) for m, g in groups.items()}
    data["hand_path_variability"] = {m: metrics.path_variability(p) if p.shape[0] > 1 else float("nan")
                                     for m, p in paths.items()}
    ab = metrics.mean_path(paths["AB"]) if "AB" in paths else None
    data["hand_path_difference"] = {
        m: metrics.path_difference(ab, metrics.mean_path(p)) if ab is not None and m != "AB" else float("nan")
        for m, p in paths.items()}
    mods = list(groups)
    fig = Figure(figsize=(12, 6.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, (key, label) in zip(axes, BOXPLOT_METRICS.items(), strict=False):
        box = ax.boxplot([data[key][m] for m in mods], patch_artist=True, medianprops={"color": "black"})
        ax.set_xticks(range(1, len(mods) + 1), mods)
        for patch, m in zip(box["boxes"], mods, strict=True):
            patch.set_facecolor(COLORS[m])
            patch.set_alpha(0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    for ax, (key, label) in zip(axes[len(BOXPLOT_METRICS):], BAR_METRICS.items(), strict=True):
        values = [data[key][m] for m in mods]
        ax.bar(range(len(mods)), np.nan_to_num(values, nan=0.0), color=[COLORS[m] for m in mods])
        for k, v in enumerate(values):
            ax.annotate("n/a" if not np.isfinite(v) else f"{v:.3g}", (k, 0 if not np.isfinite(v) else v),
                        ha="center", va="bottom", fontsize=8)
        ax.set_xticks(range(len(mods)), mods)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(_wrapped(f"metric summary, {_title(target, groups)}", 130))
    _save(fig, path, force)
    return data


def last_trials(dataset_root: str | Path, target: str, last: int = LAST_TRIALS, *,
                subjects: list[str] | None = None, exclude: list[str] | None = None,
                pool_case_studies: bool = False) -> list[Trial]:
    """The last ``last`` trials (by session, iteration) of each subject x modality reaching
    ``target`` under a VRProEP data set root (``Raw/<S>/...``); trials of other targets are read
    to know their target (the log's ``loc``), as the analysis does. Subjects as in
    ``analysis.analyze``: ``subjects``/``exclude`` choose them, and case-study subjects (userInfo
    ``type`` 0) are left out unless ``pool_case_studies`` or named in ``subjects``."""
    if target not in TARGETS:
        raise SynergyInputError(f"target: {target!r} is not one of {', '.join(TARGETS)}")
    files = select_subjects(find_trials(dataset_root), subjects, exclude)
    groups = subject_groups(dataset_root, sorted({f.subject for f in files}), pool_case_studies)
    keep = set(groups.loc[groups["group"] == POPULATION, "subject"]) | set(subjects or [])
    files = [f for f in files if f.subject in keep]
    if not files:
        raise SynergyInputError(f"{dataset_root}: no able-bodied subject left; name case studies with subjects")
    chosen: dict[tuple[str, str], list[Trial]] = {}
    files = sorted(files, key=lambda f: (f.session, f.iteration))
    for f, tr in zip(files, iter_trials(f.path for f in files), strict=True):
        if tr.target == target:
            chosen.setdefault((f.subject, f.modality), []).append(tr)
    out = [tr for group in chosen.values() for tr in group[-last:]]
    if not out:
        raise SynergyInputError(f"{dataset_root}: no trial reaches target {target!r}")
    return out


FIGURE_FILES = {"paths": "hand_paths_{target}.png", "joints": "joint_paths_{target}.png",
                "summary": "summary_{target}.png"}
"""File name of each figure of :func:`plot_trials` (``{target}`` replaced)."""


def plot_trials(trials: Iterable[Trial], target: str, out_dir: str | Path, force: bool = False) -> dict[str, Path]:
    """The three figures for ``target`` in ``out_dir`` (:data:`FIGURE_FILES`); returns name -> path."""
    trials = list(trials)
    out_dir = Path(out_dir)
    paths = {k: out_dir / v.format(target=target) for k, v in FIGURE_FILES.items()}
    if not force:  # refuse before drawing anything
        for p in paths.values():
            if p.exists():
                raise OutputExistsError(f"{p}: exists; pass --force to overwrite")
    plot_hand_paths(trials, target, paths["paths"], force=force)
    plot_joint_paths(trials, target, paths["joints"], force=force)
    plot_summary(trials, target, paths["summary"], force=force)
    return paths

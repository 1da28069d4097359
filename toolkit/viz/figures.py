"""Figures of ``synergy analyze`` and ``synergy report`` (a 300-dpi PNG, PDF and SVG each:
:mod:`toolkit.viz.publication`), drawn from the tables only, so what is plotted is what
``summary.csv`` and ``stats.csv`` say. Captions are returned with each figure, for the report,
not drawn into it; every figure uses matplotlib's constrained layout, so no two texts overlap.

- :func:`plot_summary`: one figure per metric (``FIGURES``): the paper's box plots per target, one
  box per modality in the order AB, EP, TS, JS (``box_values``: the last 10 trials of each
  population subject for a per-trial metric, one value per subject for a per-cell one).
  Brackets with ``*`` mark the Tukey comparisons of ``stats.csv`` with ``p < alpha`` (the pairs
  of ``pairs.csv``).
- :func:`plot_learning`: a metric per cumulative iteration (set and rank within the set), the
  median over subjects, one panel per target (the paper's learning figures), with the authors'
  regression line over the first set (``first_set_slopes``); or one case-study subject's values
  beside the population's medians.
- :func:`plot_case_study`: a case-study subject's value per modality and target (marker) against
  the population's subjects (mean +- sd bar, and each population subject as a dot).

Every function returns the numbers it drew and the matplotlib ``Figure`` (Agg canvas, no pyplot
state), so a test can read the plotted objects back. Artists carry ``gid`` tags:
``box:<modality>:<target>``, ``tukey:<target>:<group1>:<group2>``, ``learning:<modality>:<target>``,
``regression:<modality>:<target>:<slope>``, ``case:<column>:<modality>:<target>``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.analysis import definitions as defs
from toolkit.errors import SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial_files import natural_key
from toolkit.runtime.executor import check_workers, map_tasks
from toolkit.viz.publication import save_figure

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

COLUMN_LABELS: dict[str, tuple[str, str, str]] = {
    "completion_time_s": ("completion time", "s", "median of its last 10 trials"),
    "release_time_s": ("time to release", "s", "median of its last 10 trials"),
    "terminal_error_m": ("terminal error |p(t_f) - p_d|", "m", "mean of its last 10 trials"),
    "terminal_error_norm": ("terminal error, normalised (scripts)", "-", "mean of its last 10 trials"),
    "c7_displacement_m": ("C7 (trunk) displacement", "m", "mean of its last 10 trials"),
    "acromion_displacement_m": ("acromion (shoulder) displacement", "m", "mean of its last 10 trials"),
    "acromion_minus_c7_m": ("acromion minus C7 displacement (scripts)", "m", "mean of its last 10 trials"),
    "hand_sparc": ("hand smoothness, SPARC", "-", "mean of its last 10 trials"),
    "joint_sparc": ("joint smoothness, SPARC", "-", "mean of its last 10 trials"),
    "hand_path_variability": ("hand path variability sigma_mu", "normalised", "over its last 10 trials"),
    "hand_path_variability_xy": ("hand path variability, 2-D mean sd (scripts)", "normalised",
                                 "over its last 10 trials"),
    "joint_path_variability_rad": ("joint path variability sigma_mu", "rad", "over its last 10 trials"),
    "joint_path_variability_xy_rad": ("joint path variability, mean sd (scripts)", "rad",
                                      "over its last 10 trials"),
    "hand_path_difference": ("hand path difference from AB Delta_mu", "normalised",
                             "mean paths of its last 10 trials"),
    "hand_path_difference_iter": ("hand path difference from AB per iteration (scripts)", "normalised",
                                  "mean of its last 10 iterations"),
    "joint_path_difference_rad": ("joint path difference from AB Delta_mu", "rad",
                                  "mean paths of its last 10 trials"),
}
"""Summary column -> (quantity, unit, what one subject's value is)."""

FIGURES: dict[str, tuple[str, str]] = {
    "completion_time": ("completion_time_s", "completion time (s)"),
    "trunk_displacement": ("c7_displacement_m", "C7 (trunk) displacement (m)"),
    "smoothness": ("hand_sparc", "hand smoothness, SPARC (-)"),
    "terminal_error": ("terminal_error_m", "terminal error (m)"),
    "shoulder_displacement": ("acromion_displacement_m", "acromion (shoulder) displacement (m)"),
    "joint_smoothness": ("joint_sparc", "joint smoothness, SPARC (-)"),
    "hand_path_variability": ("hand_path_variability", "hand path variability (normalised)"),
    "joint_path_variability": ("joint_path_variability_rad", "joint path variability (rad)"),
    "hand_path_difference": ("hand_path_difference", "hand path difference from AB (normalised)"),
    "joint_path_difference": ("joint_path_difference_rad", "joint path difference from AB (rad)"),
}
"""Figure name -> (summary column under the paper's definitions, short label). Files ``<name>.png``,
``.pdf``, ``.svg``;
under ``definitions="scripts"`` a switched metric's figure draws its scripts column."""
COLORS = {"AB": "#4d4d4d", "EP": "#d95f02", "TS": "#1b9e77", "JS": "#7570b3"}
LEARNING_METRICS = ("completion_time_s", "hand_path_difference_iter")
"""Per-trial columns drawn over iterations by :func:`plot_learning`."""


def axis_label(column: str, n_subjects: int) -> str:
    """The exact statistic a bar of ``column`` shows, e.g. ``mean over 3 subjects of each subject's
    median of its last 10 trials: completion time (s)``."""
    quantity, unit, per_subject = COLUMN_LABELS.get(column, (column, "", "value"))
    over = "the subject's" if n_subjects == 1 else f"mean over {n_subjects} subjects of each subject's"
    return f"{over} {per_subject}:\n{quantity} ({unit})"


def figure_data(summary: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) arrays (len(MODALITIES), len(TARGETS)) over subjects of ``summary[column]``;
    NaN where a modality/target is absent (not drawn), std NaN with fewer than 2 subjects."""
    if column not in summary:
        raise SynergyInputError(f"summary: no column {column!r}")
    mean = np.full((len(MODALITIES), len(TARGETS)), np.nan)
    std = np.full_like(mean, np.nan)
    cells = cell_values(summary, column)
    for i, m in enumerate(MODALITIES):
        for j, t in enumerate(TARGETS):
            v = cells.get((m, t))
            if v is not None:
                mean[i, j] = v.mean()
                std[i, j] = v.std(ddof=1) if len(v) > 1 else np.nan
    return mean, std


def cell_values(table: pd.DataFrame, column: str) -> dict[tuple[str, str], np.ndarray]:
    """The values of ``column`` in ``table``, NaN left out, per (modality, target) that has any:
    one grouping of the table instead of a mask per cell."""
    rows = table[["modality", "target", column]].dropna(subset=[column])
    return {(m, t): g[column].to_numpy(float) for (m, t), g in rows.groupby(["modality", "target"], sort=False)}


def _population(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["group"] == "population"] if "group" in table else table


def _significant(stats: pd.DataFrame | None, column: str) -> list[tuple[str, str, str, float]]:
    """(target, group1, group2, p) of the significant Tukey rows of ``stats`` for ``column``."""
    if stats is None or stats.empty:
        return []
    rows = stats[(stats["metric"] == column) & (stats["test"] == "tukey")]
    sig = rows["significant"].map(lambda v: v is True or str(v).strip().lower() == "true")
    return [(r.target, r.group1, r.group2, float(r.p_value)) for r in rows[sig].itertuples()]


def _figure(figsize: tuple[float, float]) -> Figure:
    """A matplotlib figure on an Agg canvas (no pyplot), laid out by matplotlib's constrained
    layout so that no two texts overlap; matplotlib is imported on the first figure, so the
    module's tables (``FIGURES``...) cost nothing to import."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path, force: bool) -> Path:
    return save_figure(fig, path, force)


def _subjects_text(subjects: list[str]) -> str:
    return f"{len(subjects)} subject(s) ({' '.join(subjects)})" if len(subjects) <= 16 else f"{len(subjects)} subjects"


def box_values(summary: pd.DataFrame, column: str, trials: pd.DataFrame | None = None) -> tuple[dict, str]:
    """The values of each box of :func:`plot_metric`, ``{(modality, target): array}``, and what one
    value is: with ``trials`` holding ``column``, each population trial among its subject's last
    10 (the authors' tables, one row per trial); else each population subject's summary value."""
    per_trial = trials is not None and column in trials and trials[column].notna().any()
    if per_trial:
        assert trials is not None
        rows = _population(trials)
        rows = rows[rows["in_last_10"]]
        what = "one value per trial, the last 10 of each subject"
    else:
        rows = _population(summary)
        what = f"one value per subject ({COLUMN_LABELS.get(column, (column, '', 'value'))[2]})"
    if column not in rows:
        raise SynergyInputError(f"summary: no column {column!r}")
    rows = rows.dropna(subset=[column])
    values = {(m, t): g[column].to_numpy(float) for (m, t), g in rows.groupby(["modality", "target"])}
    return values, what


def plot_metric(summary: pd.DataFrame, column: str, path: str | Path, stats: pd.DataFrame | None = None,
                force: bool = False, title: str | None = None, trials: pd.DataFrame | None = None) -> dict:
    """The paper's box plots of ``column``: per target, one box per modality in the order AB, EP,
    TS, JS (``box_values``), the significant Tukey pairs of ``stats`` marked by a bracket and ``*``
    (the pairs of ``pairs.csv``). Returns ``{"path", "column", "mean", "std", "values", "marks",
    "subjects", "n_trials", "caption", "figure"}`` (mean, std: over subjects, ``figure_data``)."""
    pop = _population(summary)
    mean, std = figure_data(pop, column)
    values, what = box_values(summary, column, trials)
    valid = pop[pop[column].notna()] if column in pop else pop.iloc[0:0]
    subjects = sorted(set(valid["subject"]), key=natural_key)
    n_trials = int(valid["n_trials"].sum()) if "n_trials" in valid else 0
    marks = _significant(stats, column)
    fig = _figure((7.2, 4.2))
    ax = fig.add_subplot()
    width = 0.8 / len(MODALITIES)
    offset = {m: (i - (len(MODALITIES) - 1) / 2) * width for i, m in enumerate(MODALITIES)}
    drawn = [v for v in values.values() if len(v)]
    top = max((float(v.max()) for v in drawn), default=1.0)
    bottom = min((float(v.min()) for v in drawn), default=0.0)
    handles: dict[str, Any] = {}
    for m in MODALITIES:
        cells = [(j, t) for j, t in enumerate(TARGETS) if len(values.get((m, t), ()))]
        if not cells:
            continue
        # one call per modality: the same artists, in the same order, as one call per box
        box = ax.boxplot([values[(m, t)] for _, t in cells], positions=[j + offset[m] for j, _ in cells],
                         widths=width * 0.85, patch_artist=True, medianprops={"color": "black", "linewidth": 1},
                         flierprops={"markersize": 2}, manage_ticks=False)
        for patch, (_, t) in zip(box["boxes"], cells, strict=True):
            patch.set(facecolor=COLORS[m], alpha=0.8, gid=f"box:{m}:{t}")
        handles.setdefault(m, box["boxes"][0])
    span = (top - bottom) or 1.0
    level: dict[str, float] = {}
    for target, g1, g2, p in marks:
        j = TARGETS.index(target)
        y = level.get(target, top + 0.06 * span)
        x1, x2 = j + offset[g1], j + offset[g2]
        ax.plot([x1, x1, x2, x2], [y, y + 0.02 * span, y + 0.02 * span, y], color="black", linewidth=0.8,
                gid=f"tukey:{target}:{g1}:{g2}")
        ax.text((x1 + x2) / 2, y + 0.015 * span, "*", ha="center", va="bottom", fontsize=9,
                gid=f"tukeytext:{target}:{g1}:{g2}:{p:.3g}")
        level[target] = y + 0.11 * span
    if level:
        ax.set_ylim(top=max(level.values()) + 0.03 * span)
    ax.set_xticks(np.arange(len(TARGETS)), [t.capitalize() for t in TARGETS])
    ax.set_xlim(-0.55, len(TARGETS) - 0.45)
    quantity, unit, _ = COLUMN_LABELS.get(column, (column, "", ""))
    ax.set_ylabel(f"{quantity} ({unit})", fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    if handles:
        fig.legend(list(handles.values()), list(handles), fontsize=8, ncols=len(handles), loc="outside upper right",
                   frameon=False)
    ax.set_title(title or f"{quantity}: population, last 10 trials per target", fontsize=9, loc="left")
    tukey_text = ("* marks the pairs with Tukey-adjusted p < alpha (stats.csv, pairs.csv)" if stats is not None
                  else "no statistics given")
    caption = (f"Box plots per target, modalities AB, EP, TS, JS; each box: {what}; n = "
               f"{_subjects_text(subjects)}, {n_trials} trials; box: quartiles, line: median, whiskers: 1.5 IQR; "
               f"{tukey_text}; {len(marks)} pair(s) marked.")
    out = _save(fig, Path(path), force)
    return {"path": out, "column": column, "mean": mean, "std": std, "values": values, "marks": marks,
            "subjects": subjects, "n_trials": n_trials, "caption": caption, "figure": fig}


def figure_files(definitions: str = defs.DEFAULT) -> dict[str, str]:
    """Figure name -> the summary column it draws under ``definitions``."""
    return {name: defs.column_for(column, definitions) for name, (column, _) in FIGURES.items()}


def plot_summary(summary: pd.DataFrame, out_dir: str | Path, force: bool = False,
                 stats: pd.DataFrame | None = None, definitions: str = defs.DEFAULT,
                 workers: int = 1) -> dict[str, dict]:
    """Every figure of ``FIGURES`` as ``out_dir/<name>.png`` with ``.pdf`` and ``.svg`` beside it
    (atomic each; ``OutputExistsError`` on an existing file unless ``force``). Returns, per figure,
    what :func:`plot_metric` drew. ``workers`` > 1: drawn in that many local processes, the same
    files; the records then carry no ``"figure"`` (a Matplotlib figure stays in the process that
    drew it)."""
    out_dir = Path(out_dir)
    names = figure_files(definitions)
    if check_workers(workers) == 1:
        return {name: plot_metric(summary, column, out_dir / f"{name}.png", stats=stats, force=force)
                for name, column in names.items()}
    tasks = [(summary, column, out_dir / f"{name}.png", stats, force) for name, column in names.items()]
    return dict(zip(names, map_tasks(_drawn_elsewhere, tasks, workers=workers, chunksize=1), strict=True))


def _drawn_elsewhere(task: tuple) -> dict:
    """:func:`plot_metric` in a worker process: its record without the figure."""
    summary, column, path, stats, force = task
    info = plot_metric(summary, column, path, stats=stats, force=force)
    del info["figure"]
    return info


def iteration_table(trials: pd.DataFrame, column: str) -> pd.DataFrame:
    """Population median over subjects of ``column`` per modality, target and cumulative
    iteration ``(set index - 1) * 10 + rank within the set``, sets numbered by the sorted
    sessions of the data set. Columns: modality, target, iteration, value, n_subjects."""
    pop = _population(trials).dropna(subset=[column])
    if pop.empty:
        import pandas as pd

        return pd.DataFrame(columns=["modality", "target", "iteration", "value", "n_subjects"])
    sessions = sorted(set(pop["session"]))
    set_index = pop["session"].map({s: k for k, s in enumerate(sessions)})
    rank = pop.groupby(["subject", "modality", "target", "session"])["iteration"].rank(method="first")
    pop = pop.assign(cumulative=(set_index * 10 + rank).astype(int))
    per_subject = pop.groupby(["modality", "target", "cumulative", "subject"])[column].mean().reset_index()
    table = per_subject.groupby(["modality", "target", "cumulative"])[column].agg(["median", "count"]).reset_index()
    return table.rename(columns={"cumulative": "iteration", "median": "value", "count": "n_subjects"})


FIRST_SET = 1
"""Session number of the protocol's first set, over which the authors' ``time_table.csv`` and
``hdiff_table.csv`` regress (iterations 1-10 of each target)."""


def first_set_slopes(trials: pd.DataFrame, column: str) -> tuple[pd.DataFrame, list[str]]:
    """The authors' learning regression: per modality and target, the mean over the subjects of
    ``trials`` of ``column`` at each iteration of the first set (rank 1-10 within the set), fitted
    by least squares on the iteration. Returns (columns modality, target, slope, intercept (at
    iteration 0; the authors' tables give it at iteration -20, numbering the set 21-30), p_value
    (of the slope), n_subjects, n_iterations), and the subjects of ``trials`` without a first set."""
    import pandas as pd
    from scipy.stats import linregress

    columns = ["modality", "target", "slope", "intercept", "p_value", "n_subjects", "n_iterations"]
    data = trials.dropna(subset=[column])
    first = data[data["session"] == FIRST_SET]
    lacking = sorted(set(data["subject"]) - set(first["subject"]), key=natural_key)
    rows = []
    if not first.empty:
        rank = first.groupby(["subject", "modality", "target"])["iteration"].rank(method="first")
        first = first.assign(rank=rank.astype(int))
        curve = first.groupby(["modality", "target", "rank"])[column].agg(["mean", "count"]).reset_index()
        for (m, t), g in curve.groupby(["modality", "target"]):
            if len(g) < 3:
                continue
            fit = linregress(g["rank"].to_numpy(float), g["mean"].to_numpy(float))
            rows.append({"modality": m, "target": t, "slope": float(fit.slope), "intercept": float(fit.intercept),
                         "p_value": float(fit.pvalue), "n_subjects": int(g["count"].max()), "n_iterations": len(g)})
    table = pd.DataFrame(rows, columns=columns)
    order = {m: i for i, m in enumerate(MODALITIES)} | {t: i for i, t in enumerate(TARGETS)}
    if not table.empty:
        table = table.sort_values(["modality", "target"], key=lambda c: c.map(order)).reset_index(drop=True)
    return table, lacking


def plot_learning(trials: pd.DataFrame, column: str, path: str | Path, force: bool = False,
                  subject: str | None = None) -> dict:
    """Median over subjects of ``column`` per cumulative iteration, one panel per target, one line
    per modality (``iteration_table``), with the authors' regression line over the first set
    (``first_set_slopes``, dashed). ``subject``: that (case-study) subject's own values, the
    population's medians drawn thin and grey beside them. Returns ``{"path", "column", "table",
    "slopes", "caption", "figure"}``."""
    pop = _population(trials)
    rows = pop if subject is None else trials[trials["subject"] == subject].assign(group="population")
    table = iteration_table(rows, column)
    slopes, _ = first_set_slopes(rows, column)
    reference = iteration_table(pop, column) if subject is not None else None
    subjects = sorted(set(rows.dropna(subset=[column])["subject"]), key=natural_key)
    several = sorted(s for s, g in rows.groupby("subject") if g["session"].nunique() > 1)
    fig = _figure((9, 6.2))
    axes = fig.subplots(2, 2, sharex=True).ravel()
    quantity, unit, _ = COLUMN_LABELS.get(column, (column, "", ""))
    handles: dict[str, Any] = {}
    for ax, target in zip(axes, TARGETS, strict=True):
        for m in MODALITIES:
            if reference is not None:
                ref = reference[(reference["modality"] == m) & (reference["target"] == target)]
                ax.plot(ref["iteration"], ref["value"], "-", color=COLORS[m], linewidth=0.6, alpha=0.5)
            got = table[(table["modality"] == m) & (table["target"] == target)]
            if got.empty:
                continue
            (line,) = ax.plot(got["iteration"], got["value"], "o-", color=COLORS[m], markersize=3, linewidth=1)
            line.set_gid(f"learning:{m}:{target}")
            handles.setdefault(m, line)
            fit = slopes[(slopes["modality"] == m) & (slopes["target"] == target)]
            if len(fit):
                x = np.arange(1, int(fit["n_iterations"].iloc[0]) + 1)
                (reg,) = ax.plot(x, fit["intercept"].iloc[0] + fit["slope"].iloc[0] * x, "--", color=COLORS[m],
                                 linewidth=1.6)
                reg.set_gid(f"regression:{m}:{target}:{fit['slope'].iloc[0]:.6g}")
        ax.set_title(target.capitalize(), fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[::2]:
        ax.set_ylabel(f"{quantity} ({unit})", fontsize=8)
    for ax in axes[2:]:
        ax.set_xlabel("iteration (set 1: 1-10, set 2: 11-20, set 3: 21-30)", fontsize=8)
    if handles:
        fig.legend(list(handles.values()), list(handles), fontsize=8, ncols=len(handles), loc="outside upper right",
                   frameon=False)
    who = f"subject {subject}" if subject else "median over subjects"
    fig.suptitle(f"{quantity} over iterations: {who}", fontsize=10, x=0.02, ha="left")
    own = f"Case study {subject}: its own value per iteration; thin lines: the population median. " if subject else ""
    caption = (f"{own}n = {_subjects_text(subjects)}; subjects with several sets: {' '.join(several) or 'none'}; each "
               "point is the median over the subjects that have that iteration; dashed: least-squares line of the "
               "mean over the subjects with a first set, over its iterations 1-10 (the authors' time_table.csv and "
               "hdiff_table.csv slopes).")
    out = _save(fig, Path(path), force)
    return {"path": out, "column": column, "table": table, "slopes": slopes, "caption": caption, "figure": fig}


def case_study_table(summary: pd.DataFrame, subject: str, columns: list[str]) -> pd.DataFrame:
    """Per column, modality and target: the case-study subject's value, the population's mean, sd,
    n and the fraction of population subjects below the case value."""
    pop = _population(summary)
    case = summary[summary["subject"] == subject]
    rows = []
    for column in columns:
        case_cells, pop_cells = cell_values(case, column), cell_values(pop, column)
        for m in MODALITIES:
            for t in TARGETS:
                c, p = case_cells.get((m, t), np.empty(0)), pop_cells.get((m, t), np.empty(0))
                if not len(c) and not len(p):
                    continue
                value = float(c[0]) if len(c) else np.nan
                rows.append({"metric": column, "modality": m, "target": t, "case_value": value,
                             "population_mean": float(p.mean()) if len(p) else np.nan,
                             "population_sd": float(p.std(ddof=1)) if len(p) > 1 else np.nan,
                             "population_n": len(p),
                             "fraction_below": float((p < value).mean()) if len(p) and np.isfinite(value) else np.nan})
    import pandas as pd

    return pd.DataFrame(rows, columns=["metric", "modality", "target", "case_value", "population_mean",
                                       "population_sd", "population_n", "fraction_below"])


def plot_case_study(summary: pd.DataFrame, subject: str, columns: list[str], path: str | Path,
                    force: bool = False) -> dict:
    """One panel per column: per target and modality, the population subjects (dots, and a bar of
    their mean with +- sd) and the case-study ``subject`` (black diamond, ``gid`` ``case:<column>:<m>:<t>``).
    Returns ``{"path", "table", "figure"}`` (``case_study_table``)."""
    table = case_study_table(summary, subject, columns)
    pop = _population(summary)
    n = len(columns)
    ncols = 2
    nrows = (n + ncols - 1) // ncols
    fig = _figure((11, 2.9 * nrows + 0.8))
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).ravel()
    width = 0.8 / len(MODALITIES)
    subjects = sorted(set(pop["subject"]), key=natural_key)
    case_values = {(r.metric, r.modality, r.target): r.case_value for r in table.itertuples()}
    for ax, column in zip(axes, columns, strict=False):
        cells = cell_values(pop, column)
        for i, m in enumerate(MODALITIES):
            # one bar, error bar and dot artist per modality and panel (all its targets), drawn as
            # one per cell would be; the diamonds stay one per cell, on top, for their gids
            x = {t: j + (i - (len(MODALITIES) - 1) / 2) * width for j, t in enumerate(TARGETS)}
            drawn = [t for t in TARGETS if (m, t) in cells]
            if drawn:
                values = [cells[(m, t)] for t in drawn]
                sds = np.array([v.std(ddof=1) if len(v) > 1 else np.nan for v in values])
                ax.bar([x[t] for t in drawn], [v.mean() for v in values], width,
                       yerr=sds if np.isfinite(sds).any() else None, color=COLORS[m], alpha=0.35, capsize=2)
                ax.plot(np.concatenate([np.full(len(v), x[t]) for t, v in zip(drawn, values, strict=True)]),
                        np.concatenate(values), ".", color=COLORS[m], markersize=3)
            for t in TARGETS:
                value = case_values.get((column, m, t), np.nan)
                if np.isfinite(value):
                    (mk,) = ax.plot(x[t], value, "D", color="black", markersize=4)
                    mk.set_gid(f"case:{column}:{m}:{t}")
        quantity, unit, _ = COLUMN_LABELS.get(column, (column, "", ""))
        ax.set_title(f"{quantity} ({unit})", fontsize=8)
        ax.set_xticks(np.arange(len(TARGETS)), TARGETS, fontsize=7)
        ax.axhline(0, color="black", linewidth=0.5)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(f"case study {subject} (black diamonds) against the population", fontsize=10)
    caption = (f"Bars: mean over the population's {_subjects_text(subjects)} of each subject's value, +- sd; "
               f"dots: each population subject; black diamonds: {subject}; colours: AB grey, EP orange, TS green, "
               "JS purple. No statistics: one case-study subject.")
    out = _save(fig, Path(path), force)
    return {"path": out, "table": table, "caption": caption, "figure": fig}

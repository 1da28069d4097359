"""PNG figures of ``synergy analyze``: grouped bars per target and modality, drawn from the summary
table only (so what is plotted is what ``summary.csv`` says).

Each bar is the mean over subjects of the summary value of that subject x modality x target
(with one subject: that subject's value); error bars, with two or more subjects, are the standard
deviation across subjects. Degrees never appear: every plotted metric is in s, m or unitless.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend chosen before pyplot loads)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from toolkit.errors import SynergyInputError  # noqa: E402
from toolkit.io.atomic import write_atomic  # noqa: E402
from toolkit.trial import MODALITIES, TARGETS  # noqa: E402

FIGURES = {
    "completion_time": ("completion_time_s", "median completion time (s)"),
    "trunk_displacement": ("c7_displacement_m", "C7 (trunk) displacement (m)"),
    "smoothness": ("hand_sparc", "hand smoothness, SPARC (-)"),
}
"""Figure name -> (summary column, axis label). File ``<name>.png``."""
COLORS = {"AB": "#4d4d4d", "EP": "#d95f02", "TS": "#1b9e77", "JS": "#7570b3"}


def figure_data(summary: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) arrays (len(MODALITIES), len(TARGETS)) over subjects of ``summary[column]``;
    NaN where a modality/target is absent (not drawn), std NaN with fewer than 2 subjects."""
    if column not in summary:
        raise SynergyInputError(f"summary: no column {column!r}")
    mean = np.full((len(MODALITIES), len(TARGETS)), np.nan)
    std = np.full_like(mean, np.nan)
    for i, m in enumerate(MODALITIES):
        for j, t in enumerate(TARGETS):
            v = summary.loc[(summary["modality"] == m) & (summary["target"] == t), column].dropna()
            if len(v):
                mean[i, j] = v.mean()
                std[i, j] = v.std(ddof=1) if len(v) > 1 else np.nan
    return mean, std


def plot_summary(summary: pd.DataFrame, out_dir: str | Path, force: bool = False) -> dict[str, dict]:
    """Write ``completion_time.png``, ``trunk_displacement.png`` and ``smoothness.png`` in
    ``out_dir`` (atomic; ``OutputExistsError`` on an existing file unless ``force``). Returns, per
    figure, ``{"path", "column", "mean", "std"}``: the exact arrays drawn (``figure_data``)."""
    out_dir = Path(out_dir)
    drawn = {}
    for name, (column, label) in FIGURES.items():
        mean, std = figure_data(summary, column)
        fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
        width = 0.8 / len(MODALITIES)
        x = np.arange(len(TARGETS))
        for i, m in enumerate(MODALITIES):
            if np.isnan(mean[i]).all():
                continue
            err = None if np.isnan(std[i]).all() else std[i]
            ax.bar(x + (i - (len(MODALITIES) - 1) / 2) * width, mean[i], width, yerr=err,
                   color=COLORS[m], label=m, capsize=2)
        ax.set_xticks(x, TARGETS)
        ax.set_ylabel(label)
        n_subjects = summary["subject"].nunique()
        ax.set_title(f"{label.split(' (')[0]} per target and modality ({n_subjects} subject(s))", fontsize=9)
        ax.axhline(0, color="black", linewidth=0.5)
        ax.legend(fontsize=8, ncols=len(MODALITIES), loc="best")
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        plt.close(fig)
        path = write_atomic(out_dir / f"{name}.png", buf.getvalue(), force=force)
        drawn[name] = {"path": path, "column": column, "mean": mean, "std": std}
    return drawn

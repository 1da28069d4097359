"""Tables and figure of counterfactual rows (:meth:`~toolkit.recordings.counterfactual.Counterfactual.rows`
and the resampled paths of :mod:`~toolkit.recordings.counterfactual_dataset`), each saying that the
counterfactual is an open-loop replay."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from toolkit.recordings.counterfactual import SYNERGIES


def summary_table(rows: Sequence[Mapping]) -> str:
    """Median over stretches per modality and synergy of the deviations (mm), as text; says that
    the counterfactual rows are an open-loop replay."""
    import pandas as pd
    df = pd.DataFrame(list(rows))
    if df.empty:
        return "no enabled stretches"
    order = ["recorded", *[s for s in SYNERGIES if s in set(df["synergy"])]]
    lines = ["Counterfactual replay (open loop: the person's recorded motion, who would have adapted to "
             "a different elbow). Medians over stretches, mm:",
             f"{'modality':<9}{'synergy':<10}{'n':>5}{'max in-plane':>14}{'max out-of-plane':>18}"
             f"{'rms in-plane':>14}{'travel':>9}{'final to target':>17}"]
    for mod in sorted(set(df["modality"])):
        for syn in order:
            g = df[(df["modality"] == mod) & (df["synergy"] == syn)]
            if g.empty:
                continue
            med = g.median(numeric_only=True) * 1e3
            lines.append(f"{mod:<9}{syn:<10}{len(g):>5}{med['max_in_plane_m']:>14.1f}"
                         f"{med['max_out_of_plane_m']:>18.1f}{med['rms_in_plane_m']:>14.1f}{med['travel_m']:>9.1f}"
                         f"{med['final_target_distance_m']:>17.1f}")
    return "\n".join(lines)


def subject_summary(rows: Sequence[Mapping]):
    """Per subject x modality x synergy: stretch count and medians of the stretch metrics, with the
    ratio of the median max in-plane deviation to ``planar``'s (``in_plane_ratio_to_planar``)."""
    import pandas as pd
    df = pd.DataFrame(list(rows))
    metrics = ["max_in_plane_m", "max_out_of_plane_m", "rms_in_plane_m", "rms_out_of_plane_m", "travel_m",
               "final_target_distance_m", "time_at_limit_s", "hand_residual_median_m", "max_palm_rotation_rad"]
    g = df.groupby(["subject", "modality", "synergy"], sort=True)
    out = g[metrics].median().reset_index()
    out.insert(3, "n_stretches", g.size().values)
    planar = out[out["synergy"] == "planar"].set_index(["subject", "modality"])["max_in_plane_m"]
    out["in_plane_ratio_to_planar"] = [
        row.max_in_plane_m / planar.get((row.subject, row.modality), math.nan) for row in out.itertuples()]
    out.insert(0, "note", "open-loop replay of recorded motion")
    return out


COLORS = {"recorded": "black", "planar": "tab:red", "general": "tab:blue", "closed": "tab:green",
          "target": "tab:purple", "wrist": "tab:orange"}


def plot_paths(paths: Sequence[Mapping], target: str):
    """Figure: recorded vs counterfactual grasp-point paths of one target, deviation in the arm's
    plane (top) and out of it (bottom) against travel along the aim line (mm)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    seen = set()
    for p in paths:
        if p["target"] != target:
            continue
        c = COLORS.get(p["synergy"], "gray")
        label = p["synergy"] if p["synergy"] not in seen else None
        seen.add(p["synergy"])
        a = np.asarray(p["along"]) * 1e3
        axes[0].plot(a, np.asarray(p["in_plane"]) * 1e3, color=c, lw=0.7, alpha=0.6, label=label)
        axes[1].plot(a, np.asarray(p["out_of_plane"]) * 1e3, color=c, lw=0.7, alpha=0.6)
    axes[0].set_ylabel("in the arm's plane (mm)")
    axes[1].set_ylabel("out of the plane (mm)")
    axes[1].set_xlabel("travel along the aim line (mm)")
    axes[0].set_title(f"{target}: recorded vs counterfactual hand paths\n"
                      "(open-loop replay: the person would have adapted)", fontsize=10)
    if seen:
        axes[0].legend(fontsize=8, ncol=3)
    for ax in axes:
        ax.axhline(0.0, color="gray", lw=0.5)
    fig.tight_layout()
    return fig

"""Analyse the recorded trials of every subject in a data set: per-trial metrics, the far-target
summary per subject and modality and the paper's tests, then (optionally) the figures.

    .venv/bin/python examples/analyze_shared_data.py [DATASET_ROOT] [FIGURE_DIR]

DATASET_ROOT defaults to ../shared/data/vrproep beside the repository. The same outputs, as
files, come from ``synergy analyze DATASET_ROOT -o results/``.
"""

import sys
from pathlib import Path

import pandas as pd

from toolkit.analysis.dataset import analyze, print_progress
from toolkit.analysis.stats import glm_tests
from toolkit.viz.figures import plot_summary

root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1].parent / "shared/data/vrproep"
result = analyze(root, progress=print_progress)
print(f"{len(result.trials)} trials, subjects: {', '.join(sorted(result.trials['subject'].unique()))}")

pd.set_option("display.width", 160)
far = result.summary[result.summary["target"] == "far"].set_index(["subject", "modality"])
print("\nFar target, last 10 trials per subject and modality:")
print(far[["completion_time_s", "release_time_s", "terminal_error_m", "hand_sparc", "c7_displacement_m",
           "acromion_displacement_m", "hand_path_variability", "hand_path_difference"]].round(3).to_string())

stats = glm_tests(result.trials, result.summary)
tukey = stats[(stats["target"] == "far") & (stats["metric"] == "completion_time_s") & (stats["test"] == "tukey")]
note = tukey["note"].iloc[0] if len(tukey) else ""
print(f"\nFar target, completion time (log), Tukey comparisons{f' ({note})' if note else ''}:")
print(tukey[["group1", "group2", "statistic", "p_value", "significant"]].round(4).to_string(index=False))

if len(sys.argv) > 2:
    for name, info in plot_summary(result.summary, sys.argv[2]).items():
        print(f"wrote {info['path']} ({name})")

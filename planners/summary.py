"""What ``synergy simulate`` and ``synergy demo`` report of a simulated trial: its
:class:`TrialSummary` (:func:`summary_row`), the :class:`TrialLog` a run's ``measure`` sends back
(:func:`trial_log`) and the per modality and target table of them (:func:`summary_table`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planners.log_frame import CLEARANCE_COLUMNS, to_log
from planners.subjects import ab_subject
from planners.targets import target_position
from toolkit.arm.subject import Subject
from toolkit.recordings.trial import Trial


@dataclass(frozen=True)
class TrialSummary:
    """The figures of one simulated trial that :func:`summary_table` reports (m, s)."""

    modality: str
    target: str
    completion_time: float
    terminal_error: float
    """Distance of the final hand position from the simulated target."""
    c7_displacement: float
    min_clearance: float | None
    """Smallest clearance of the prosthesis from the body (prosthetic trials), else ``None``."""
    hand_enters_body: bool | None


def summary_row(trial: Trial, subject: Subject) -> TrialSummary:
    """:class:`TrialSummary` of ``trial``, one reach of ``subject``."""
    from toolkit.analysis import metrics

    goal = to_log(target_position(ab_subject(subject) if trial.modality == "AB" else subject, trial.target))
    clear, inside = None, None
    if all(c in trial.extra for c in CLEARANCE_COLUMNS):
        clear, inside = float(trial.extra["min_clearance"][0]), bool(trial.extra["hand_enters_body"][0])
    return TrialSummary(trial.modality, trial.target, metrics.completion_time(trial.t),
                        metrics.terminal_error(trial.hand[-1], goal), metrics.displacement(trial.c7), clear, inside)


@dataclass(frozen=True)
class TrialLog:
    """A simulated trial as ``synergy simulate`` writes it: its place in the VRProEP layout, the
    log's text and its :class:`TrialSummary`."""

    subject: str
    modality: str
    session: int
    iteration: int
    text: str
    summary: TrialSummary


def trial_log(trial: Trial, subjects: Mapping[str, Subject]) -> TrialLog:
    """``trial``'s :class:`TrialLog` (``subjects``: the run's subjects by name). A ``measure`` of
    :func:`planners.experiment.run_experiment`: the log is formatted where the reach ran (most of a log write's cost,
    :func:`toolkit.recordings.log_writer.format_trial`), and only its text comes back."""
    from toolkit.recordings.log_writer import format_trial

    return TrialLog(trial.subject, trial.modality, trial.session, trial.iteration, format_trial(trial),
                    summary_row(trial, subjects[trial.subject]))


def summary_table(rows: Sequence[TrialSummary]) -> str:
    """Per modality and target (in the order the rows first name them): the median completion
    time, the mean terminal error against the simulated target, the mean C7 displacement, and for
    prosthetic trials the smallest clearance of the prosthesis from the body and how many trials
    had the hand enter it, as a text table. ``rows``: :func:`summary_row` of each trial."""
    lines = [f"{'modality':<9}{'target':<7}{'n':>4}{'t_f median (s)':>16}{'terminal error (mm)':>21}"
             f"{'C7 displacement (mm)':>22}{'min clearance (mm)':>20}{'hand in body':>14}"]
    modalities = list(dict.fromkeys(r.modality for r in rows))
    targets = list(dict.fromkeys(r.target for r in rows))
    for modality in modalities:
        for name in targets:
            group = [r for r in rows if r.modality == modality and r.target == name]
            if not group:
                continue
            tf = np.median([r.completion_time for r in group])
            err = np.mean([r.terminal_error for r in group])
            c7 = np.mean([r.c7_displacement for r in group])
            row = f"{modality:<9}{name:<7}{len(group):>4}{tf:>16.2f}{err * 1e3:>21.1f}{c7 * 1e3:>22.1f}"
            clears = [r.min_clearance for r in group if r.min_clearance is not None]
            if len(clears) == len(group):
                clear = min(clears)
                inside = sum(bool(r.hand_enters_body) for r in group)
                row += f"{clear * 1e3:>20.1f}{inside:>14d}"
            else:
                row += f"{'-':>20}{'-':>14}"
            lines.append(row)
    return "\n".join(lines)


__all__ = ["TrialLog", "TrialSummary", "summary_row", "summary_table", "trial_log"]

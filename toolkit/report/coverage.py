"""Which logs of the protocol a data set lacks: every subject and modality is checked against the
paper's sequence (three sets, ``session_1``..``session_3``, of 40 iterations ``i_1``..``i_40``, 10
per target), so a missing log is named, not closed over silently.

:func:`missing_logs` gives plain sentences: a subject's absent sets (a copy holding the last set
only), the iterations absent inside a set that is there, and the logs that were found but skipped
as unreadable (``skip_bad``).
"""

from __future__ import annotations

from pathlib import Path

from toolkit.analysis.dataset import AnalysisResult
from toolkit.errors import LogFormatError
from toolkit.protocol import MODALITIES
from toolkit.recordings.trial_files import parse_trial_path

SETS = (1, 2, 3)
"""Session numbers of the protocol: three sets per modality (paper, Methods)."""
ITERATIONS_PER_SET = 40
"""Logs ``i_1``..``i_40`` per set: 10 iterations of each of the four targets."""


def _runs(numbers: list[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``"i_1-i_3, i_7"``."""
    runs: list[list[int]] = []
    for n in sorted(numbers):
        if runs and runs[-1][1] == n - 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return ", ".join(f"i_{a}" if a == b else f"i_{a}-i_{b}" for a, b in runs)


def missing_logs(result: AnalysisResult) -> list[str]:
    """Sentences naming every log of the protocol's sequence that the analysed subjects lack."""
    trials = result.trials
    skipped: dict[tuple[str, str, int], set[int]] = {}
    for path, _ in result.skipped:
        try:
            f = parse_trial_path(Path(path))
        except LogFormatError:
            continue
        skipped.setdefault((f.subject, f.modality, f.session), set()).add(f.iteration)
    have: dict[tuple[str, str, int], set[int]] = {}
    for s, m, k, i in zip(trials["subject"], trials["modality"], trials["session"], trials["iteration"],
                          strict=True):
        have.setdefault((s, m, int(k)), set()).add(int(i))
    subjects = list(dict.fromkeys(trials["subject"]))
    out = []
    for subject in subjects:
        modalities = [m for m in MODALITIES if any((subject, m, k) in have for k in SETS)]
        absent_sets: dict[tuple[int, ...], list[str]] = {}
        for m in modalities:
            sets = tuple(k for k in SETS if (subject, m, k) not in have and (subject, m, k) not in skipped)
            if sets:
                absent_sets.setdefault(sets, []).append(m)
        for sets, mods in absent_sets.items():
            names = ", ".join(f"session_{k}" for k in sets)
            out.append(f"{subject} {' '.join(mods)}: set(s) {names} absent ({len(sets) * ITERATIONS_PER_SET} "
                       f"logs per modality); only {', '.join(f'session_{k}' for k in SETS if k not in sets)} "
                       "analysed.")
        for m in modalities:
            for k in SETS:
                got, bad = have.get((subject, m, k)), skipped.get((subject, m, k), set())
                if got is None and not bad:
                    continue
                gone = [i for i in range(1, ITERATIONS_PER_SET + 1) if i not in (got or set()) and i not in bad]
                extra = sorted(i for i in (got or set()) if i > ITERATIONS_PER_SET)
                if gone:
                    out.append(f"{subject} {m} session_{k}: log(s) {_runs(gone)} missing "
                               f"({len(gone)} of {ITERATIONS_PER_SET}).")
                if bad:
                    out.append(f"{subject} {m} session_{k}: log(s) {_runs(sorted(bad))} skipped as unreadable.")
                if extra:
                    out.append(f"{subject} {m} session_{k}: log(s) {_runs(extra)} beyond the protocol's "
                               f"{ITERATIONS_PER_SET} analysed as well.")
    return out

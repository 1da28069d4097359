"""A synthetic data set the size of the published one, written as VRProEP logs.

16 subjects (S1-S15 able-bodied, ``type`` 2; S16 a case study, ``type`` 0) x 4 modalities x 3
sessions x 40 trials (10 per target) = 7,680 logs in the published layout. Each subject is a
simulated user (``planners.subjects.sample_subjects``); ``planners.experiment.run_experiment``
gives two reaches per modality and target, and every logged trial is one of them, time-scaled by
a factor in [0.85, 1.2] (linear interpolation onto the 90 Hz grid) with smooth positional noise
of a few millimetres on the hand and the trackers (and a 6 mm scatter of the hand's end point),
so no two logs are equal. Columns, order and
formats are those of ``toolkit.recordings.log_writer.write_trial`` (numbers with 7 significant digits here,
to write 7,680 files quickly).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.log_format import COLUMNS
from toolkit.recordings.log_writer import _trial_columns
from toolkit.recordings.trial import Tracker, Trial
from toolkit.recordings.trial_files import trial_path

SUBJECTS, SESSIONS, PER_TARGET = 16, 3, 10
DT = 1 / 90


def _warp(trial: Trial, factor: float, rng: np.random.Generator) -> Trial:
    """``trial`` run ``factor`` times as long, resampled at 90 Hz, positions with smooth noise."""
    t_old = trial.t - trial.t[0]
    n = max(int(round(t_old[-1] * factor / DT)) + 1, 4)
    t = np.arange(n) * DT
    s = t / factor

    def interp(x):
        x = np.asarray(x, dtype=np.float64)
        return np.column_stack([np.interp(s, t_old, col) for col in x.reshape(len(t_old), -1).T]).reshape(
            (n,) + x.shape[1:])

    def noisy(p, end_scatter=0.0):
        # a smooth bump (zero at both ends) and, for the hand, a scatter of the end point
        ramp = np.linspace(0, 1, n)[:, None]
        bump = np.sin(np.pi * ramp) * rng.normal(0, 0.004, 3)
        return interp(p) + bump + ramp * rng.normal(0, end_scatter, 3)

    trackers = {name: Tracker(noisy(tr.position), interp(tr.angles), interp(tr.angular_velocity) / factor)
                for name, tr in trial.trackers.items()}
    enable = None if trial.enable is None else interp(trial.enable.astype(float)) > 0.5
    return Trial(trial.modality, trial.target, t, noisy(trial.hand, 0.006), interp(trial.hand_orientation), trackers,
                 elbow_angle=None if trial.elbow_angle is None else interp(trial.elbow_angle),
                 elbow_velocity=None if trial.elbow_velocity is None else interp(trial.elbow_velocity) / factor,
                 emg=None if trial.emg is None else interp(trial.emg), enable=enable)


def _write(trial: Trial, path: Path) -> None:
    columns = _trial_columns(trial, path)
    names = list(COLUMNS[trial.modality])
    cells = []
    for name in names:
        values = columns[name]
        if name == "enable":
            cells.append(np.where(values, "True", "False"))
        elif name == "loc":
            cells.append(values.astype(int).astype(str))
        else:
            cells.append(np.char.mod("%.7g", values))
    rows = [",".join(r) for r in zip(*cells, strict=True)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(",".join(names) + "\n" + "\n".join(rows) + "\n")


def write_dataset(root: str | Path, subjects: int = SUBJECTS, sessions: int = SESSIONS, seed: int = 0) -> int:
    """Write the data set under ``root/Raw``; returns the number of logs written."""
    from planners.experiment import run_experiment
    from planners.subjects import sample_subjects

    root = Path(root)
    rng = np.random.default_rng(seed)
    people = sample_subjects(subjects, rng)
    base = run_experiment(people, "all", "all", 2, seed=seed, processes=2)
    pool: dict[tuple[str, str, str], list[Trial]] = {}
    for tr in base:
        pool.setdefault((tr.subject, tr.modality, tr.target), []).append(tr)
    n = 0
    for k, person in enumerate(people, start=1):
        name = f"S{k}"
        info = person.to_vrproep() | {"id": name, "type": 0 if k == subjects and subjects > 1 else 2}
        (root / "Raw" / name).mkdir(parents=True, exist_ok=True)
        (root / "Raw" / name / "userInfo.json").write_text(json.dumps(info))
        for modality in MODALITIES:
            for session in range(1, sessions + 1):
                for i in range(PER_TARGET * len(TARGETS)):
                    target = TARGETS[i % len(TARGETS)]
                    choices = pool[(person.name, modality, target)]
                    trial = _warp(choices[i % len(choices)], float(rng.uniform(0.85, 1.2)), rng)
                    _write(trial, trial_path(root, name, modality, session, i + 1))
                    n += 1
    return n


if __name__ == "__main__":  # pragma: no cover
    import sys
    import time

    start = time.perf_counter()
    count = write_dataset(sys.argv[1])
    print(f"{count} logs in {time.perf_counter() - start:.1f} s")

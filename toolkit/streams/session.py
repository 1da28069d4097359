"""An online session written as the platform recorded it: VRProEP logs, one per trial, and the
subject's files beside them, so that ``synergy analyze``, ``replay`` and ``report`` read it like
any recording.

A session is ``DIR/Raw/<subject>/Data/<Folder>/Motion/session_<k>/i_<n>.csv`` with ``k`` the
first session number not yet in ``DIR`` and one log per trial: per marked trial with a marker
stream (:mod:`toolkit.streams.markers`), else a new trial begins where the input's ``t`` channel
starts again or its ``loc`` changes (without either the run is one trial). ``userInfo.json`` (and
any ``avatarInfo*.json`` beside it) is copied to ``DIR/Raw/<subject>/``. The session folder, every
log of it, appears as a whole or not at all (:func:`toolkit.io.atomic.publish_tree`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError, OutputExistsError
from toolkit.io.atomic import publish_tree, staged_output, write_atomic
from toolkit.protocol import MODALITY_FOLDERS, TARGETS, TRACKER_SUFFIX
from toolkit.recordings.log_format import COLUMNS, TRACKER_CHANNELS
from toolkit.recordings.log_writer import write_trial
from toolkit.recordings.trial import Tracker, Trial

RECORDED_OWN = ("loc", "t", "enable")
"""Log columns the session fills itself: the target, the time and the interface's flag."""


def recorded_channels(modality: str) -> tuple[str, ...]:
    """The log columns of ``modality`` that the input streams must carry for a session."""
    return tuple(c for c in COLUMNS[modality] if c not in RECORDED_OWN)


def trial(columns: dict[str, np.ndarray], modality: str, subject: Subject, side: str, session: int,
          iteration: int) -> Trial:
    """The :class:`Trial` of one trial's log ``columns`` (log units: hand orientation in degrees,
    ``enable`` 0/1, ``loc`` the target index)."""

    def tracker(name: str) -> Tracker:
        block = np.column_stack([columns[c + TRACKER_SUFFIX[name]] for c in TRACKER_CHANNELS])
        return Tracker(position=block[:, 6:9], angles=block[:, 3:6], angular_velocity=block[:, 0:3])

    def stack(names) -> np.ndarray:
        return np.column_stack([columns[c] for c in names])

    return Trial(
        modality=modality, target=TARGETS[int(columns["loc"][0])], t=columns["t"],
        hand=stack(("xHand", "yHand", "zHand")), hand_orientation=np.deg2rad(stack(("aHand", "bHand", "gHand"))),
        trackers={name: tracker(name) for name in ("upper_arm", "acromion", "c7")},
        elbow_angle=columns["qE"], elbow_velocity=columns["qDotE"],
        emg=stack(("emgA", "emgB")) if modality == "EP" else None, enable=columns["enable"] != 0,
        subject=subject.name, session=session, iteration=iteration, side=side)


def split(t: np.ndarray, loc: np.ndarray) -> list[slice]:
    """The trials of a run: a new one wherever ``t`` does not increase or ``loc`` changes."""
    starts = [0, *(np.flatnonzero((np.diff(t) <= 0) | (np.diff(loc) != 0)) + 1).tolist(), t.shape[0]]
    return [slice(a, b) for a, b in zip(starts[:-1], starts[1:], strict=True) if b > a]


def subject_files(subject_path: Path) -> list[Path]:
    folder = subject_path.parent
    return [subject_path, *sorted(folder.glob("avatarInfo*.json"))]


def check_subject_files(out_dir: Path, subject: Subject, subject_path: Path) -> None:
    """Refuse, before a session starts, a ``DIR/Raw/<subject>/`` whose subject files differ."""
    dest = out_dir / "Raw" / subject.name
    for path in subject_files(subject_path):
        target = dest / ("userInfo.json" if path == subject_path else path.name)
        if target.exists() and target.read_bytes() != path.read_bytes():
            raise OutputExistsError(f"{target}: exists and differs from {path}; a session of subject {subject.name!r} "
                                    "goes beside the same subject files (choose another -o)")


def write_session(out_dir: str | Path, rows: dict[str, np.ndarray], modality: str, subject: Subject,
                  subject_path: Path, side: str, pieces: list[slice] | None = None) -> list[Path]:
    """Write the run ``rows`` (log columns, one row per stepped sample) as a session under
    ``out_dir`` (module notes), one log per slice of ``pieces`` (default :func:`split`); returns
    the logs written."""
    out_dir = Path(out_dir)
    check_subject_files(out_dir, subject, subject_path)
    motion = out_dir / "Raw" / subject.name / "Data" / MODALITY_FOLDERS[modality] / "Motion"
    k = 1
    while (motion / f"session_{k}").exists():
        k += 1
    if pieces is None:
        pieces = split(rows["t"], rows["loc"])
    trials = [trial({c: v[s] for c, v in rows.items()}, modality, subject, side, k, n)
              for n, s in enumerate(pieces, start=1)]
    with staged_output(out_dir) as stage:
        folder = stage / f"session_{k}"
        for t in trials:
            path = folder / f"i_{t.iteration}.csv"
            try:
                write_trial(t, path)
            except LogFormatError as exc:
                raise LogFormatError(f"session trial {t.iteration}: {exc}") from None
        dest = out_dir / "Raw" / subject.name
        for path in subject_files(subject_path):
            target = dest / ("userInfo.json" if path == subject_path else path.name)
            if not target.exists():
                write_atomic(target, path.read_bytes())
        motion.mkdir(parents=True, exist_ok=True)
        publish_tree(folder, motion / f"session_{k}")
    return [motion / f"session_{k}" / f"i_{t.iteration}.csv" for t in trials]

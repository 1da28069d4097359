"""Writing VRProEP trial logs: a ``Trial`` as the text of its modality's log
(:mod:`~toolkit.recordings.log_format`), read back equal by :mod:`~toolkit.recordings.vrproep`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from toolkit.errors import LogFormatError
from toolkit.io.atomic import write_atomic
from toolkit.protocol import MODALITIES, TARGETS, TRACKER_SUFFIX
from toolkit.recordings.log_format import COLUMNS, HAND_COLUMNS, TRACKERS_OF, tracker_columns
from toolkit.recordings.trial import Trial


def _trial_columns(trial: Trial, path: Path) -> dict[str, np.ndarray]:
    """The log columns of ``trial`` (log units), checked for presence, length and finiteness."""
    modality = trial.modality
    if modality not in COLUMNS:
        raise LogFormatError(f"{path}: trial modality {modality!r} is not one of {', '.join(MODALITIES)}")
    if trial.target not in TARGETS:
        raise LogFormatError(f"{path}: trial target {trial.target!r} is not one of {', '.join(TARGETS)}")
    n = trial.n
    out: dict[str, np.ndarray] = {"loc": np.full(n, float(TARGETS.index(trial.target))), "t": trial.t}

    def put(names: tuple[str, ...], value, field: str) -> None:
        if value is None:
            raise LogFormatError(f"{path}: trial field {field} is required for modality {modality}, got None")
        arr = np.asarray(value, dtype=np.float64)
        arr = arr.reshape(n, -1) if arr.ndim == 1 and len(names) == 1 else arr
        if arr.shape != (n, len(names)):
            raise LogFormatError(
                f"{path}: trial field {field} has shape {arr.shape}, expected ({n}, {len(names)})"
            )
        for k, name in enumerate(names):
            out[name] = arr[:, k]

    for name in TRACKERS_OF[modality]:
        tracker = trial.trackers.get(name)
        if tracker is None:
            raise LogFormatError(f"{path}: trial has no {name} tracker, required for modality {modality}")
        cols = tracker_columns(TRACKER_SUFFIX[name])
        put(cols[0:3], tracker.angular_velocity, f"trackers[{name!r}].angular_velocity")
        put(cols[3:6], tracker.angles, f"trackers[{name!r}].angles")
        put(cols[6:9], tracker.position, f"trackers[{name!r}].position")
    put(HAND_COLUMNS[:3], trial.hand, "hand")
    put(HAND_COLUMNS[3:], None if trial.hand_orientation is None else np.rad2deg(trial.hand_orientation),
        "hand_orientation")
    put(("t",), trial.t, "t")
    if modality != "AB":
        put(("qE",), trial.elbow_angle, "elbow_angle")
        put(("qDotE",), trial.elbow_velocity, "elbow_velocity")
        put(("enable",), trial.enable, "enable")
    if modality == "EP":
        put(("emgA", "emgB"), trial.emg, "emg")
    for name, value in trial.extra.items():
        if name in out or name in COLUMNS[modality]:
            raise LogFormatError(f"{path}: trial extra column {name!r} clashes with a log column")
        put((name,), value, f"extra[{name!r}]")
    for name, arr in out.items():
        if not np.isfinite(arr).all():
            raise LogFormatError(f"{path}: trial column {name} has non-finite values")
    if n == 0 or not (np.diff(out["t"]) > 0).all():
        raise LogFormatError(f"{path}: trial t must be non-empty and strictly increasing")
    return out


def _format_number(x: float) -> str:
    text = repr(x)  # shortest string that parses back to the same float64
    return text[:-2] if text.endswith(".0") else text


def write_trial(trial: Trial, path: str | Path, force: bool = False) -> Path:
    """Write ``trial`` as a VRProEP log (:func:`format_trial`). Atomic; refuses an existing file
    unless ``force`` (``OutputExistsError``)."""
    path = Path(path)
    return write_atomic(path, format_trial(trial, path), force=force)


def format_trial(trial: Trial, path: str | Path | None = None) -> str:
    """The text of ``trial`` as a VRProEP log: the column order of its modality (``COLUMNS``),
    then any ``extra`` columns; hand orientation in degrees, ``enable`` as ``True``/``False``,
    numbers in the shortest form that reads back to the same float64. ``path`` (the file it is
    for) only names it in errors. Most of a write's time (about 10 ms for a 2 s reach): where
    trials are made in worker processes, format them there."""
    columns = _trial_columns(trial, Path(path) if path is not None else Path(f"<{trial.modality} trial>"))
    names = [*COLUMNS[trial.modality], *trial.extra]
    text_columns = []
    for name in names:
        values = columns[name]
        if name == "enable":
            text_columns.append(["True" if v else "False" for v in values.tolist()])
        elif name == "loc":
            text_columns.append([str(int(v)) for v in values.tolist()])
        else:
            # _format_number of each value: repr() at C speed, then the ".0" cut where it can
            # occur (whole numbers: the repr of any other float does not end in ".0").
            text = list(map(repr, values.tolist()))
            for k in np.flatnonzero(values == np.trunc(values)).tolist():
                text[k] = _format_number(float(values[k]))
            text_columns.append(text)
    rows = map(",".join, zip(*text_columns, strict=True))
    return ",".join(names) + "\n" + "".join(r + "\n" for r in rows)


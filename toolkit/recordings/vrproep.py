"""Reading VRProEP trial logs into ``Trial`` (log world frame, SI units, radians): one log
(:func:`read_trial`) or many in batches (:func:`read_trials`, :func:`iter_trials`).

The format is :mod:`~toolkit.recordings.log_format`'s, the paths those of
:mod:`~toolkit.recordings.trial_files`. Every malformed input raises ``LogFormatError`` naming the
file (and the line/column). A trial's arm (``Trial.side``) comes from its subject's ``userInfo.json``
(:mod:`~toolkit.recordings.subject_files`).
"""

from __future__ import annotations

import codecs
import csv
import io
import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError
from toolkit.protocol import MODALITIES, MODALITY_FOLDERS, SIDES, TARGETS, TRACKER_SUFFIX
from toolkit.recordings.log_format import (
    COLUMNS,
    DT_TOLERANCE,
    HAND_COLUMNS,
    PLATFORM_DT,
    TRACKERS_OF,
    tracker_columns,
)
from toolkit.recordings.subject_files import subject_side
from toolkit.recordings.trial import Tracker, Trial
from toolkit.recordings.trial_files import TrialFile, parse_trial_path

_BOOL = {"True": 1.0, "False": 0.0}
_SPACES = (b" ", b"\t", b"\v", b"\f")
BATCH_BYTES = 8 << 20
""":func:`read_trials` parses at most about this many bytes of logs in one pandas call (its
buffers take some three times as much)."""
_ITER_BATCH = 60  # logs per read_trials call of iter_trials: a pandas call costs about 13 M instructions, a log 5 M
_FOREARM = tracker_columns(TRACKER_SUFFIX["forearm"])  # AB's own columns
_LAYOUT = {modality: frozenset(names) for modality, names in COLUMNS.items()}
_TRACKED_COLUMNS = {modality: tuple(name for tracker in TRACKERS_OF[modality]
                                    for name in tracker_columns(TRACKER_SUFFIX[tracker])) + HAND_COLUMNS
                    for modality in COLUMNS}
"""Per modality, the columns of its trackers (``TRACKERS_OF`` order) and then of the hand."""


def _enable_value(cell: str) -> float:
    try:
        return _BOOL[cell.strip()]
    except KeyError:
        raise ValueError(cell) from None


def _log_number(cell: str) -> float:
    """A numeric log cell as ``read_trial``'s parser (numpy's ``loadtxt``) reads it; ``ValueError``
    where that parser refuses it. Python's ``float`` alone would also take digits grouped with
    ``_`` (``1_0``) and non-ASCII digits (``\u0661``, ``\uff11``), which ``loadtxt`` and pandas refuse."""
    text = cell.strip()
    if "_" in text or not text.isascii():
        raise ValueError(cell)
    return float(text)


def _diagnose(path: Path, names: list[str], enable_col: int | None) -> LogFormatError:
    """Slow pass after the fast parser failed: the first bad line/cell, by file line number."""
    with open(path, encoding="utf-8-sig") as fh:
        # Lines as loadtxt sees them: split at newlines only (str.splitlines would also split at
        # form feeds, \x1c-\x1e, \x85, \u2028..., which loadtxt takes as spaces within a row).
        lines = fh.read().split("\n")
    if lines and not lines[-1]:
        lines.pop()
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(names):
            last = " (truncated last row?)" if lineno == len(lines) else ""
            return LogFormatError(
                f"{path}: line {lineno} has {len(cells)} fields, the header has {len(names)}{last}"
            )
        for col, cell in enumerate(cells):
            if col == enable_col:
                if cell.strip() not in _BOOL:
                    return LogFormatError(
                        f"{path}: line {lineno}, column enable: {cell!r} is not True or False"
                    )
                continue
            try:
                value = _log_number(cell)
            except ValueError:
                return LogFormatError(f"{path}: line {lineno}, column {names[col]}: {cell!r} is not a number")
            if not np.isfinite(value):
                return LogFormatError(f"{path}: line {lineno}, column {names[col]}: {cell!r} is not finite")
    return LogFormatError(f"{path}: could not parse the data rows")


def _modality_of_columns(col: dict[str, int], modality: str) -> str | None:
    """Another modality whose own columns the header has, else ``None``: ``emgA``/``emgB`` are
    EP's, the forearm tracker (``*E``) AB's, ``qE`` a prosthetic modality's (Jac and Lin logs
    have the same columns)."""
    if modality != "EP" and ("emgA" in col or "emgB" in col):
        return "EP (EMG folder)"
    if modality != "AB" and any(c in col for c in _FOREARM):
        return "AB (Able folder)"
    if modality == "AB" and "qE" in col:
        return "EP, TS or JS (EMG, Jac or Lin folder)"
    return None


def read_trial(csv_path: str | Path, modality: str | None = None, side: str | None = None,
               subject: Subject | None = None) -> Trial:
    """Read one VRProEP trial log into a ``Trial`` (log world frame, SI units, radians).

    Modality, subject, session and iteration come from the path (``parse_trial_path``). A file
    outside that layout can be read by naming ``modality`` (then session/iteration are 0); inside
    it, ``modality`` must agree with the folder. Columns outside the modality's layout (numeric)
    are kept in ``Trial.extra`` by name, but a log carrying another modality's own columns (sEMG
    in a Jac log, the forearm tracker in an EMG log, ``qE`` in an Able log) is refused. ``t``
    must strictly increase with a median spacing within a factor ``DT_TOLERANCE`` of the
    platform's 1/90 s (a time column in ms or minutes is refused).

    ``side`` (``"right"``/``"left"``), the arm the trial used: if not given, ``subject`` decides
    (:meth:`Subject.trial_side`: ``lefty`` for prosthetic trials, the sound arm for a case
    study's AB trials), else the subject folder's ``Raw/<S>/userInfo.json``; ``"right"`` when the
    log is outside the layout or the subject folder has no ``userInfo.json``.
    """
    path, info, side = _trial_file(csv_path, modality, side, subject)
    try:
        fh = open(path, encoding="utf-8-sig")
    except FileNotFoundError:
        if path.is_symlink():
            target = os.readlink(path)
            raise LogFormatError(f"{path}: broken symbolic link (to {target}, which does not exist)") from None
        raise LogFormatError(f"{path}: trial file not found") from None
    except IsADirectoryError:
        raise LogFormatError(f"{path}: is a directory, expected a trial log (.csv)") from None
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot open ({exc.strerror})") from None
    with fh:
        try:
            header = fh.readline()
        except UnicodeDecodeError:
            raise LogFormatError(f"{path}: not a UTF-8 text file") from None
        names, col = _header(path, header, info.modality)
        enable_col = col.get("enable")
        converters: dict[int | str, Callable[[str], float]] | None = (
            {enable_col: _enable_value} if enable_col is not None else None)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data": handled below
                data = np.loadtxt(fh, delimiter=",", dtype=np.float64, ndmin=2, comments=None,
                                  converters=converters)
        except UnicodeDecodeError:
            raise LogFormatError(f"{path}: not a UTF-8 text file") from None
        except ValueError:
            raise _diagnose(path, names, enable_col) from None
    if data.shape[0] == 0:
        raise LogFormatError(f"{path}: header only, no data rows")
    if data.shape[1] != len(names) or not np.isfinite(data).all():
        raise _diagnose(path, names, enable_col)
    return _trial(path, info, side, col, data)


def read_trials(paths: Iterable[str | os.PathLike]) -> list[Trial | LogFormatError]:
    """``read_trial`` of each of ``paths`` (modality and arm from the path and the subject
    folder), for many logs at once: in order, each log's ``Trial``, or the ``LogFormatError`` that
    ``read_trial`` raises for it (returned, not raised: one bad log leaves the others be).

    The logs that share a header are parsed together (up to ``BATCH_BYTES`` of them at a time), in
    one call of pandas' C reader: about half the instructions of reading them one by one (4.8 M
    against 9.2 M a log of S1). Its float conversion (fast_float, pandas >= 3.1) is correctly
    rounded, as loadtxt's, and accepts the same numbers, except spellings of NaN, which it refuses
    and loadtxt reads (``read_trial`` then refuses them). Cells with whitespace or a leading ``+``
    would take pandas off that path, to a converter that is not always correctly rounded: a log with
    either is read by ``read_trial`` itself, as is any log the batch cannot take whole (a bad cell,
    a short or blank row, a value that is not finite...). So every value and every error is
    ``read_trial``'s (tests compare them).
    """
    paths = _path_list(paths)
    out: list[Trial | LogFormatError | None] = [None] * len(paths)
    groups: dict[tuple[bytes, str], list[tuple[int, Path, TrialFile, str, bytes]]] = {}
    sizes: dict[tuple[bytes, str], int] = {}  # bytes of each group's logs
    for k, csv_path in enumerate(paths):
        try:
            path, info, side = _trial_file(csv_path, None, None, None)
            with open(path, "rb") as fh:
                raw = fh.read()
        except (LogFormatError, OSError):
            continue  # read_trial below says why
        raw = raw[3:] if raw.startswith(codecs.BOM_UTF8) else raw
        end = raw.find(b"\n") + 1
        body = raw[end:]
        if end == 0 or not body or any(c in body for c in _SPACES) or (
                b"+" in body and (body.startswith(b"+") or b",+" in body or b"\n+" in body)):
            continue
        key = (raw[:end], info.modality)
        groups.setdefault(key, []).append((k, path, info, side, body))
        sizes[key] = sizes.get(key, 0) + len(body)
        if sizes[key] >= BATCH_BYTES:  # long recordings: bounded memory
            _read_group(*key, groups.pop(key), out)
            del sizes[key]
    for (header, modality), logs in groups.items():
        _read_group(header, modality, logs, out)
    for k, result in enumerate(out):
        if result is None:
            out[k] = _read_alone(paths[k])
    return out  # type: ignore[return-value]


def iter_trials(paths: Iterable[str | os.PathLike]) -> Iterator[Trial]:
    """The ``Trial`` of each of ``paths``, in order, read in batches by :func:`read_trials` (for a
    reader of a whole data set that keeps only some of them); the first bad log raises its
    ``LogFormatError``, as ``read_trial`` would."""
    paths = _path_list(paths)
    for start in range(0, len(paths), _ITER_BATCH):
        for trial in read_trials(paths[start:start + _ITER_BATCH]):
            if isinstance(trial, LogFormatError):
                raise trial
            yield trial


def _path_list(paths) -> list:
    if isinstance(paths, (str, bytes, os.PathLike)):
        raise LogFormatError(f"paths: expected a list of log paths, got the single path {paths!r} "
                             "(read_trial reads one)")
    return list(paths)


def _read_alone(path) -> Trial | LogFormatError:
    try:
        return read_trial(path)
    except LogFormatError as exc:
        return exc
    except OSError as exc:  # e.g. a read error after the file opened
        return LogFormatError(f"{path}: cannot read ({(exc.strerror or str(exc)).lower()})")
    except UnicodeDecodeError as exc:
        return LogFormatError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})")


def _read_group(header: bytes, modality: str, logs: list, out: list) -> None:
    """Parse the logs of one header in one pandas call and fill their ``out`` slots; a log the
    batch cannot vouch for keeps ``None`` (``read_trials`` reads it alone)."""
    import pandas as pd

    try:
        names, col = _header(logs[0][1], header.decode("utf-8"), modality)
    except (UnicodeDecodeError, LogFormatError):
        return
    bodies = [body if body.endswith(b"\n") else body + b"\n" for *_, body in logs]
    # Rows per log: its newlines (each row ends in one; pandas keeps blank lines, as rows).
    rows = [int(np.count_nonzero(np.frombuffer(body, dtype=np.uint8) == 10)) for body in bodies]
    enable_col = col.get("enable")
    dtype: dict[int, type] = dict.fromkeys(range(len(names)), np.float64)
    if enable_col is not None:
        dtype[enable_col] = object  # pandas' bool parse would also take "true", "TRUE"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # e.g. a row longer than the first: not this batch's
            frame = pd.read_csv(io.BytesIO(b"".join(bodies)), header=None, dtype=dtype, engine="c", na_filter=False,
                                quoting=csv.QUOTE_NONE, index_col=False, skip_blank_lines=False,
                                low_memory=True)
    except (ValueError, Warning):  # pandas' ParserError is a ValueError
        return
    if frame.shape != (sum(rows), len(names)):
        return  # a blank line, a lone carriage return, a short row...
    if enable_col is not None:
        cells = frame.pop(enable_col).to_numpy()
        enabled = cells == "True"
        if not (enabled | (cells == "False")).all():
            return
        frame.insert(enable_col, enable_col, enabled)
    data = frame.to_numpy(dtype=np.float64)
    finite = np.isfinite(data).all(axis=1)
    start = 0
    for (k, path, info, side, _), n in zip(logs, rows, strict=True):
        block, ok, start = data[start:start + n], finite[start:start + n].all(), start + n
        if ok:
            try:
                out[k] = _trial(path, info, side, col, block)
            except LogFormatError as exc:
                out[k] = exc


def _trial_file(csv_path, modality: str | None, side: str | None, subject: Subject | None
                ) -> tuple[Path, TrialFile, str]:
    """``read_trial``'s path, its ``TrialFile`` (modality checked) and the trial's arm."""
    if not isinstance(csv_path, (str, os.PathLike)):
        raise LogFormatError(f"trial: expected the path of a log file, got {type(csv_path).__name__}")
    path = Path(csv_path)
    try:
        info = parse_trial_path(path)
    except LogFormatError:
        if modality is None:
            raise
        if modality not in MODALITIES:
            accepted = ", ".join(MODALITIES)
            raise LogFormatError(f"{path}: modality {modality!r} is not one of {accepted}") from None
        info = TrialFile(path, "", modality, 0, 0)
    if modality is not None and modality != info.modality:
        raise LogFormatError(f"{path}: modality {modality!r} given, but the folder says {info.modality!r}")
    modality = info.modality
    if side is not None and side not in SIDES:
        raise LogFormatError(f"{path}: side {side!r} is not one of {', '.join(SIDES)}")
    if side is None and subject is not None:
        if not isinstance(subject, Subject):
            raise LogFormatError(f"{path}: subject must be a toolkit Subject, got {type(subject).__name__}")
        side = subject.trial_side(modality)
    if side is None:
        side = (subject_side(path.parents[4], modality) if info.subject else None) or "right"
    return path, info, side


def _header(path: Path, header: str, modality: str) -> tuple[list[str], dict[str, int]]:
    """Column names and their indices from a log's header line, checked against ``modality``."""
    if not header.strip():
        raise LogFormatError(f"{path}: empty file (no header line)")
    names = [name.strip() for name in header.rstrip("\r\n").split(",")]
    col = {}
    for k, name in enumerate(names):
        if name in col:
            raise LogFormatError(f"{path}: header repeats column {name!r}")
        col[name] = k
    other = _modality_of_columns(col, modality)
    if other is not None:
        raise LogFormatError(
            f"{path}: the columns are those of modality {other}, but the file is in the "
            f"{MODALITY_FOLDERS[modality]} folder (modality {modality})"
        )
    missing = [name for name in COLUMNS[modality] if name not in col]
    if missing:
        raise LogFormatError(
            f"{path}: missing column(s) {', '.join(missing)} required for modality {modality}"
        )
    return names, col


def _trial(path: Path, info: TrialFile, side: str, col: dict[str, int], data: np.ndarray) -> Trial:
    """The ``Trial`` of a log's parsed rows ``data`` (finite, one column per header name), after
    the checks of its time and target columns."""
    modality = info.modality
    enable_col = col.get("enable")
    t = data[:, col["t"]]
    dt = t[1:] - t[:-1]
    low, high = PLATFORM_DT / DT_TOLERANCE, PLATFORM_DT * DT_TOLERANCE
    if dt.size and not (dt.min() >= low and dt.max() <= high):  # else t increases and its median step is fine
        if not (dt > 0).all():
            k = int(np.argmax(dt <= 0)) + 1
            raise LogFormatError(
                f"{path}: column t must increase; line {k + 2} has t={t[k]:g} after t={t[k - 1]:g}"
            )
        spacing = float(np.median(dt))
        if not low <= spacing <= high:
            raise LogFormatError(
                f"{path}: column t has a median spacing of {spacing:.6g}, expected about 1/90 s "
                f"(accepted {PLATFORM_DT / DT_TOLERANCE:.4g}..{PLATFORM_DT * DT_TOLERANCE:.4g} s): "
                "is the time column in seconds?"
            )
    loc = data[:, col["loc"]]
    if not (loc == loc[0]).all():
        k = int(np.argmax(loc != loc[0]))
        raise LogFormatError(
            f"{path}: column loc must be constant in a trial; line {k + 2} has {loc[k]:g}, line 2 {loc[0]:g}"
        )
    if loc[0] not in (0, 1, 2, 3):
        raise LogFormatError(
            f"{path}: column loc is {loc[0]:g}; accepted 0 (close), 1 (mid), 2 (far), 3 (high)"
        )

    # The trackers' channels and the hand's in one indexing call, each tracker's three a view of it.
    block = data[:, [col[name] for name in _TRACKED_COLUMNS[modality]]]
    trackers = {name: Tracker(position=block[:, 9 * k + 6:9 * k + 9], angles=block[:, 9 * k + 3:9 * k + 6],
                              angular_velocity=block[:, 9 * k:9 * k + 3])
                for k, name in enumerate(TRACKERS_OF[modality])}
    hand = block[:, 9 * len(trackers):]
    prosthetic = modality != "AB"
    return Trial(
        modality=modality,
        target=TARGETS[int(loc[0])],
        t=t.copy(),
        hand=hand[:, 0:3],
        hand_orientation=np.deg2rad(hand[:, 3:6]),
        trackers=trackers,
        elbow_angle=data[:, col["qE"]].copy() if prosthetic else None,
        elbow_velocity=data[:, col["qDotE"]].copy() if prosthetic else None,
        emg=data[:, [col["emgA"], col["emgB"]]] if modality == "EP" else None,
        enable=data[:, enable_col] != 0 if prosthetic else None,
        subject=info.subject,
        session=info.session,
        iteration=info.iteration,
        source=path,
        extra={name: data[:, k].copy() for name, k in col.items() if name not in _LAYOUT[modality]}
        if len(col) > len(_LAYOUT[modality]) else {},
        side=side,
    )

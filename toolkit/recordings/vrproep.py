"""VRProEP trial logs and subject files: read them into ``Trial``/``Subject``, write them back.

Layout on disk (as published in ``Rigaro/TaskSpaceSynergyData2019``)::

    Raw/<S>/userInfo.json, Raw/<S>/avatarInfo.json
    Raw/<S>/Data/<Folder>/Motion/session_<k>/i_<n>.csv
    Raw/S16/Jacobian/<Folder>/Motion/session_<k>/i_<n>.csv     (one case study; avatarInfo_<Type>.json)

``<Folder>`` is ``Able``/``EMG``/``Jac``/``Lin`` for modality AB/EP/TS/JS (``MODALITY_FOLDERS``).

Log conventions (one CSV row per physics step, ``dt = 1/90 s``; columns found by header name):

- ``loc`` target index 0 close, 1 mid, 2 far, 3 high (constant within a trial); ``t`` s since grasp.
- Tracker ``UA`` upper arm, ``SH`` acromion, ``UB`` C7, ``E`` forearm (AB only): 9 channels each,
  ``aDot,bDot,gDot`` angular velocity in the tracker's own frame (rad/s); ``a,b,g`` unwrapped angles
  (rad) ``a = 270deg - eulerX``, ``b = 90deg - eulerY``, ``g = 180deg - eulerZ`` of Unity's Euler
  angles; ``x,y,z`` position (m) in the world frame: y up, the subject faces -x. The platform used
  ``q_s = gUA + pi/2`` (upper arm horizontal = 0) and ``aDotUA`` (about ``-d(gUA)/dt``) as shoulder input.
- ``qE, qDotE`` prosthetic elbow hinge (rad, rad/s), negative = flexion (``q_e = -qE``), rest about
  -90 deg; ``emgA, emgB`` sEMG 0..100 (EP only, A flexor, B extensor site).
- ``xHand..zHand`` hand position (m); ``aHand..gHand`` hand orientation in **degrees** (0..360):
  converted to radians in ``Trial.hand_orientation`` and back to degrees on writing.
- ``enable`` ``True``/``False``: interface enabled; it lags the interface's own state by one step.

Every malformed input raises ``LogFormatError`` naming the file (and the line/column).
:func:`find_trials` also lists, in ``TrialFiles.ignored``, every folder or file under ``Raw/`` it
does not read. A trial's arm (``Trial.side``) comes from its subject's ``userInfo.json``.
"""

from __future__ import annotations

import codecs
import csv
import functools
import io
import json
import os
import re
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError
from toolkit.io.atomic import write_atomic
from toolkit.protocol import MODALITIES, MODALITY_FOLDERS, SIDES, TARGETS, TRACKER_SUFFIX
from toolkit.recordings.trial import Tracker, Trial

PLATFORM_DT = 1.0 / 90.0
"""The platform's physics step, s: one log row each."""
DT_TOLERANCE = 4.0
"""A log's median time step must lie within this factor of ``PLATFORM_DT``."""

TRACKER_CHANNELS = ("aDot", "bDot", "gDot", "a", "b", "g", "x", "y", "z")
"""Per-tracker channels, in log order; the column name is channel + tracker suffix."""


def _tracker_columns(suffix: str) -> tuple[str, ...]:
    return tuple(channel + suffix for channel in TRACKER_CHANNELS)


HAND_COLUMNS = ("xHand", "yHand", "zHand", "aHand", "bHand", "gHand")
_UA, _E, _SH, _UB = (_tracker_columns(s) for s in ("UA", "E", "SH", "UB"))
_JOINT = ("loc", "t", *_UA, "qE", "qDotE", *_SH, *_UB, *HAND_COLUMNS, "enable")
COLUMNS: dict[str, tuple[str, ...]] = {
    "AB": ("loc", "t", *_UA, *_E, *_SH, *_UB, *HAND_COLUMNS),
    "EP": ("loc", "t", *_UA, "qE", "qDotE", "emgA", "emgB", *_SH, *_UB, *HAND_COLUMNS, "enable"),
    "TS": _JOINT,
    "JS": _JOINT,
}
"""Column order of each modality's log, as in the recorded files (S1 headers)."""

FOLDER_MODALITY = {folder: modality for modality, folder in MODALITY_FOLDERS.items()}
GROUP_FOLDERS = ("Data", "Jacobian")
"""Folder between ``Raw/<S>`` and ``<Folder>``: ``Data`` normally, ``Jacobian`` for S16."""
_TRACKERS_OF = {m: ("upper_arm", "acromion", "c7") for m in MODALITIES}
_TRACKERS_OF["AB"] = ("upper_arm", "forearm", "acromion", "c7")
_SESSION_RE = re.compile(r"session_(\d+)")
_ITERATION_RE = re.compile(r"i_(\d+)\.csv")
_BOOL = {"True": 1.0, "False": 0.0}
_SPACES = (b" ", b"\t", b"\v", b"\f")
BATCH_BYTES = 8 << 20
""":func:`read_trials` parses at most about this many bytes of logs in one pandas call (its
buffers take some three times as much)."""
_ITER_BATCH = 60  # logs per read_trials call of iter_trials: a pandas call costs about 13 M instructions, a log 5 M


@dataclass(frozen=True)
class TrialFile:
    """One trial log found on disk, identified from its path alone."""

    path: Path
    subject: str
    modality: str
    session: int
    iteration: int


def parse_trial_path(path: str | Path) -> TrialFile:
    """Identify a log from its path ``.../Raw/<S>/{Data|Jacobian}/<Folder>/Motion/session_k/i_n.csv``.

    ``subject`` is the folder above ``Data``/``Jacobian`` (``""`` if the path is shorter).
    """
    path = Path(path)
    parts = path.parts
    expected = "<Subject>/Data/<Able|EMG|Jac|Lin>/Motion/session_<k>/i_<n>.csv"
    iteration = _ITERATION_RE.fullmatch(path.name)
    session = _SESSION_RE.fullmatch(parts[-2]) if len(parts) >= 2 else None
    if iteration is None or session is None or len(parts) < 4 or parts[-3] != "Motion":
        raise LogFormatError(f"{path}: cannot identify the trial from its path; expected .../{expected}")
    folder = parts[-4]
    if folder not in FOLDER_MODALITY:
        raise LogFormatError(
            f"{path}: unknown modality folder {folder!r}; accepted: {', '.join(FOLDER_MODALITY)}"
        )
    subject = parts[-6] if len(parts) >= 6 and parts[-5] in GROUP_FOLDERS else ""
    return TrialFile(path, subject, FOLDER_MODALITY[folder], int(session.group(1)), int(iteration.group(1)))


@functools.lru_cache(maxsize=4096)  # the same i_<n>.csv names recur in every session folder
def _natural_key(text: str) -> tuple:
    return tuple(int(tok) if tok.isdigit() else tok for tok in re.split(r"(\d+)", text))


class TrialFiles(list):
    """The trial logs :func:`find_trials` found (a list of :class:`TrialFile`), and in ``ignored``
    every folder or file under ``Raw/`` that the scan did not read, as ``(path, reason)``."""

    def __init__(self, files=(), ignored=()) -> None:
        super().__init__(files)
        self.ignored: list[tuple[Path, str]] = list(ignored)


_SUBJECT_FILES = re.compile(r"userInfo\.json|avatarInfo(_[^/]+)?\.json")


def _entries(folder: Path) -> list[Path]:
    """The paths in ``folder``, in natural order of their names (:func:`_scandir`)."""
    return [folder / e.name for e in _scandir(folder)]


def _scandir(folder: Path) -> list[os.DirEntry]:
    """The entries of ``folder`` in natural order of their names, as ``os.DirEntry`` objects, whose
    ``is_dir()`` needs no ``stat`` call."""
    try:
        with os.scandir(folder) as it:
            entries = list(it)
    except OSError as exc:
        raise LogFormatError(f"{folder}: cannot list the folder ({exc.strerror})") from None
    return sorted(entries, key=lambda e: _natural_key(e.name))


def find_trials(dataset_root: str | Path) -> TrialFiles:
    """Every trial log under ``dataset_root/Raw`` (both layouts), sorted by subject (natural order:
    S2 before S10), modality (AB, EP, TS, JS), session and iteration (numerically).

    Nothing is passed over silently: every folder or file the scan does not read (a
    ``session_2_backup`` folder, a stray file, a subject folder's extra files) is listed in the
    result's ``ignored``; the subject files ``userInfo.json`` and ``avatarInfo[_<Type>].json`` are
    not listed. A log is any ``i_<n>.csv`` entry of a ``session_<k>`` folder, a broken symbolic
    link included (reading it fails with a clear error). ``LogFormatError`` for an unknown
    modality folder and for two logs of one subject, modality, session and iteration
    (``i_01.csv`` beside ``i_1.csv``), naming both files.
    """
    root = Path(dataset_root)
    if not root.is_dir():
        what = "not a folder" if root.exists() else "data set folder not found"
        raise LogFormatError(f"{root}: {what}")
    raw = root / "Raw"
    if not raw.is_dir():
        raise LogFormatError(f"{root}: no Raw/ folder; expected {root}/Raw/<Subject>/Data/...")
    found: list[TrialFile] = []
    ignored: list[tuple[Path, str]] = []
    for subject in _entries(raw):
        if not subject.is_dir():
            ignored.append((subject, "file in Raw/, where only subject folders are read"))
            continue
        for entry in _entries(subject):
            if entry.name in GROUP_FOLDERS and entry.is_dir():
                found += _scan_group(entry, ignored)
            elif not (entry.is_file() and _SUBJECT_FILES.fullmatch(entry.name)):
                kind = "folder" if entry.is_dir() else "file"
                ignored.append((entry, f"{kind} not read (a subject folder holds userInfo.json, avatarInfo*.json "
                                       f"and {'/'.join(GROUP_FOLDERS)}/)"))
    if not found:
        raise LogFormatError(
            f"{raw}: no trial logs found (expected <Subject>/Data/<Folder>/Motion/session_k/i_n.csv)"
        )
    seen: dict[tuple, Path] = {}
    for f in found:
        key = (f.subject, f.modality, f.session, f.iteration)
        if key in seen:
            raise LogFormatError(
                f"{seen[key]} and {f.path}: two logs of subject {f.subject}, modality {f.modality}, session "
                f"{f.session}, iteration {f.iteration}; keep one"
            )
        seen[key] = f.path
    order = {m: k for k, m in enumerate(MODALITIES)}
    found.sort(key=lambda f: (_natural_key(f.subject), order[f.modality], f.session, f.iteration))
    return TrialFiles(found, ignored)


def _scan_group(group: Path, ignored: list[tuple[Path, str]]) -> list[TrialFile]:
    """The logs under ``Raw/<S>/{Data|Jacobian}``; what is not read goes to ``ignored``."""
    found = []
    for folder in _entries(group):
        if not folder.is_dir():
            ignored.append((folder, f"file in {group.name}/, where only modality folders are read"))
            continue
        if folder.name not in FOLDER_MODALITY:
            accepted = ", ".join(FOLDER_MODALITY)
            raise LogFormatError(f"{folder}: unknown modality folder {folder.name!r}; accepted: {accepted}")
        for motion in _entries(folder):
            if motion.name != "Motion" or not motion.is_dir():
                ignored.append((motion, f"not read (only {folder.name}/Motion/ holds trial logs)"))
                continue
            for session in _entries(motion):
                number = _SESSION_RE.fullmatch(session.name)
                if not (session.is_dir() and number):
                    kind = "folder" if session.is_dir() else "file"
                    ignored.append((session, f"{kind} not named session_<k>"))
                    continue
                # What parse_trial_path would say of each log, from the folders (the subject is
                # the folder above ``group``); os.scandir: no stat per log.
                subject, modality, k = group.parent.name, FOLDER_MODALITY[folder.name], int(number.group(1))
                for log in _scandir(session):
                    iteration = _ITERATION_RE.fullmatch(log.name)
                    # is_dir() is False for a broken link: it is a log, and reading it says so.
                    if iteration and not log.is_dir():
                        found.append(TrialFile(session / log.name, subject, modality, k, int(iteration.group(1))))
                    else:
                        kind = "folder" if log.is_dir() else "file"
                        ignored.append((session / log.name, f"{kind} not named i_<n>.csv"))
    return found


def find_user_info(subject_dir: str | Path) -> Path:
    """``subject_dir/userInfo.json``; ``LogFormatError`` if absent."""
    path = Path(subject_dir) / "userInfo.json"
    if not path.is_file():
        raise LogFormatError(f"{path}: userInfo file not found")
    return path


def find_avatar_info(subject_dir: str | Path) -> list[Path]:
    """The avatar file(s) of a subject: ``avatarInfo.json`` or ``avatarInfo_<Type>.json`` (sorted)."""
    subject_dir = Path(subject_dir)
    paths = sorted(subject_dir.glob("avatarInfo*.json"))
    paths = [p for p in paths if p.name == "avatarInfo.json" or p.name.startswith("avatarInfo_")]
    if not paths:
        raise LogFormatError(f"{subject_dir}: no avatarInfo.json or avatarInfo_<Type>.json")
    return paths


def read_subject(userinfo_path: str | Path) -> Subject:
    """A subject from ``userInfo.json``: exactly ``Subject.from_vrproep``."""
    return Subject.from_vrproep(userinfo_path)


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


def _subject_side(subject_dir: Path, modality: str) -> str | None:
    """The arm of a ``modality`` trial of the subject in ``subject_dir`` (its ``userInfo.json``,
    ``Subject.trial_side``), ``None`` when the folder has no ``userInfo.json``."""
    info = subject_dir / "userInfo.json"
    try:
        st = info.stat()
    except OSError:
        return None
    return _read_subject_cached(str(info), st.st_size, st.st_mtime_ns).trial_side(modality)


@functools.lru_cache(maxsize=64)
def _read_subject_cached(path: str, size: int, mtime_ns: int) -> Subject:
    return Subject.from_vrproep(path)


def _modality_of_columns(col: dict[str, int], modality: str) -> str | None:
    """Another modality whose own columns the header has, else ``None``: ``emgA``/``emgB`` are
    EP's, the forearm tracker (``*E``) AB's, ``qE`` a prosthetic modality's (Jac and Lin logs
    have the same columns)."""
    if modality != "EP" and ("emgA" in col or "emgB" in col):
        return "EP (EMG folder)"
    if modality != "AB" and any(c in col for c in _E):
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
        converters = {enable_col: _enable_value} if enable_col is not None else None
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
        logs = groups.setdefault(key, [])
        logs.append((k, path, info, side, body))
        if sum(len(log[-1]) for log in logs) >= BATCH_BYTES:  # long recordings: bounded memory
            _read_group(*key, groups.pop(key), out)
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
    start = 0
    for (k, path, info, side, _), n in zip(logs, rows, strict=True):
        block, start = data[start:start + n], start + n
        if np.isfinite(block).all():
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
        side = (_subject_side(path.parents[4], modality) if info.subject else None) or "right"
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
    dt = np.diff(t)
    if dt.size and not (dt > 0).all():
        k = int(np.argmax(dt <= 0)) + 1
        raise LogFormatError(
            f"{path}: column t must increase; line {k + 2} has t={t[k]:g} after t={t[k - 1]:g}"
        )
    if dt.size:
        spacing = float(np.median(dt))
        if not PLATFORM_DT / DT_TOLERANCE <= spacing <= PLATFORM_DT * DT_TOLERANCE:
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

    def cols(names_: tuple[str, ...]) -> np.ndarray:
        return data[:, [col[n] for n in names_]]

    trackers = {}
    for name in _TRACKERS_OF[modality]:
        block = cols(_tracker_columns(TRACKER_SUFFIX[name]))
        trackers[name] = Tracker(position=block[:, 6:9], angles=block[:, 3:6], angular_velocity=block[:, 0:3])
    hand = cols(HAND_COLUMNS)
    layout = set(COLUMNS[modality])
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
        emg=cols(("emgA", "emgB")) if modality == "EP" else None,
        enable=data[:, enable_col] != 0 if prosthetic else None,
        subject=info.subject,
        session=info.session,
        iteration=info.iteration,
        source=path,
        extra={name: data[:, k].copy() for name, k in col.items() if name not in layout},
        side=side,
    )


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

    for name in _TRACKERS_OF[modality]:
        tracker = trial.trackers.get(name)
        if tracker is None:
            raise LogFormatError(f"{path}: trial has no {name} tracker, required for modality {modality}")
        cols = _tracker_columns(TRACKER_SUFFIX[name])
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


def write_subject(subject: Subject, path: str | Path, force: bool = False) -> Path:
    """Write ``subject`` as a VRProEP ``userInfo.json`` (``Subject.to_vrproep``), atomically."""
    if not isinstance(subject, Subject):
        raise LogFormatError(f"{path}: subject must be a toolkit Subject, got {type(subject).__name__}")
    return write_atomic(path, json.dumps(subject.to_vrproep(), separators=(",", ":")), force=force)


def trial_path(root: str | Path, subject: str | Subject, modality: str, session: int, iteration: int) -> Path:
    """``root/Raw/<subject>/Data/<Folder>/Motion/session_<session>/i_<iteration>.csv``."""
    name = subject.name if isinstance(subject, Subject) else subject
    if not isinstance(name, str) or not name.strip() or "/" in name or "\\" in name:
        raise LogFormatError(f"subject: expected a folder name without '/', got {name!r}")
    if modality not in MODALITY_FOLDERS:
        raise LogFormatError(f"modality: {modality!r} is not one of {', '.join(MODALITIES)}")
    for field, value in (("session", session), ("iteration", iteration)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise LogFormatError(f"{field}: expected an integer >= 1, got {value!r}")
    return (Path(root) / "Raw" / name / "Data" / MODALITY_FOLDERS[modality] / "Motion"
            / f"session_{int(session)}" / f"i_{int(iteration)}.csv")

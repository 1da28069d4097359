"""Trial log files in the published VRProEP layout: find them, identify them from their paths, name them.

Layout on disk (as published in ``Rigaro/TaskSpaceSynergyData2019``)::

    Raw/<S>/userInfo.json, Raw/<S>/avatarInfo.json
    Raw/<S>/Data/<Folder>/Motion/session_<k>/i_<n>.csv
    Raw/S16/Jacobian/<Folder>/Motion/session_<k>/i_<n>.csv     (one case study; avatarInfo_<Type>.json)

``<Folder>`` is ``Able``/``EMG``/``Jac``/``Lin`` for modality AB/EP/TS/JS (``MODALITY_FOLDERS``).

:func:`find_trials` lists, in ``TrialFiles.ignored``, every folder or file under ``Raw/`` it does
not read. A path or folder outside the layout raises ``LogFormatError`` naming it.
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError
from toolkit.protocol import MODALITIES, MODALITY_FOLDERS

FOLDER_MODALITY = {folder: modality for modality, folder in MODALITY_FOLDERS.items()}
GROUP_FOLDERS = ("Data", "Jacobian")
"""Folder between ``Raw/<S>`` and ``<Folder>``: ``Data`` normally, ``Jacobian`` for S16."""
_SESSION_RE = re.compile(r"session_(\d+)")
_ITERATION_RE = re.compile(r"i_(\d+)\.csv")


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
def natural_key(text: str) -> tuple:
    """Sort key of a name in natural order: S2 before S10, i_9 before i_10."""
    return tuple(int(tok) if tok.isdigit() else tok for tok in re.split(r"(\d+)", str(text)))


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
    return sorted(entries, key=lambda e: natural_key(e.name))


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
    found.sort(key=lambda f: (natural_key(f.subject), order[f.modality], f.session, f.iteration))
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

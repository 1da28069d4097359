"""A subject's files in the VRProEP layout: ``Raw/<S>/userInfo.json`` (read into and written from
a ``Subject``) and ``avatarInfo[_<Type>].json``."""

from __future__ import annotations

import functools
import json
from pathlib import Path

from toolkit.arm.subject import Subject
from toolkit.errors import LogFormatError
from toolkit.io.atomic import write_atomic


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


def write_subject(subject: Subject, path: str | Path, force: bool = False) -> Path:
    """Write ``subject`` as a VRProEP ``userInfo.json`` (``Subject.to_vrproep``), atomically."""
    if not isinstance(subject, Subject):
        raise LogFormatError(f"{path}: subject must be a toolkit Subject, got {type(subject).__name__}")
    return write_atomic(path, json.dumps(subject.to_vrproep(), separators=(",", ":")), force=force)


def subject_side(subject_dir: Path, modality: str) -> str | None:
    """The arm of a ``modality`` trial of the subject in ``subject_dir`` (its ``userInfo.json``,
    ``Subject.trial_side``), ``None`` when the folder has no ``userInfo.json``."""
    subject = subject_in(subject_dir)
    return None if subject is None else subject.trial_side(modality)


def subject_in(subject_dir: Path) -> Subject | None:
    """The subject of ``subject_dir/userInfo.json`` (read once while the file is unchanged), ``None``
    when the folder has no ``userInfo.json``."""
    info = Path(subject_dir) / "userInfo.json"
    try:
        st = info.stat()
    except OSError:
        return None
    return _read_subject_cached(str(info), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _read_subject_cached(path: str, size: int, mtime_ns: int) -> Subject:
    return Subject.from_vrproep(path)

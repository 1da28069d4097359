"""The cache key of a recorded log, shared by the analysis' and the counterfactual's caches."""

from __future__ import annotations

import os
from pathlib import Path


def log_key(path: Path, infos: dict[str, int] | None = None) -> str:
    """Cache key of a log: its path as found, size and mtime, and its subject's ``userInfo.json``
    mtime. ``infos``: userInfo.json mtimes by subject folder, filled as met (one ``stat`` per
    subject rather than per log)."""
    # Absolute path as found (not symlink-resolved: two links are two trials), size, mtime.
    name = os.path.abspath(path)
    try:
        st = os.stat(name)
    except OSError:  # a broken link: never cached, reading it reports the file
        return f"{name}|unreadable"
    # The arm of a trial comes from its subject's userInfo.json: a changed file is a new trial.
    subject_dir = name
    for _ in range(5):  # Raw/<S>/{Data|Jacobian}/<Folder>/Motion/session_<k>/i_<n>.csv -> Raw/<S>
        subject_dir = os.path.dirname(subject_dir)
    infos = {} if infos is None else infos
    if subject_dir not in infos:
        try:
            infos[subject_dir] = os.stat(os.path.join(subject_dir, "userInfo.json")).st_mtime_ns
        except OSError:
            infos[subject_dir] = 0
    return f"{name}|{st.st_size}|{st.st_mtime_ns}|{infos[subject_dir]}"

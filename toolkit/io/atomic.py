"""Atomic, no-clobber file output: every file the toolkit writes goes through here.

One file: :func:`write_atomic`. A set of files (a command's outputs) appears together or not at
all: write it into :func:`staged_output`, then :func:`publish_files` (into a folder) or
:func:`publish_tree` (a whole folder the command owns)."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path

from toolkit.errors import OutputExistsError
from toolkit.runtime.executor import sigint_held
from toolkit.runtime.stop_signals import register_staging, staging_prefix, stale_stagings, unregister_staging

STAGING = ".synergy-staging-"
"""The start of :func:`staged_output`'s folder names (then the pid of the run)."""


def write_atomic(path: str | Path, data: str | bytes, force: bool = False) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename,
    so a reader never sees a half-written file. Refuses an existing file unless ``force``."""
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite")
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        # mkstemp creates 0600 files; give the result the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        # Also reached by a stop signal just after the rename, when tmp is already path: the
        # signal, not a FileNotFoundError, must go on.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


@contextlib.contextmanager
def staged_output(out_dir: str | Path):
    """A temporary folder inside ``out_dir`` to write a set of outputs into; removed with
    whatever it still holds when the block ends (normally, by an error, by Ctrl-C or SIGTERM, or by
    a second signal: :func:`toolkit.runtime.stop_signals.stop_now`). Move its content into place
    with :func:`publish_files` or :func:`publish_tree` inside the block. Its name,
    ``.synergy-staging-<pid>-...``, lets a later run find it if this process was killed
    (:func:`remove_stale`)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "a file is in the way where a folder is needed", str(out_dir))
    out_dir.mkdir(parents=True, exist_ok=True)
    with sigint_held():  # registered as soon as it exists
        stage = Path(tempfile.mkdtemp(prefix=staging_prefix(STAGING), dir=out_dir))
        register_staging(stage)
    try:
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        unregister_staging(stage)


def remove_stale(folder: str | Path, prefix: str = STAGING) -> list[tuple[Path, int]]:
    """Remove the staging folders ``prefix<pid>-*`` in ``folder`` (:func:`staged_output`'s by
    default) whose process has ended, and return them with that pid; a concurrent run's (its
    process alive) are left alone."""
    stale = stale_stagings(Path(folder), prefix)
    for path, _ in stale:
        shutil.rmtree(path, ignore_errors=True)
    return [(path, pid) for path, pid in stale if not path.exists()]


def publish_files(stage: str | Path, out_dir: str | Path, force: bool = False) -> list[Path]:
    """Move every file of ``stage`` (flat) into ``out_dir`` under the same names, together:
    existing files are refused (``OutputExistsError``, nothing moved) unless ``force``; the
    renames run with Ctrl-C held back. Returns the published paths, sorted."""
    stage, out_dir = Path(stage), Path(out_dir)
    names = sorted(p.name for p in stage.iterdir())
    if not force:
        for name in names:
            if (out_dir / name).exists():
                raise OutputExistsError(f"{out_dir / name}: exists; pass --force to overwrite")
    with sigint_held():
        for name in names:
            os.replace(stage / name, out_dir / name)
    return [out_dir / name for name in names]


def publish_tree(staged: str | Path, dest: str | Path, force: bool = False) -> Path:
    """Put the folder ``staged`` in place of the folder ``dest`` as a whole: with ``force`` an
    existing ``dest`` is replaced, so files of an earlier run that this one did not write are
    gone; without it an existing ``dest`` is refused (``OutputExistsError``). Two renames with
    Ctrl-C held back; ``staged`` and ``dest`` must be on one file system."""
    staged, dest = Path(staged), Path(dest)
    if dest.exists() and not dest.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "a file is in the way where a folder is needed", str(dest))
    if dest.exists() and not force:
        raise OutputExistsError(f"{dest}: exists; pass --force to replace it")
    dest.parent.mkdir(parents=True, exist_ok=True)
    old = None
    with sigint_held():
        if dest.exists():
            # The replaced tree waits in a staging folder of this run: removed below, by the stop
            # handler if a second signal ends the run at once, or by a later run's remove_stale
            # in that folder if this one is killed.
            old = Path(tempfile.mkdtemp(prefix=staging_prefix(STAGING), dir=dest.parent))
            register_staging(old)
            os.replace(dest, old / dest.name)
        os.replace(staged, dest)
    if old is not None:
        with sigint_held():  # a Ctrl-C waits for the removal; a second one ends the run at once
            shutil.rmtree(old, ignore_errors=True)
            unregister_staging(old)
    return dest

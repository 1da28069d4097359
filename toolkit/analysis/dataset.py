"""The paper's analysis of a recorded VRProEP data set: :func:`analyze` reads every trial log
under it, computes each trial's numbers and paths (:mod:`toolkit.analysis.trial_metrics`) on a
pool of worker processes or any ``concurrent.futures.Executor``, keeps them in a per-trial cache,
and builds the trial and summary tables (:mod:`toolkit.analysis.tables`) of the chosen subjects,
each in its group (:mod:`toolkit.analysis.subjects`). ``AnalysisResult.subjects`` says, per
subject, the type read and where it came from.
"""

from __future__ import annotations

import ctypes
import functools
import io
import os
import platform
import sys
import warnings
import zipfile
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from hashlib import sha1
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from toolkit.analysis import metrics
from toolkit.analysis.subjects import (
    CASE_STUDY,
    POPULATION,
    SUBJECT_COLUMNS,
    select_subjects,
    subject_rows,
)
from toolkit.analysis.tables import summary_table, trial_table
from toolkit.analysis.trial_metrics import ANALYSIS_VERSION, TRIAL_SCALARS, TrialPaths, trial_metrics
from toolkit.errors import CacheWarning, DataQualityWarning, LogFormatError, SynergyError
from toolkit.io.atomic import write_atomic
from toolkit.protocol import TARGETS
from toolkit.recordings.log_key import log_key
from toolkit.recordings.trial_files import find_trials, natural_key
from toolkit.recordings.vrproep import read_trials
from toolkit.runtime.executor import (
    check_executor,
    check_workers,
    default_workers,
    in_local_pool,
    map_tasks,
    sigint_held,
)

if TYPE_CHECKING:
    import pandas as pd
# pandas (a third of a second to import) is imported where the tables are built, after the
# trials are computed: the worker processes, forked first, never need it, and the command line
# imports it while they work (toolkit.cli.analyze).


@dataclass
class AnalysisResult:
    """Output of ``analyze``: tables, the paths behind the path metrics, and what was skipped.

    ``mean_paths[(subject, modality, target)]`` = (mean normalised hand path (n, 3), mean joint
    path (n, 2)) over the last 10 trials. ``skipped`` lists (file, message) of bad files left out
    with ``skip_bad``; ``ignored`` (path, reason) every folder or file under ``Raw/`` the scan did
    not read (``find_trials``). ``cache_hits`` counts trials taken from the cache. ``subjects``: one
    row per analysed subject (``SUBJECT_COLUMNS``). ``paths[i]`` are the paths of ``trials.iloc[i]``."""

    trials: pd.DataFrame
    summary: pd.DataFrame
    mean_paths: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    skipped: list[tuple[Path, str]] = field(default_factory=list)
    cache_hits: int = 0
    subjects: pd.DataFrame | None = None
    paths: list[TrialPaths] = field(default_factory=list)
    ignored: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def population(self) -> list[str]:
        """Subjects whose trials the population statistics use."""
        return sorted(set(self.trials.loc[self.trials["group"] == POPULATION, "subject"]), key=natural_key)

    @property
    def case_studies(self) -> list[str]:
        return sorted(set(self.trials.loc[self.trials["group"] == CASE_STUDY, "subject"]), key=natural_key)


def _pack(values: dict[str, float], paths: TrialPaths) -> np.ndarray:
    """One trial's result as one float64 row (``TRIAL_SCALARS``, hand, joint, end, release, then the
    raw-length paths to the end of the row): a worker sends it back at a fifth of the pickling cost
    of the dict and the dataclass of arrays."""
    return np.concatenate([[values[c] for c in TRIAL_SCALARS], paths.hand.ravel(), paths.joint.ravel(), paths.end,
                           paths.release, paths.raw.ravel()])


def _unpack(row: np.ndarray) -> tuple[dict[str, float], TrialPaths]:
    """The inverse of ``_pack`` (the paths are views of ``row``); the same Python floats."""
    k, n = len(TRIAL_SCALARS), metrics.N_SAMPLES
    return (dict(zip(TRIAL_SCALARS, row[:k].tolist(), strict=True)),
            TrialPaths(row[k:k + 3 * n].reshape(n, 3), row[k + 3 * n:k + 5 * n].reshape(n, 2),
                       row[k + 5 * n:k + 5 * n + 3], row[k + 5 * n + 3:k + 5 * n + 6],
                       row[k + 5 * n + 6:].reshape(-1, RAW_COLUMNS)))


RAW_COLUMNS = 4
"""Columns of ``TrialPaths.raw``."""


@functools.cache
def _keep_freed_memory() -> None:
    """glibc hands freed blocks of 128 KB and more back to the kernel, and pandas' reader allocates
    and frees some 12 MB a batch: each batch would fault those pages in anew (about 60 page faults
    a log; a cold analysis of 7,680 logs spent 2.1-2.2 s in the kernel instead of 1.0-1.1 s).
    Kept in the heap instead, they are reused; a worker's heap then stays at its peak, tens of
    MB. Only in a worker of the local pool (not in a caller's own session or a Dask worker, which
    would keep the setting) and where the C library is glibc."""
    if not in_local_pool() or platform.libc_ver()[0] != "glibc":
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:  # pragma: no cover
        return
    libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD: keep up to 1 GB of free heap
    libc.mallopt(-3, 1 << 26)  # M_MMAP_THRESHOLD: blocks up to 64 MB come from the heap


def _measure(paths: list[str]) -> list[tuple[str, object]]:
    """Worker: for each file, ("ok", ``_pack``-ed row) or ("bad", message). The files are read
    together (``read_trials``), at about half the cost of reading them one by one."""
    _keep_freed_memory()
    out: list[tuple[str, object]] = []
    for trial in read_trials(paths):
        if isinstance(trial, LogFormatError):
            out.append(("bad", str(trial)))
            continue
        try:
            out.append(("ok", _pack(*trial_metrics(trial))))
        except SynergyError as exc:
            out.append(("bad", str(exc)))
    return out


# --- cache -------------------------------------------------------------------------------

def _cache_file(cache_dir: Path) -> Path:
    tag = sha1(f"{ANALYSIS_VERSION}|{metrics.N_SAMPLES}|{'|'.join(TRIAL_SCALARS)}".encode()).hexdigest()[:10]
    return Path(cache_dir) / f"trial-metrics-{tag}.npz"


def _load_cache(cache_dir: Path | None) -> dict[str, tuple[dict[str, float], TrialPaths]]:
    if cache_dir is None:
        return {}
    path = _cache_file(cache_dir)
    if not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as z:
            key_array = z["keys"]
            keys = key_array.tolist() if key_array.ndim == 1 else []
            scalars, hand, joint, end, release = z["scalars"], z["hand"], z["joint"], z["end"], z["release"]
            raw, raw_len = z["raw"], z["raw_len"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return {}  # unreadable cache: recompute everything, it is rewritten afterwards
    k, n = len(keys), metrics.N_SAMPLES
    want = {"scalars": (k, len(TRIAL_SCALARS)), "hand": (k, n, 3), "joint": (k, n, 2), "end": (k, 3),
            "release": (k, 3), "raw_len": (k,)}
    got = {"scalars": scalars.shape, "hand": hand.shape, "joint": joint.shape, "end": end.shape,
           "release": release.shape, "raw_len": raw_len.shape}
    wrong = [f"{name} {got[name]} (expected {shape})" for name, shape in want.items() if got[name] != shape]
    if key_array.ndim != 1:
        wrong.insert(0, f"keys {key_array.shape} (expected one dimension)")
    if not wrong and (raw_len.dtype.kind not in "iu" or raw.ndim != 2 or int(raw_len.sum()) != len(raw)):
        wrong.append(f"raw {raw.shape} (expected the {int(raw_len.sum())} rows raw_len counts)")
    if wrong or _not_numbers(scalars, hand, joint, end, release, raw):
        warnings.warn(f"{path}: not a cache of this analysis ({', '.join(wrong) or 'arrays not of floats'}); "
                      "ignored, the trials are recomputed", CacheWarning, stacklevel=3)
        return {}
    starts = np.concatenate([[0], np.cumsum(raw_len)])
    return {key: (dict(zip(TRIAL_SCALARS, map(float, scalars[i]), strict=True)),
                  TrialPaths(hand[i], joint[i], end[i], release[i], raw[starts[i]:starts[i + 1]]))
            for i, key in enumerate(keys)}


def _not_numbers(*arrays: np.ndarray) -> bool:
    """Whether any of ``arrays`` is not of real numbers (a cache file written by something else)."""
    return any(a.dtype.kind not in "fiu" for a in arrays)


def _save_cache(cache_dir: Path, entries: dict[str, tuple[dict[str, float], TrialPaths]]) -> None:
    keys = list(entries)
    buf = io.BytesIO()
    np.savez(
        buf,
        keys=np.array(keys, dtype=str),
        scalars=np.array([[entries[k][0][c] for c in TRIAL_SCALARS] for k in keys]).reshape(len(keys), -1),
        hand=np.array([entries[k][1].hand for k in keys]).reshape(len(keys), metrics.N_SAMPLES, 3),
        joint=np.array([entries[k][1].joint for k in keys]).reshape(len(keys), metrics.N_SAMPLES, 2),
        end=np.array([entries[k][1].end for k in keys]).reshape(len(keys), 3),
        release=np.array([entries[k][1].release for k in keys]).reshape(len(keys), 3),
        raw=np.concatenate([entries[k][1].raw for k in keys]).reshape(-1, RAW_COLUMNS)
        if keys else np.empty((0, RAW_COLUMNS)),
        raw_len=np.array([len(entries[k][1].raw) for k in keys], dtype=np.int64),
    )
    write_atomic(_cache_file(cache_dir), buf.getvalue(), force=True)


# --- analysis ----------------------------------------------------------------------------

def _compute(paths: list[str], progress: Callable[[int, int], None] | None, done: int, total: int,
             workers: int, executor: Executor | None,
             on_result: Callable[[int, tuple[str, object]], None]) -> None:
    """``_measure`` of every path, on ``executor`` (default: a local pool of ``workers``
    processes from 64 files on); ``on_result(i, result)`` as each arrives."""
    n_done = 0

    def arrived(i: int, res: tuple[str, object]) -> None:
        nonlocal n_done
        n_done += 1
        on_result(i, res)
        if progress is not None:
            progress(done + n_done, total)

    with sigint_held():  # a Ctrl-C inside an extension's initialisation would be an ImportError
        import pandas  # noqa: F401  read_trials parses with it: imported here once, before the pool forks

    # Batches of files, each read in one go; small enough that the last ones leave little idle time.
    size = max(20, len(paths) // (workers * 64))  # a pandas call costs about 13 M instructions
    batches = [paths[i:i + size] for i in range(0, len(paths), size)]

    def batch_arrived(b: int, results: object) -> None:
        # map_tasks' on_result takes any result: these are _measure's lists, one per batch
        for k, res in enumerate(cast("list[tuple[str, object]]", results)):
            arrived(b * size + k, res)

    map_tasks(_measure, batches, executor=executor, workers=workers if len(paths) >= 64 else 1, chunksize=1,
              on_result=batch_arrived, keep=False)


def analyze(dataset_root: str | Path, skip_bad: bool = False, cache_dir: str | Path | None = None,
            progress: Callable[[int, int], None] | None = None, workers: int | None = None,
            executor: Executor | None = None, *, subjects: list[str] | None = None,
            exclude: list[str] | None = None, pool_case_studies: bool = False) -> AnalysisResult:
    """Analyse every trial log under ``dataset_root`` (``Raw/<S>/{Data|Jacobian}/<Folder>/Motion/
    session_<k>/i_<n>.csv``).

    A bad file raises ``LogFormatError`` naming it, unless ``skip_bad``: then it is left out and
    listed in ``AnalysisResult.skipped`` (if every file is bad, ``LogFormatError`` naming the first
    and why). ``cache_dir``: per-trial results are kept there in one
    ``.npz``, keyed by the file's absolute path, size and modification time (and the analysis
    version), and reused on the next run. ``progress(done, total)`` is called as trials finish.
    ``workers``: processes of the default local pool (default: 2, or 1 below 64 trials to
    compute). ``executor``: any ``concurrent.futures.Executor`` to compute the trials on instead
    (a Dask client's ``get_executor()``...); the result does not depend on it. On an interrupt
    (``KeyboardInterrupt``) the trials finished so far are saved to the cache before it
    propagates, so the rerun only computes the rest.

    ``subjects``: analyse only these subjects (folder names; default all); ``exclude``: leave these
    out. An unknown name is an error listing the subjects found. Subjects of ``type`` 0
    (``SUBJECT_TYPES``) are case studies: ``group`` = ``case study`` in every table, left out of the
    population statistics, unless ``pool_case_studies``.
    """
    if not isinstance(dataset_root, (str, os.PathLike)):
        raise LogFormatError(f"dataset_root: expected a folder path, got {type(dataset_root).__name__}")
    workers = check_workers(workers if workers is not None else default_workers())
    check_executor(executor)
    scan = find_trials(dataset_root)
    files = select_subjects(scan, subjects, exclude)
    group_rows = subject_rows(dataset_root, sorted({f.subject for f in files}, key=natural_key), pool_case_studies)
    cache_dir = Path(cache_dir) if cache_dir is not None else None
    cached = _load_cache(cache_dir)
    infos: dict[str, int] = {}
    # Without a cache a trial needs no key beyond its path (no stat of every log).
    keys = [log_key(f.path, infos) for f in files] if cache_dir is not None else [str(f.path) for f in files]
    results: dict[str, tuple[dict[str, float], TrialPaths]] = {}
    todo = []
    for f, key in zip(files, keys, strict=True):
        if key in cached:
            results[key] = cached[key]
        else:
            todo.append((f, key))
    hits = len(results)
    if progress is not None and hits:
        progress(hits, len(files))
    skipped: list[tuple[Path, str]] = []

    def keep(i: int, res: tuple[str, object]) -> None:
        status, value = res
        if status == "ok":
            results[todo[i][1]] = _unpack(value)  # type: ignore[arg-type]  # "ok": a _pack-ed row
        else:
            skipped.append((todo[i][0].path, str(value)))

    try:
        _compute([str(f.path) for f, _ in todo], progress, hits, len(files), workers, executor, keep)
    except KeyboardInterrupt:
        if cache_dir is not None and len(results) > hits:
            _save_cache(cache_dir, results)  # the finished trials: the rerun starts from them
        raise
    order = {f.path: k for k, (f, _) in enumerate(todo)}
    skipped.sort(key=lambda s: order[s[0]])
    if cache_dir is not None and todo and results:
        # This data set's good trials only (stale entries drop out), saved even when a bad file
        # stops the run, so the re-run after fixing it is fast.
        _save_cache(cache_dir, results)
    if skipped and not skip_bad:
        more = f" (and {len(skipped) - 1} more bad file(s))" if len(skipped) > 1 else ""
        raise LogFormatError(skipped[0][1] + more)

    rows, trial_paths = [], []
    for f, key in zip(files, keys, strict=True):
        if key not in results:
            continue
        values, tp = results[key]
        rows.append({"subject": f.subject, "modality": f.modality,
                     "target": TARGETS[int(values["target_index"])], "session": f.session,
                     "iteration": f.iteration, **values, "file": str(f.path)})
        trial_paths.append(tp)
    if not rows:  # skip_bad, and every log was skipped: say why, as the CLI prints no list then
        path, reason = skipped[0]
        first = reason if reason.startswith(f"{path}:") else f"{path}: {reason}"
        raise LogFormatError(f"{dataset_root}: every trial log was bad ({len(skipped)} skipped); nothing to "
                             f"analyse; the first skipped: {first}")
    import pandas as pd

    groups = pd.DataFrame(group_rows, columns=list(SUBJECT_COLUMNS))
    trials = trial_table(rows, trial_paths, groups)
    for file, flag in zip(trials["file"].tolist(), trials["quality_flag"].tolist(), strict=True):
        if flag:  # here, not in the worker: a cached trial warns as well
            warnings.warn(f"{file}: tracker samples excluded from the metrics and bridged: {flag}",
                          DataQualityWarning, stacklevel=2)
    summary, mean_paths = summary_table(trials, trial_paths)
    groups["n_trials"] = groups["subject"].map(trials["subject"].value_counts()).fillna(0).astype(int)
    return AnalysisResult(trials, summary, mean_paths, skipped, hits, groups[list(SUBJECT_COLUMNS)],
                          trial_paths, ignored=list(scan.ignored))


def print_progress(done: int, total: int, stream=None) -> None:
    """A one-line text progress bar (``\\r``-updated) on ``stream`` (default stderr); redrawn only
    when the bar changes."""
    stream = stream if stream is not None else sys.stderr
    width = 30
    filled = width * done // total if total else width
    if done != total and filled == width * (done - 1) // max(total, 1):
        return
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} trials")
    if done == total:
        stream.write("\n")
    stream.flush()

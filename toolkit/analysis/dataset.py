"""The paper's analysis of recorded VRProEP experiments: one row per trial, then per subject x
modality x target aggregates over the last 10 trials of each target.

Definitions (method.md section 6), as applied to logs in which targets are not recorded:

- ``completion_time_s``: last log time minus the first (the log starts at grasp), what the
  original analysis used. It includes the ~0.3 s the platform logged after the release.
- ``release_time_s``: time of the release detected from the hand stopping near its final
  position (``metrics.release_index``); empty when no stop is found (``release_detected``).
  On S1 a release is found in 150 of 160 logs; the log then runs on for a median 0.32 s
  (quartiles 0.30-0.36 s, matching the platform's ~0.3 s), but 10 % are found > 0.65 s early,
  where the hand paused near the end before a final correction.
- ``terminal_error_m``: distance from the final logged hand position to the target estimate
  ``p_d`` = per-axis median of the final hand positions of the same subject's last 10 AB trials
  at that target (the AB hand is the tracked real hand, placed in the target: on S1 these end
  points scatter by 2-8 mm per axis). For AB trials this is therefore the end-point scatter about
  their own median, a lower bound of the true error. Empty when the subject has no AB trial for
  the target (``terminal_error_reference`` says which). ``terminal_error_release_m``: the same at
  the detected release sample.
- ``hand_sparc``: SPARC of the hand speed over the whole log (fs from the log's time step).
- ``c7_displacement_m``, ``acromion_displacement_m``: distance between the first and last logged
  positions of the C7 and acromion trackers.
- Joint path: ``q_s = gUA + pi/2`` (upper arm horizontal = 0, the platform's own input) and the
  elbow flexion ``q_e`` (0 straight, + flexion): ``-qE`` for prosthetic trials; for AB trials
  ``q_e = gE - gUA - pi``, the sagittal angle of the forearm tracker relative to the upper-arm
  tracker (the same ``g`` channel the platform used for ``q_s``; the offset makes the S1 start
  posture, elbow at 90 deg by protocol, read 74-88 deg, and the far-target end 18-30 deg, within
  the prosthetic trials' 0.5-61 deg). Angles are wrapped to [-pi, pi) then unwrapped in time:
  the log's "unwrapped" ``g`` channels jump by 2 pi on some trials. Left-arm trials (``Trial.side``)
  log ``g`` mirrored: ``q_s = pi/2 - gUA`` and ``q_e = gUA - gE - pi`` there (``joint_angles``).
- Hand paths are normalised (``metrics.normalise_path``, start -> final logged hand position) and
  resampled to 200 samples; joint paths (rad) are resampled only. Every subject's hand paths are
  in one right-arm convention: the normalised path of a left-arm trial (``Trial.side``) is mirrored,
  its lateral component (the third, ``e3`` of ``metrics.reach_frame``) negated, which is the
  normalised path of the same reach done with the right arm (``Trial.mirrored``: the world is
  mirrored, ``e1``, ``e2`` follow and ``e3 = e1 x e2`` turns). So a case study's left-arm
  prosthetic paths are compared with, and averaged like, right-arm AB paths. Path variability and
  difference are computed per subject x modality x target over the last 10 trials; the path
  difference compares the mean prosthetic path with the same subject's mean AB path at the target.
- The authors' scripts' variants of four metrics are extra columns (``toolkit.analysis.definitions``):
  ``acromion_minus_c7_m``, ``terminal_error_norm`` (end point vs ``p_d`` in the sagittal plane,
  normalised by the start-to-``p_d`` distance), ``hand_path_difference_iter`` (per trial: against
  the AB trial of the same rank at that target in the same set, first two normalised
  coordinates), ``hand_path_variability_xy`` and ``joint_path_variability_xy_rad``.

Subjects: ``type`` in ``Raw/<S>/userInfo.json`` is 2 for able-bodied subjects and 0 for a case
study (the published S16). Every table has a ``group`` column, ``population`` or ``case study``;
the statistics (``stats.glm_tests``) use the population rows only, and a case study keeps its own
summary rows. ``AnalysisResult.subjects`` says, per subject, the type read and where it came from.
"""

from __future__ import annotations

import ctypes
import functools
import io
import math
import os
import platform
import re
import sys
import zipfile
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from hashlib import sha1
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from toolkit.analysis import metrics
from toolkit.errors import LogFormatError, SynergyError, SynergyInputError
from toolkit.io import json_text
from toolkit.io.atomic import write_atomic
from toolkit.io.json_text import JSONLimitError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.log_key import log_key
from toolkit.recordings.trial import Trial
from toolkit.recordings.trial_files import find_trials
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

ANALYSIS_VERSION = "3"  # 2: left-arm joint angles, per-trial arm from userInfo.json; 3: left hand paths mirrored
"""Bumped whenever a per-trial definition changes: invalidates caches."""
LAST_TRIALS = 10
"""Trials per subject x modality x target used for the aggregates (the paper: the last set)."""

TRIAL_COLUMNS = (
    "subject", "modality", "target", "session", "iteration",
    "completion_time_s", "release_time_s", "terminal_error_m", "hand_sparc",
    "c7_displacement_m", "acromion_displacement_m",
    "release_detected", "terminal_error_release_m", "terminal_error_reference", "joint_sparc",
    "hand_path_length_m", "reach_length_m", "peak_hand_speed_m_s", "n_samples", "in_last_10", "file",
    "acromion_minus_c7_m", "terminal_error_norm", "hand_path_difference_iter", "group",
)
"""Schema of ``AnalysisResult.trials`` (``trials.csv``); the first eleven columns are stable."""
POPULATION, CASE_STUDY = "population", "case study"
"""Values of the ``group`` column."""
SUBJECT_TYPES = {2: "able-bodied", 0: "case study"}
"""``type`` of a VRProEP ``userInfo.json`` -> what the subject is."""
SUBJECT_COLUMNS = ("subject", "type", "group", "n_trials", "type_source")
"""Schema of ``AnalysisResult.subjects`` (``subjects.csv``)."""

_SCALARS = (
    "completion_time_s", "release_time_s", "hand_sparc", "c7_displacement_m", "acromion_displacement_m",
    "joint_sparc", "hand_path_length_m", "reach_length_m", "peak_hand_speed_m_s", "n_samples",
    "target_index", "hand_start_x", "hand_start_y", "hand_start_z",
)
"""Per-trial numbers that need no other trial (cached); terminal error needs the AB trials."""

SUMMARY_COLUMNS = (
    "subject", "modality", "target", "n_trials",
    "completion_time_s", "release_time_s", "terminal_error_m", "hand_sparc",
    "c7_displacement_m", "acromion_displacement_m", "joint_sparc",
    "hand_path_variability", "hand_path_difference", "joint_path_variability_rad",
    "joint_path_difference_rad",
    "acromion_minus_c7_m", "terminal_error_norm", "hand_path_variability_xy", "joint_path_variability_xy_rad",
    "hand_path_difference_iter", "group",
)
"""Schema of ``AnalysisResult.summary`` (``summary.csv``): medians of the times (the paper's
median completion time), means of the other per-trial metrics; path variability (normalised
units / rad) and difference from the same subject's AB mean path (empty for AB rows)."""


@dataclass
class TrialPaths:
    """Normalised hand path (n, 3), joint path (n, 2) rad [q_s, q_e], final and release hand
    positions (3,) m in the log world frame, of one trial."""

    hand: np.ndarray
    joint: np.ndarray
    end: np.ndarray
    release: np.ndarray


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
        return sorted(set(self.trials.loc[self.trials["group"] == POPULATION, "subject"]), key=_natural)

    @property
    def case_studies(self) -> list[str]:
        return sorted(set(self.trials.loc[self.trials["group"] == CASE_STUDY, "subject"]), key=_natural)


def joint_angles(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder ``q_s`` and elbow ``q_e`` (rad) of a trial, see the module notes.

    The same physical angles on either arm: ``q_s`` is the upper arm's sagittal angle (hanging =
    -pi/2, positive forwards/up), ``q_e`` the elbow flexion. A left-arm trial (``trial.side``) logs
    the tracker ``g`` channels mirrored, ``g -> -g`` (``Trial.mirrored``; the platform's
    ``q_s = -(gUA + pi/2)``, which is this ``q_s`` less half a turn), so they are turned back
    before the right-arm formulas.
    """
    g_sign = -1.0 if trial.side == "left" else 1.0
    g_ua = g_sign * trial.upper_arm.angles[:, 2]
    q_s = _continuous(g_ua + np.pi / 2)
    if trial.is_prosthetic:
        if trial.elbow_angle is None:
            raise LogFormatError(f"{trial.source}: prosthetic trial without qE")
        q_e = -np.asarray(trial.elbow_angle, dtype=np.float64)
    else:
        forearm = trial.trackers.get("forearm")
        if forearm is None:
            raise LogFormatError(f"{trial.source}: AB trial without the forearm (E) tracker")
        q_e = _continuous(g_sign * forearm.angles[:, 2] - g_ua - np.pi)
    return q_s, q_e


def _continuous(angle: np.ndarray) -> np.ndarray:
    """Wrapped to [-pi, pi) at the first sample, continuous afterwards."""
    return np.unwrap(metrics.wrap_angle(angle))


def trial_metrics(trial: Trial, n: int = metrics.N_SAMPLES) -> tuple[dict[str, float], TrialPaths]:
    """The per-trial numbers of ``_SCALARS`` and the paths of one trial (see the module notes)."""
    t = trial.t
    if trial.n < 3:
        raise LogFormatError(f"{trial.source}: the log is too short: {trial.n} sample(s); a reach needs at least 3")
    fs = 1.0 / float(np.median(np.diff(t)))
    hand = trial.hand
    joint = np.column_stack(joint_angles(trial))
    try:
        hand_speed = metrics.speed(hand, t)
        k = metrics.release_index(hand, t)
        # Hand and joint paths resampled together: the same filter and instants, one call.
        hand_norm = metrics.normalise_path(hand)
        if trial.side == "left":  # into the right-arm convention (module notes)
            hand_norm[:, 2] = -hand_norm[:, 2]
        both = metrics.resample(np.column_stack([hand_norm, joint]), n, t=t)
        hand_path, joint_path = both[:, :3], both[:, 3:]
        joint_speed = metrics.speed(joint, t)
        joint_sparc = metrics.sparc(joint_speed, fs) if joint_speed.max() > 0 else 0.0
        values = {
            "completion_time_s": metrics.completion_time(t),
            "release_time_s": float(t[k] - t[0]) if k is not None else math.nan,
            "hand_sparc": metrics.sparc(hand_speed, fs),
            "c7_displacement_m": metrics.displacement(trial.c7),
            "acromion_displacement_m": metrics.displacement(trial.acromion),
            "joint_sparc": joint_sparc,
            "hand_path_length_m": float(np.linalg.norm(np.diff(hand, axis=0), axis=1).sum()),
            "reach_length_m": float(np.linalg.norm(hand[-1] - hand[0])),
            "peak_hand_speed_m_s": float(hand_speed.max()),
            "n_samples": float(trial.n),
            "target_index": float(TARGETS.index(trial.target)),
            "hand_start_x": float(hand[0, 0]), "hand_start_y": float(hand[0, 1]),
            "hand_start_z": float(hand[0, 2]),
        }
        paths = TrialPaths(np.ascontiguousarray(hand_path), np.ascontiguousarray(joint_path), hand[-1].copy(),
                           hand[k if k is not None else -1].copy())
    except SynergyError as exc:
        raise LogFormatError(f"{trial.source}: {exc}") from None
    return values, paths


def _pack(values: dict[str, float], paths: TrialPaths) -> np.ndarray:
    """One trial's result as one float64 row (``_SCALARS``, hand, joint, end, release): a worker
    sends it back at a fifth of the pickling cost of the dict and the dataclass of arrays."""
    return np.concatenate([[values[c] for c in _SCALARS], paths.hand.ravel(), paths.joint.ravel(), paths.end,
                           paths.release])


def _unpack(row: np.ndarray) -> tuple[dict[str, float], TrialPaths]:
    """The inverse of ``_pack`` (the paths are views of ``row``); the same Python floats."""
    k, n = len(_SCALARS), metrics.N_SAMPLES
    return (dict(zip(_SCALARS, row[:k].tolist(), strict=True)),
            TrialPaths(row[k:k + 3 * n].reshape(n, 3), row[k + 3 * n:k + 5 * n].reshape(n, 2),
                       row[k + 5 * n:k + 5 * n + 3], row[k + 5 * n + 3:]))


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
    tag = sha1(f"{ANALYSIS_VERSION}|{metrics.N_SAMPLES}|{'|'.join(_SCALARS)}".encode()).hexdigest()[:10]
    return Path(cache_dir) / f"trial-metrics-{tag}.npz"


def _load_cache(cache_dir: Path | None) -> dict[str, tuple[dict[str, float], TrialPaths]]:
    if cache_dir is None:
        return {}
    path = _cache_file(cache_dir)
    if not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = z["keys"].tolist()
            scalars, hand, joint, end, release = z["scalars"], z["hand"], z["joint"], z["end"], z["release"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return {}  # unreadable cache: recompute everything, it is rewritten afterwards
    return {key: (dict(zip(_SCALARS, map(float, scalars[i]), strict=True)),
                  TrialPaths(hand[i], joint[i], end[i], release[i]))
            for i, key in enumerate(keys)}


def _save_cache(cache_dir: Path, entries: dict[str, tuple[dict[str, float], TrialPaths]]) -> None:
    keys = list(entries)
    buf = io.BytesIO()
    np.savez(
        buf,
        keys=np.array(keys, dtype=str),
        scalars=np.array([[entries[k][0][c] for c in _SCALARS] for k in keys]).reshape(len(keys), -1),
        hand=np.array([entries[k][1].hand for k in keys]).reshape(len(keys), metrics.N_SAMPLES, 3),
        joint=np.array([entries[k][1].joint for k in keys]).reshape(len(keys), metrics.N_SAMPLES, 2),
        end=np.array([entries[k][1].end for k in keys]).reshape(len(keys), 3),
        release=np.array([entries[k][1].release for k in keys]).reshape(len(keys), 3),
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

    def batch_arrived(b: int, results: list[tuple[str, object]]) -> None:
        for k, res in enumerate(results):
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
    group_rows = _subject_rows(dataset_root, sorted({f.subject for f in files}, key=_natural), pool_case_studies)
    cache_dir = Path(cache_dir) if cache_dir is not None else None
    cached = _load_cache(cache_dir)
    infos: dict[str, int] = {}
    keys = [log_key(f.path, infos) for f in files]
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
            results[todo[i][1]] = _unpack(value)  # type: ignore[arg-type]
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
    trials = pd.DataFrame(rows)
    trials["in_last_10"] = _last_trials(trials)
    _terminal_errors(trials, trial_paths)
    trials["release_detected"] = trials["release_time_s"].notna()
    trials["n_samples"] = trials["n_samples"].astype(int)
    trials["acromion_minus_c7_m"] = trials["acromion_displacement_m"] - trials["c7_displacement_m"]
    trials["hand_path_difference_iter"] = _iteration_differences(trials, trial_paths)
    trials["group"] = trials["subject"].map(groups.set_index("subject")["group"])
    trials = trials[list(TRIAL_COLUMNS)]
    summary, mean_paths = _summarise(trials, trial_paths)
    groups["n_trials"] = groups["subject"].map(trials["subject"].value_counts()).fillna(0).astype(int)
    return AnalysisResult(trials, summary, mean_paths, skipped, hits, groups[list(SUBJECT_COLUMNS)],
                          trial_paths, ignored=list(scan.ignored))


def _natural(text: str) -> tuple:
    return tuple(int(tok) if tok.isdigit() else tok for tok in re.split(r"(\d+)", str(text)))


def _names(option: str, value) -> list[str]:
    if isinstance(value, str):
        value = [value]
    try:
        names = [str(v).strip() for v in value]
    except TypeError:
        raise SynergyInputError(f"{option}: expected a list of subject names, got {value!r}") from None
    if not names or any(not n for n in names):
        raise SynergyInputError(f"{option}: expected subject names such as S1, got {value!r}")
    return names


def select_subjects(files, subjects, exclude):
    """The ``TrialFile``s of the chosen subjects: all, or ``subjects``, minus ``exclude``
    (``SynergyInputError`` naming an unknown subject and listing those found)."""
    found = sorted({f.subject for f in files}, key=_natural)
    chosen = set(found)
    for option, value in (("subjects", subjects), ("exclude", exclude)):
        if value is None:
            continue
        names = _names(option, value)
        unknown = [n for n in names if n not in chosen | set(found)]
        if unknown:
            raise SynergyInputError(
                f"{option}: subject(s) {', '.join(unknown)} not in the data set; found {', '.join(found)}")
        chosen = chosen & set(names) if option == "subjects" else chosen - set(names)
    if not chosen:
        raise SynergyInputError(f"subjects: the selection leaves no subject (found {', '.join(found)})")
    return [f for f in files if f.subject in chosen]


def subject_groups(dataset_root: str | Path, subjects: list[str], pool_case_studies: bool = False) -> pd.DataFrame:
    """Per subject: ``type`` from ``Raw/<S>/userInfo.json`` (``SUBJECT_TYPES``), the ``group`` it
    counts in and where the type came from. A subject without a userInfo file or without a
    ``type`` field counts as able-bodied, and ``type_source`` says so. A ``type`` other than 0 or
    2 is a ``LogFormatError`` naming the file."""
    import pandas as pd

    return pd.DataFrame(_subject_rows(dataset_root, subjects, pool_case_studies), columns=list(SUBJECT_COLUMNS))


def _subject_rows(dataset_root: str | Path, subjects: list[str], pool_case_studies: bool) -> list[dict]:
    """The rows of :func:`subject_groups` (its checks, without pandas)."""
    rows = []
    for name in subjects:
        path = Path(dataset_root) / "Raw" / name / "userInfo.json"
        kind, source = 2, "userInfo.json type"
        if not path.is_file():
            source = "no userInfo.json: taken as able-bodied (type 2)"
        else:
            try:
                info = json_text.loads(path.read_text(encoding="utf-8-sig"))
            except JSONLimitError as exc:
                raise LogFormatError(f"{path}: {exc}") from None
            except (OSError, ValueError) as exc:
                raise LogFormatError(f"{path}: cannot read the subject type ({exc})") from None
            if not isinstance(info, dict) or "type" not in info:
                source = "no type field in userInfo.json: taken as able-bodied (type 2)"
            else:
                kind = info["type"]
                if isinstance(kind, bool) or kind not in SUBJECT_TYPES:
                    accepted = ", ".join(f"{k} ({v})" for k, v in SUBJECT_TYPES.items())
                    raise LogFormatError(f"{path}: field type is {kind!r}; accepted {accepted}")
        case = SUBJECT_TYPES[int(kind)] == "case study"
        group = POPULATION if (not case or pool_case_studies) else CASE_STUDY
        if case and pool_case_studies:
            source += "; case study pooled into the population on request"
        rows.append({"subject": name, "type": int(kind), "group": group, "n_trials": 0, "type_source": source})
    return rows


def _iteration_differences(trials: pd.DataFrame, paths: list[TrialPaths]) -> np.ndarray:
    """The scripts' per-iteration hand path difference (``metrics.path_difference_xy``) of each
    prosthetic trial against the AB trial of the same subject, target, set and rank within the
    set (by iteration); NaN for AB trials and where no such AB trial exists."""
    out = np.full(len(trials), np.nan)
    rank = trials.groupby(["subject", "modality", "target", "session"])["iteration"].rank(method="first")
    key = list(zip(trials["subject"], trials["target"], trials["session"], rank.astype(int), strict=True))
    is_ab = (trials["modality"] == "AB").to_numpy()
    ab = {k: i for i, k in enumerate(key) if is_ab[i]}
    pairs = [(i, ab[k]) for i, k in enumerate(key) if not is_ab[i] and k in ab]
    if pairs:
        rows, refs = (np.array(v) for v in zip(*pairs, strict=True))
        hand = np.stack([p.hand[:, :2] for p in paths])
        # metrics.path_difference_xy for every pair at once
        sums = np.abs(hand[refs] - hand[rows]).sum(axis=1)
        out[rows] = np.hypot(sums[:, 0], sums[:, 1])
    return out


def _last_trials(trials: pd.DataFrame) -> np.ndarray:
    """True for the last ``LAST_TRIALS`` trials (by session, iteration) of each subject x modality x
    target."""
    order = trials.sort_values(["session", "iteration"]).groupby(["subject", "modality", "target"],
                                                                 sort=False)
    rank_from_end = order.cumcount(ascending=False)
    return (rank_from_end.reindex(trials.index) < LAST_TRIALS).to_numpy()


def _terminal_errors(trials: pd.DataFrame, paths: list[TrialPaths]) -> None:
    ends = np.array([p.end for p in paths])
    releases = np.array([p.release for p in paths])
    starts = trials[["hand_start_x", "hand_start_y", "hand_start_z"]].to_numpy()
    err_norm = np.full(len(trials), np.nan)
    err = np.full(len(trials), np.nan)
    err_rel = np.full(len(trials), np.nan)
    ref = np.full(len(trials), "none: no AB trials for this subject and target", dtype=object)
    ab = trials["modality"].eq("AB") & trials["in_last_10"]
    for idx in trials.groupby(["subject", "target"]).groups.values():
        idx = np.asarray(idx)
        ref_rows = idx[ab.to_numpy()[idx]]
        if ref_rows.size == 0:
            continue
        p_d = np.median(ends[ref_rows], axis=0)
        err[idx] = np.linalg.norm(ends[idx] - p_d, axis=1)
        err_rel[idx] = np.linalg.norm(releases[idx] - p_d, axis=1)
        # Sagittal plane of the log world: x (the subject faces -x) and y (up).
        reach = np.linalg.norm(p_d[:2] - starts[idx, :2], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            err_norm[idx] = np.where(reach > 1e-6, np.linalg.norm(ends[idx, :2] - p_d[:2], axis=1) / reach, np.nan)
        ref[idx] = f"median end of {ref_rows.size} AB trials"
    trials["terminal_error_norm"] = err_norm
    trials["terminal_error_m"] = err
    trials["terminal_error_release_m"] = err_rel
    trials["terminal_error_reference"] = ref


def _summarise(trials: pd.DataFrame, paths: list[TrialPaths]):
    last = trials[trials["in_last_10"]]
    keys = ["subject", "modality", "target"]
    means = ["terminal_error_m", "hand_sparc", "c7_displacement_m", "acromion_displacement_m", "joint_sparc",
             "acromion_minus_c7_m", "terminal_error_norm", "hand_path_difference_iter"]
    grouped = last.groupby(keys, sort=False)
    agg = grouped[["completion_time_s", "release_time_s"]].median().join(grouped[means].mean())
    agg["n_trials"] = grouped.size()
    order = {m: k for k, m in enumerate(MODALITIES)}
    torder = {t: k for k, t in enumerate(TARGETS)}
    groups = sorted(grouped.indices.items(), key=lambda kv: (kv[0][0], order[kv[0][1]], torder[kv[0][2]]))
    positions = last.index.to_numpy()
    mean_paths: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]] = {}
    rows = []
    for key, pos in groups:
        idx = positions[pos]
        hand = np.stack([paths[i].hand for i in idx])
        joint = np.stack([paths[i].joint for i in idx])
        mean_paths[key] = (hand.mean(axis=0), joint.mean(axis=0))
        several = len(idx) > 1
        rows.append({
            "subject": key[0], "modality": key[1], "target": key[2], **agg.loc[key].to_dict(),
            "hand_path_variability": metrics.path_variability(hand) if several else math.nan,
            "joint_path_variability_rad": metrics.path_variability(joint) if several else math.nan,
            "hand_path_variability_xy": metrics.path_variability_xy(hand) if several else math.nan,
            "joint_path_variability_xy_rad": metrics.path_variability_xy(joint) if several else math.nan,
            "group": last["group"].iloc[pos[0]],
        })
    for row in rows:
        key = (row["subject"], row["modality"], row["target"])
        ab = mean_paths.get((row["subject"], "AB", row["target"]))
        if row["modality"] == "AB" or ab is None:
            row["hand_path_difference"] = row["joint_path_difference_rad"] = math.nan
        else:
            row["hand_path_difference"] = metrics.path_difference(ab[0], mean_paths[key][0])
            row["joint_path_difference_rad"] = metrics.path_difference(ab[1], mean_paths[key][1])
    import pandas as pd

    summary = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    summary["n_trials"] = summary["n_trials"].astype(int)
    return summary, mean_paths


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

"""The counterfactual of a whole data set: every trial's :func:`~toolkit.recordings.counterfactual.counterfactual`
on the executor layer, with a per-file cache, and the rows and resampled paths of the results."""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from hashlib import sha1
from pathlib import Path
from typing import Any, cast

import numpy as np

from toolkit.errors import CacheWarning, SynergyError
from toolkit.io import json_text
from toolkit.io.atomic import write_atomic
from toolkit.recordings.counterfactual import ROW_COLUMNS, CounterfactualError, counterfactual
from toolkit.recordings.log_key import log_key
from toolkit.recordings.reconstruct import reconstruct
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.tracker_quality import bridged, flag_names, warn
from toolkit.recordings.trial_files import parse_trial_path
from toolkit.recordings.vrproep import read_trial
from toolkit.runtime.executor import check_executor, check_workers, default_workers, map_tasks

CACHE_VERSION = "4"
PATH_POINTS = 60
"""Samples kept per stretch path for the figures (linear resampling)."""


def _resample(x: np.ndarray, n: int = PATH_POINTS) -> list[float]:
    if x.shape[0] == 1:
        return [float(x[0])] * n
    s = np.linspace(0.0, x.shape[0] - 1.0, n)
    return np.interp(s, np.arange(x.shape[0]), x).tolist()


def trial_result(path: str, user: str, synergies: Sequence[str], target_W=None) -> dict:
    """Worker: rows and resampled paths of one trial file (``{"rows": [...], "paths": [...]}``)."""
    trial = read_trial(path)
    if trial.modality == "AB":  # before the reconstruction: the same error, sooner
        raise CounterfactualError(f"{path}: the AB trial has no prosthetic interface (no enable/qE); a "
                                  "counterfactual needs a TS, JS or EP trial")
    subject = read_subject(user)
    target = None if target_W is None else np.asarray(target_W.get(trial.target), dtype=float)
    trial, quality = bridged(trial)  # tracker dropouts and jumps never reach the reconstruction
    warn(trial, quality)
    cf = counterfactual(reconstruct(trial, subject), synergies, target=target)
    rows = cf.rows()
    if quality.bits:
        extra = [f"tracker_{k}" for k in flag_names(quality.bits).split(";")]
        for r in rows:
            r["flag"] = ";".join([*filter(None, [r["flag"]]), *extra])
    paths = [{"stretch": i, "synergy": name, "target": trial.target, "modality": trial.modality,
              "subject": trial.subject, "along": _resample(p.along - p.along[0]),
              "in_plane": _resample(p.in_plane), "out_of_plane": _resample(p.out_of_plane)}
             for (i, name), p in cf.paths.items()]
    return {"rows": rows, "paths": paths,
            "skipped": [(i, msg) for i, msg in cf.skipped]}


def _usable(value: object) -> bool:
    """Whether a cache entry has :func:`trial_result`'s layout: rows with every column, paths of
    :data:`PATH_POINTS` numbers, skipped pairs."""
    if not isinstance(value, dict) or not all(isinstance(value.get(k), list) for k in ("rows", "paths", "skipped")):
        return False
    rows_ok = all(isinstance(r, dict) and set(ROW_COLUMNS) <= set(r) for r in value["rows"])
    paths_ok = all(isinstance(p, dict) and all(isinstance(p.get(c), list) and len(p[c]) == PATH_POINTS
                                               for c in ("along", "in_plane", "out_of_plane"))
                   for p in value["paths"])
    return rows_ok and paths_ok


def _job(args) -> tuple[str, object]:
    try:
        return "ok", trial_result(*args)
    except Exception as exc:  # noqa: BLE001 - reported per file, as the analysis does
        if isinstance(exc, SynergyError):
            return "bad", str(exc)
        raise


def run_dataset(files: Sequence[tuple[str, str]], synergies: Sequence[str],
                targets: Mapping[str, Mapping[str, np.ndarray]] | None = None, cache_dir=None,
                workers: int | None = None, progress=None,
                executor=None) -> tuple[list[dict], list[dict], list[tuple[str, str]]]:
    """Counterfactual of every ``(trial_csv, userInfo_json)`` in ``files`` on the executor layer
    (:func:`toolkit.runtime.executor.map_tasks`, as :mod:`toolkit.analysis.dataset`: a local pool of ``workers``
    processes from 8 trials to compute, or ``executor``), with a per-file cache in ``cache_dir``
    (key: absolute path, size, mtime, synergies, cache version). ``targets[subject][target]``:
    target positions in the model world (m). Returns rows, resampled paths and ``(file,
    message)`` of the trials that failed. On an interrupt (``KeyboardInterrupt``) the pool's
    workers are ended and the trials finished so far are saved to the cache before it
    propagates, so the rerun only computes the rest."""
    workers = check_workers(workers if workers is not None else default_workers())
    check_executor(executor)
    tag = sha1(f"{CACHE_VERSION}|{','.join(synergies)}|{PATH_POINTS}".encode()).hexdigest()[:10]
    cache_file = Path(cache_dir) / f"counterfactual-{tag}.json" if cache_dir is not None else None
    cache: dict[str, dict] = {}
    if cache_file is not None and cache_file.is_file():
        try:
            loaded = json_text.loads(cache_file.read_text())
        except (OSError, ValueError):
            loaded = {}
        cache = loaded if isinstance(loaded, dict) else {}  # not an object: not a cache of ours
        wrong = [k for k, v in cache.items() if not _usable(v)]
        if wrong or not isinstance(loaded, dict):
            what = (f"{len(wrong)} entr{'ies' if len(wrong) > 1 else 'y'} not of this version's layout (rows, "
                    f"paths of {PATH_POINTS} points)" if wrong else "not a JSON object")
            warnings.warn(f"{cache_file}: {what}; ignored, recomputed", CacheWarning, stacklevel=2)
            for k in wrong:
                del cache[k]
    jobs, keys = [], []
    for path, user in files:
        subject = parse_trial_path(path).subject
        tgt = None
        if targets is not None and subject in targets:
            tgt = {k: np.asarray(v, dtype=float).tolist() for k, v in targets[subject].items()}
        keys.append(log_key(Path(path)) + "|" + json.dumps(tgt))
        jobs.append((str(path), str(user), tuple(synergies), tgt))
    todo = [i for i, k in enumerate(keys) if k not in cache]
    done: dict[int, dict] = {}  # file index -> its trial_result, computed in this run
    failed: dict[int, str] = {}  # file index -> its SynergyError's message

    def save() -> None:
        if cache_file is not None and done:
            for i, value in done.items():
                cache[keys[i]] = value
            cache_file.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(cache_file, json.dumps({k: cache[k] for k in keys if k in cache}), force=True)

    def arrived(k: int, res: object) -> None:
        status, value = cast("tuple[str, Any]", res)  # _job's: ("ok", trial_result) or ("bad", message)
        if status == "ok":
            done[todo[k]] = value
        else:
            failed[todo[k]] = value
        if progress is not None:
            progress(len(files) - len(todo) + len(done) + len(failed), len(files))

    try:
        map_tasks(_job, [jobs[i] for i in todo], executor=executor, workers=workers, chunksize=1,
                  on_result=arrived, min_parallel=8)
    except KeyboardInterrupt:
        save()  # the finished trials: the rerun starts from them
        raise
    save()
    rows, paths, bad = [], [], []
    for i, key in enumerate(keys):
        if i in failed:
            bad.append((jobs[i][0], failed[i]))
            continue
        value = done[i] if i in done else cache[key]
        rows += value["rows"]
        paths += value["paths"]
    return rows, paths, bad

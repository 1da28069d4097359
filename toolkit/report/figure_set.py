"""The report's figures: which are drawn, from exactly which data, and how.

:func:`report_figures` draws (through :mod:`toolkit.viz.figures` and :mod:`toolkit.viz.plots`) the
normalised hand and joint paths (mean +- sd) of the population per target and of a representative
subject at Far (:func:`representative_subject`), the paper's box plots per metric, the learning
figures with their regression lines (with more than one set per subject) and, per case-study
subject, its metrics, its paths at Far and its learning against the population. Each figure (PNG,
PDF, SVG: ``toolkit.viz.publication``) and its caption are kept in a :class:`FigureCache` keyed by
a hash of the data the figure draws (tables by pandas' row hashes, :func:`frame_digest`), so a
rerun on unchanged data copies them instead of drawing again, without importing Matplotlib; the
figures still to draw are drawn on forked worker processes when more than one is asked for.
Captions go to the report, not into the images.
"""

from __future__ import annotations

import functools
import hashlib
import shutil
from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from toolkit.analysis.dataset import AnalysisResult
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial_files import natural_key
from toolkit.runtime.executor import map_tasks
from toolkit.viz import figures as rf
from toolkit.viz.publication import FORMATS, figure_paths

if TYPE_CHECKING:
    import pandas as pd

PATH_TARGETS = TARGETS
"""Targets with hand and joint path figures."""


FIGURE_VERSION = "3"
"""Bumped whenever a figure's drawing changes: invalidates the figure cache."""


class FigureCache:
    """PNGs (and captions) keyed by a hash of exactly the data a figure draws, in ``folder``: a
    rerun on unchanged data copies them instead of drawing again. ``folder=None``: always draw."""

    def __init__(self, folder: Path | None):
        self.folder = folder
        self.used: set[str] = set()
        self.hits = 0
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)

    def lookup(self, parts: list, path: Path) -> tuple[str, dict | None]:
        """The key of the figure ``path`` drawn from ``parts``, and its record if the cache has it
        (its files then copied beside ``path``), else ``None``: draw it, then :meth:`store` it."""
        digest = hashlib.sha1(f"{FIGURE_VERSION}|{_matplotlib_version()}|{path.name}".encode())
        for part in parts:
            digest.update(part if isinstance(part, bytes) else str(part).encode())
        key = digest.hexdigest()
        self.used.add(key)
        if self.folder is not None:
            kept = {fmt: self.folder / f"{key}.{fmt}" for fmt in FORMATS}
            txt = self.folder / f"{key}.txt"
            if txt.is_file() and all(f.is_file() for f in kept.values()):
                for fmt, file in figure_paths(path).items():
                    shutil.copyfile(kept[fmt], file)
                self.hits += 1
                return key, {"path": path, "caption": txt.read_text(encoding="utf-8"), "cached": True}
        return key, None

    def store(self, key: str, path: Path, info: dict) -> None:
        if self.folder is not None:
            for fmt, file in figure_paths(path).items():
                shutil.copyfile(file, self.folder / f"{key}.{fmt}")
            (self.folder / f"{key}.txt").write_text(caption_of(info), encoding="utf-8")

    def prune(self) -> None:
        """Drop the entries this run did not use."""
        if self.folder is None:
            return
        for f in self.folder.iterdir():
            if f.stem not in self.used:
                f.unlink()


@functools.cache
def _matplotlib_version() -> str:
    """Matplotlib's version, from its package metadata: a rerun whose figures all come from the
    cache does not import Matplotlib (about a second)."""
    from importlib.metadata import version

    return version("matplotlib")


def frame_digest(frame: pd.DataFrame) -> bytes:
    """Bytes that change with any label, dtype or value of ``frame`` (pandas' 64-bit hash of each
    row, index included): a cache key part, some ten times cheaper than the table as CSV text."""
    import pandas as pd

    head = repr((list(frame.columns), [str(t) for t in frame.dtypes], frame.shape)).encode()
    return head + pd.util.hash_pandas_object(frame, index=True).to_numpy().tobytes()


_PENDING: list = []
"""The figures :func:`_draw_figures` hands to forked workers, with whether their records keep the
Matplotlib figure: a worker finds them here, inherited at the fork (they are closures over the
analysis, not picklable)."""


def _draw_pending(i: int) -> dict:
    draw, keep = _PENDING[i]
    return _drawn(draw, keep)


def _drawn(draw, keep: bool) -> dict:
    """The record of ``draw()``, without its Matplotlib figure unless ``keep`` (from a worker, the
    figure comes back pickled: 20-100 ms each way, a tenth of the figure's drawing)."""
    info = draw()
    if not keep:
        info.pop("figure", None)
    return info


def _draw_figures(jobs: dict[str, tuple], cache: FigureCache, workers: int,
                  first: Collection[str] = (), keep_figures: bool = True) -> dict[str, dict]:
    """``{name: (parts, path, draw)}`` -> ``{name: record}`` in the same order: each figure from
    the cache, or drawn (``draw()``, which writes ``path``), on ``workers`` forked processes when
    more than one. ``first``: names to start first, the slowest, so that no worker is left idle
    at the end while another draws one of them. ``keep_figures``: whether a drawn figure's record
    keeps its Matplotlib ``figure``."""
    out: dict[str, dict] = {}
    todo = []
    for name, (parts, path, draw) in jobs.items():
        key, cached = cache.lookup(parts, path)
        if cached is None:
            todo.append((name, key, path, draw))
        else:
            out[name] = cached
    todo.sort(key=lambda job: job[0] not in first)  # stable: the rest keep their order
    if workers > 1 and len(todo) > 1:
        import toolkit.viz.plots  # noqa: F401  Matplotlib, imported once here rather than in each worker

        _PENDING[:] = [(draw, keep_figures) for *_, draw in todo]
        try:
            # keep=True (the default): map_tasks returns the list of results
            drawn = cast("list[dict]", map_tasks(_draw_pending, range(len(todo)), workers=workers, chunksize=1))
        finally:
            _PENDING.clear()
    else:
        drawn = [_drawn(draw, keep_figures) for *_, draw in todo]
    for (name, key, path, _), info in zip(todo, drawn, strict=True):
        cache.store(key, path, info)
        out[name] = info
    return {name: out[name] for name in jobs}  # in the order of jobs


def representative_subject(result: AnalysisResult, target: str = "far") -> str | None:
    """The population subject whose mean normalised hand paths at ``target`` lie nearest the
    population's: the smallest sum over the modalities of the RMS distance between its mean path
    and the mean of the subjects' mean paths; among the subjects with every modality the
    population has there. ``None`` without population paths."""
    pop = set(result.population)
    cells = {(s, m): hand for (s, m, t), (hand, _) in result.mean_paths.items() if t == target and s in pop}
    mods = [m for m in MODALITIES if any(k[1] == m for k in cells)]
    subjects = sorted({s for s, _ in cells if all((s, m) in cells for m in mods)}, key=natural_key)
    if not subjects:
        return None
    centre = {m: np.mean([cells[(s, m)] for s in subjects], axis=0) for m in mods}

    def distance(s: str) -> float:
        return float(sum(np.sqrt(np.mean(np.sum((cells[(s, m)] - centre[m]) ** 2, axis=1))) for m in mods))

    return min(subjects, key=distance)


REPRESENTATIVE_RULE = ("the population subject whose mean normalised hand paths at Far are nearest the population's "
                       "(smallest sum over the modalities of the RMS distance between mean paths)")


def _path_jobs(result: AnalysisResult, fig_dir: Path, rows: np.ndarray, stem: str, who: str,
               reference: bool = False, why: str = "") -> dict[str, tuple]:
    """Hand and joint path figures ``<kind>_paths_<stem>`` of the trials ``rows`` (indices into
    ``result.trials``), per modality, titled by ``who`` (``why``, in the caption only, says how it
    was chosen); ``reference``: the population's mean paths dashed beside."""
    trials = result.trials
    by_mod: dict[str, list[int]] = {}
    for i in rows.tolist():
        by_mod.setdefault(trials["modality"].iat[i], []).append(i)
    by_mod = {m: by_mod[m] for m in MODALITIES if m in by_mod}
    subjects = sorted(set(trials["subject"].iloc[rows]), key=natural_key)
    counts = ", ".join(f"{m} {len(v)}" for m, v in by_mod.items())
    target = trials["target"].iat[int(rows[0])]
    chosen = f" ({why})" if why else ""
    caption = (f"{who}{chosen}: n = {len(subjects)} subject(s) ({' '.join(subjects)}), target {target}, "
               f"last 10 trials per subject, modality and target, pooled: {counts} trials. Line: mean; "
               "band: +- 1 sd across trials (ddof 1)" + ("; dashed: the population's means." if reference else "."))
    refs: dict[str, dict[str, np.ndarray]] = {"hand": {}, "joint": {}}
    if reference:
        pop = (trials["group"] == "population") & trials["in_last_10"] & (trials["target"] == target)
        for m in by_mod:
            idx = np.nonzero((pop & (trials["modality"] == m)).to_numpy())[0]
            if idx.size:
                refs["hand"][m] = np.mean([result.paths[i].hand for i in idx], axis=0)
                refs["joint"][m] = np.mean([result.paths[i].joint for i in idx], axis=0)
    out = {}
    for kind, title in (("hand", f"normalised hand paths, target {target}, {who}"),
                        ("joint", f"shoulder and elbow angles, target {target}, {who}")):
        paths = {m: np.stack([getattr(result.paths[i], kind) for i in v]) for m, v in by_mod.items()}
        name = f"{kind}_paths_{stem}"
        path = fig_dir / f"{name}.png"
        parts = [caption, title, *(m.encode() + p.tobytes() for m, p in paths.items()),
                 *(m.encode() + p.tobytes() for m, p in refs[kind].items())]

        def drawn(paths=paths, kind=kind, title=title, path=path, ref=refs[kind] or None):
            from toolkit.viz import plots  # Matplotlib: only when a figure is drawn
            from toolkit.viz.publication import save_figure

            build = plots.hand_paths_figure if kind == "hand" else plots.joint_paths_figure
            data, fig = build(paths, title, ref)
            save_figure(fig, path)
            return {"path": path, "caption": caption, "data": data, "figure": fig}

        out[name] = (parts, path, drawn)
    return out


def _path_figures(result: AnalysisResult, fig_dir: Path) -> dict[str, tuple]:
    """Hand and joint paths: the population's last 10 trials pooled per target, a representative
    subject's (``REPRESENTATIVE_RULE``) and each case-study subject's at Far."""
    trials = result.trials
    last = trials["in_last_10"]
    mask = (trials["group"] == "population") & last
    out = {}
    for target in PATH_TARGETS:
        rows = np.nonzero((mask & (trials["target"] == target)).to_numpy())[0]
        if rows.size:
            out.update(_path_jobs(result, fig_dir, rows, target, "population"))
    chosen = representative_subject(result)
    far = trials["target"] == "far"
    if chosen is not None:
        rows = np.nonzero((mask & far & (trials["subject"] == chosen)).to_numpy())[0]
        out.update(_path_jobs(result, fig_dir, rows, f"far_{chosen}", f"representative subject {chosen}",
                              why=REPRESENTATIVE_RULE))
    for subject in result.case_studies:
        rows = np.nonzero((last & far & (trials["subject"] == subject)).to_numpy())[0]
        if rows.size:
            out.update(_path_jobs(result, fig_dir, rows, f"far_case_{subject}", f"case study {subject}",
                                  reference=True))
    return out


def report_figures(result: AnalysisResult, stats: pd.DataFrame, definitions, fig_dir: Path,
                   cache: FigureCache, workers: int = 1, keep_figures: bool = True) -> dict[str, dict]:
    """Every figure of the report (module notes) drawn into ``fig_dir`` or copied from ``cache``
    (pruned of the entries not used), on ``workers`` forked processes: ``{name: record}`` with
    the PNG's ``path`` (PDF and SVG beside it), its ``caption``, its Matplotlib ``figure`` when
    drawn (and ``keep_figures``), and a case study's ``table``."""
    from toolkit.analysis.stats import population_rows

    fig_dir.mkdir(parents=True, exist_ok=True)
    jobs = _path_figures(result, fig_dir)
    pop_summary = population_rows(result.summary)
    pop_trials = population_rows(result.trials)
    for name, column in rf.figure_files(definitions).items():
        path = fig_dir / f"{name}.png"
        data = frame_digest(pop_summary[["subject", "modality", "target", "n_trials", column]])
        per_trial = (frame_digest(pop_trials.loc[pop_trials["in_last_10"], ["subject", "modality", "target", column]])
                     if column in pop_trials else b"")
        tests = frame_digest(stats[(stats["metric"] == column) & (stats["test"] == "tukey")])
        jobs[name] = ([data, per_trial, tests], path,
                      lambda c=column, p=path: rf.plot_metric(result.summary, c, p, stats=stats, trials=result.trials))
    several = not pop_trials.empty and pop_trials.groupby("subject")["session"].nunique().max() > 1
    for column in rf.LEARNING_METRICS:
        for subject in ([None] if several else []) + list(result.case_studies):
            rows = pop_trials if subject is None else result.trials[result.trials["subject"] == subject]
            if rows.groupby("subject")["session"].nunique().max() < 2:
                continue
            name = f"learning_{column}" + (f"_case_{subject}" if subject else "")
            path = fig_dir / f"{name}.png"
            drawn = ["subject", "session", "iteration", "target", "modality", column]
            parts = [frame_digest(rows[drawn]), frame_digest(pop_trials[drawn]) if subject else b""]
            jobs[name] = (parts, path, lambda c=column, p=path, s=subject: rf.plot_learning(result.trials, c, p,
                                                                                         subject=s))
    columns = list(rf.figure_files(definitions).values())
    tables = {}
    for subject in result.case_studies:
        name = f"case_study_{subject}"
        path = fig_dir / f"{name}.png"
        tables[name] = rf.case_study_table(result.summary, subject, columns)
        parts = [frame_digest(tables[name]), frame_digest(pop_summary[["subject", "modality", "target", *columns]])]
        jobs[name] = (parts, path, lambda s=subject, p=path: rf.plot_case_study(result.summary, s, columns, p))
    # a case study, a panel per metric, is the slowest
    figures = _draw_figures(jobs, cache, workers, first=tables, keep_figures=keep_figures)
    for name, table in tables.items():
        figures[name]["table"] = table
    cache.prune()
    return figures


def caption_of(info: dict) -> str:
    """The caption of a figure record."""
    return info.get("caption", "")

"""The report's figures: which are drawn, from exactly which data, and how.

:func:`report_figures` draws (through :mod:`toolkit.viz.figures` and :mod:`toolkit.viz.plots`) the
normalised hand and joint paths per target, a bar figure per metric, the learning figures (with
more than one set per subject) and a case-study figure per case-study subject. Each PNG and its
caption are kept in a :class:`FigureCache` keyed by a hash of the data the figure draws, so a
rerun on unchanged data copies them instead of drawing again; the figures still to draw are drawn
on forked worker processes when more than one is asked for.
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from toolkit.analysis.dataset import AnalysisResult
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.runtime.executor import map_tasks
from toolkit.viz import figures as rf

if TYPE_CHECKING:
    import pandas as pd

PATH_TARGETS = TARGETS
"""Targets with hand and joint path figures."""


FIGURE_VERSION = "1"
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
        (the PNG then copied to ``path``), else ``None``: draw it, then :meth:`store` it."""
        import matplotlib

        digest = hashlib.sha1(f"{FIGURE_VERSION}|{matplotlib.__version__}|{path.name}".encode())
        for part in parts:
            digest.update(part if isinstance(part, bytes) else str(part).encode())
        key = digest.hexdigest()
        self.used.add(key)
        if self.folder is not None:
            png, txt = self.folder / f"{key}.png", self.folder / f"{key}.txt"
            if png.is_file() and txt.is_file():
                shutil.copyfile(png, path)
                self.hits += 1
                return key, {"path": path, "caption": txt.read_text(encoding="utf-8"), "cached": True}
        return key, None

    def store(self, key: str, path: Path, info: dict) -> None:
        if self.folder is not None:
            shutil.copyfile(path, self.folder / f"{key}.png")
            (self.folder / f"{key}.txt").write_text(caption_of(info), encoding="utf-8")

    def prune(self) -> None:
        """Drop the entries this run did not use."""
        if self.folder is None:
            return
        for f in self.folder.iterdir():
            if f.stem not in self.used:
                f.unlink()


_PENDING: list = []
"""The figures :func:`_draw_figures` hands to forked workers: a worker finds them here, inherited
at the fork (they are closures over the analysis, not picklable)."""


def _draw_pending(i: int) -> dict:
    return _PENDING[i]()  # its Matplotlib figure comes back pickled: about 20 ms, a draw takes 0.3-1 s


def _draw_figures(jobs: dict[str, tuple], cache: FigureCache, workers: int,
                  first: Collection[str] = ()) -> dict[str, dict]:
    """``{name: (parts, path, draw)}`` -> ``{name: record}`` in the same order: each figure from
    the cache, or drawn (``draw()``, which writes ``path``), on ``workers`` forked processes when
    more than one. ``first``: names to start first, the slowest, so that no worker is left idle
    at the end while another draws one of them."""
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
        _PENDING[:] = [draw for *_, draw in todo]
        try:
            # keep=True (the default): map_tasks returns the list of results
            drawn = cast("list[dict]", map_tasks(_draw_pending, range(len(todo)), workers=workers, chunksize=1))
        finally:
            _PENDING.clear()
    else:
        drawn = [draw() for *_, draw in todo]
    for (name, key, path, _), info in zip(todo, drawn, strict=True):
        cache.store(key, path, info)
        out[name] = info
    return {name: out[name] for name in jobs}  # in the order of jobs


def _path_figures(result: AnalysisResult, fig_dir: Path) -> dict[str, tuple]:
    """Normalised hand paths and joint paths per target: the population's last 10 trials pooled."""
    from toolkit.viz.plots import draw_hand_paths, draw_joint_paths

    trials = result.trials
    mask = (trials["group"] == "population") & trials["in_last_10"]
    out = {}
    for target in PATH_TARGETS:
        rows = np.nonzero((mask & (trials["target"] == target)).to_numpy())[0]
        if rows.size == 0:
            continue
        by_mod: dict[str, list[int]] = {}
        for i in rows.tolist():
            by_mod.setdefault(trials["modality"].iat[i], []).append(i)
        by_mod = {m: by_mod[m] for m in MODALITIES if m in by_mod}
        subjects = sorted(set(trials["subject"].iloc[rows]), key=rf._natural)
        counts = ", ".join(f"{m} {len(v)}" for m, v in by_mod.items())
        caption = (f"n = {len(subjects)} subject(s) ({' '.join(subjects)}), last 10 trials per subject, modality "
                   f"and target, pooled: {counts} trials. Band: +- 1 sd across trials (ddof 1).")
        hand = {m: np.stack([result.paths[i].hand for i in v]) for m, v in by_mod.items()}
        joint = {m: np.stack([result.paths[i].joint for i in v]) for m, v in by_mod.items()}
        for kind, paths, draw, title in (
                ("hand", hand, draw_hand_paths, f"normalised hand paths, target {target}: mean +- sd"),
                ("joint", joint, draw_joint_paths, f"shoulder-elbow joint paths, target {target}")):
            name = f"{kind}_paths_{target}"
            path = fig_dir / f"{name}.png"
            parts = [caption, title, *(m.encode() + p.tobytes() for m, p in paths.items())]

            def drawn(paths=paths, draw=draw, title=title, path=path, caption=caption):
                return {"path": path, "caption": caption, "data": draw(paths, title, path, caption=caption)}

            out[name] = (parts, path, drawn)
    return out


def report_figures(result: AnalysisResult, stats: pd.DataFrame, definitions, fig_dir: Path,
                   cache: FigureCache, workers: int = 1) -> dict[str, dict]:
    """Every figure of the report (module notes) drawn into ``fig_dir`` or copied from ``cache``
    (pruned of the entries not used), on ``workers`` forked processes: ``{name: record}`` with
    the PNG's ``path``, its ``caption`` or Matplotlib ``figure``, and a case study's ``table``."""
    from toolkit.analysis.stats import population_rows

    fig_dir.mkdir(parents=True, exist_ok=True)
    jobs = _path_figures(result, fig_dir)
    pop_summary = population_rows(result.summary)
    for name, column in rf.figure_files(definitions).items():
        path = fig_dir / f"{name}.png"
        data = pop_summary[["subject", "modality", "target", "n_trials", column]].to_csv()
        tests = stats[(stats["metric"] == column) & (stats["test"] == "tukey")].to_csv()
        jobs[name] = ([data, tests], path, lambda c=column, p=path: rf.plot_metric(result.summary, c, p, stats=stats))
    pop = population_rows(result.trials)
    if not pop.empty and pop.groupby("subject")["session"].nunique().max() > 1:
        for column in rf.LEARNING_METRICS:
            name = f"learning_{column}"
            path = fig_dir / f"{name}.png"
            parts = [rf.iteration_table(pop, column).to_csv(),
                     pop[["subject", "session"]].drop_duplicates().to_csv()]
            jobs[name] = (parts, path, lambda c=column, p=path: rf.plot_learning(result.trials, c, p))
    columns = list(rf.figure_files(definitions).values())
    tables = {}
    for subject in result.case_studies:
        name = f"case_study_{subject}"
        path = fig_dir / f"{name}.png"
        tables[name] = rf.case_study_table(result.summary, subject, columns)
        parts = [tables[name].to_csv(), pop_summary[["subject", "modality", "target", *columns]].to_csv()]
        jobs[name] = (parts, path, lambda s=subject, p=path: rf.plot_case_study(result.summary, s, columns, p))
    figures = _draw_figures(jobs, cache, workers, first=tables)  # a case study: a panel per metric, 1-2 s
    for name, table in tables.items():
        figures[name]["table"] = table
    cache.prune()
    return figures


def caption_of(info: dict) -> str:
    """The caption of a figure record: its ``caption``, else the text of its figure's caption."""
    if "caption" in info:
        return info["caption"]
    fig = info.get("figure")
    if fig is not None:
        for t in fig.texts:
            if t.get_gid() == "caption":
                return t.get_text().replace("\n", " ")
    return ""


"""The paper's Results section reproduced from raw VRProEP logs: figures, a claims table with
verdicts computed from the data's statistics, ``report.md`` and an offline ``report.html``.

``build_report(dataset_root, out_dir)`` runs ``analysis.analyze`` and ``stats.glm_tests`` (``model``,
the paper's cell-means model by default; the report states it),
evaluates the claims (:mod:`toolkit.report.claims`), draws the figures
(:mod:`toolkit.report.figure_set`) and writes, as one set (a temporary folder renamed into place;
an existing ``out_dir`` is replaced only with ``force``): ``trials.csv``, ``summary.csv``,
``stats.csv``, ``subjects.csv``, ``claims.csv``, ``case_study_<S>.csv``, ``figures/*.png`` (300 dpi,
with ``.pdf`` and ``.svg`` beside each),
``report.md``, ``report.html``. The per-trial cache lives in ``out_dir/.cache`` and is carried
over when the set is replaced.
"""

from __future__ import annotations

import base64
import html
import importlib
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from toolkit.analysis import definitions as defs
from toolkit.analysis.dataset import AnalysisResult, analyze
from toolkit.errors import OutputExistsError, SynergyInputError
from toolkit.report.claims import VERDICTS, evaluate_claims, load_claims, untestable
from toolkit.report.coverage import ITERATIONS_PER_SET, SETS, missing_logs
from toolkit.report.figure_set import FigureCache, caption_of, report_figures
from toolkit.runtime.executor import forked_workers

if TYPE_CHECKING:
    import pandas as pd
# pandas, SciPy's statistics, statsmodels (toolkit.analysis.stats) and matplotlib (toolkit.viz.plots), about
# a second and a half to import, are imported where they are used: after the trials, so that the
# analysis's worker processes are forked without them (``synergy report`` imports them meanwhile).
REPORT_LIBRARIES = ("pandas", "scipy.stats", "toolkit.analysis.stats")
"""The modules the report needs after the trials, for a caller to import while the workers compute."""
FIGURE_LIBRARIES = ("toolkit.viz.plots",)
"""Matplotlib's modules: imported by :func:`build_report` while the workers compute trials (whose
figures are then drawn), not on a rerun from the cache, whose figures are copied."""


def _importing_figure_libraries(progress: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
    """``progress`` for ``analyze`` that first imports ``FIGURE_LIBRARIES`` when trials remain to
    compute (``done < total``: the workers are computing, or about to), not when every trial came
    from the cache."""
    from toolkit.runtime.executor import import_guard

    pending = list(FIGURE_LIBRARIES)

    def call(done: int, total: int) -> None:
        while pending and done < total:
            with import_guard():  # a Ctrl-C inside an extension's initialisation ends as a Ctrl-C
                importlib.import_module(pending.pop(0))
        if progress is not None:
            progress(done, total)
    return call


@dataclass
class Report:
    """What :func:`build_report` wrote and computed."""

    out_dir: Path
    result: AnalysisResult
    stats: pd.DataFrame
    claims: pd.DataFrame
    figures: dict[str, dict] = field(default_factory=dict)
    untestable: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    definitions: str | dict = defs.DEFAULT
    figure_cache_hits: int = 0
    model: str = "means"


def _md_table(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in frame.itertuples(index=False):
        cells = []
        for v in row:
            text = f"{v:.4g}" if isinstance(v, float) and math.isfinite(v) else ("" if isinstance(v, float) else str(v))
            cells.append(text.replace("|", "/").replace("\n", " "))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _sections(report: Report, dataset_root: str) -> list[tuple[str, str, object]]:
    """(kind, heading or text, payload) blocks shared by the Markdown and the HTML."""
    from toolkit.analysis.stats import describe_model

    r = report.result
    pop, cases = r.population, r.case_studies
    n_trials = int((r.trials["group"] == "population").sum())
    counts = report.claims["verdict"].value_counts()
    blocks: list[tuple[str, str, object]] = [
        ("h1", "Reproduction of the paper's Results from raw logs", None),
        ("p", f"Data set: `{dataset_root}`. Population (statistics): {len(pop)} subject(s), {' '.join(pop)}; "
              f"{n_trials} trials. Case studies (reported apart): {' '.join(cases) or 'none'}. "
              f"Definitions: **{defs.describe(report.definitions)}** (see below). "
              f"Skipped files: {len(r.skipped)}; files and folders the scan did not read: {len(r.ignored)}.", None),
        ("p", "Claims: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS)
              + f" of {len(report.claims)}. Verdicts are computed from `stats.csv` and `summary.csv` of this data "
              "set; the claims and their expected outcomes are in `toolkit/report/claims.json`.", None),
        ("p", describe_model(report.model), None),
        ("h2", "What this data set cannot test", None),
        ("ul", "", report.untestable or ["Every claim of the claims file could be evaluated on this data set; "
                                         "the paper's analysis beyond those claims is not checked."]),
        ("h2", "Missing and skipped logs", None),
        ("p", f"Each subject and modality against the protocol's {len(SETS)} sets of {ITERATIONS_PER_SET} logs "
              f"(session_{SETS[0]}..session_{SETS[-1]}, i_1..i_{ITERATIONS_PER_SET})"
              + ("." if report.missing or r.skipped or r.ignored else ": none missing, none skipped."), None),
        ("ul", "", report.missing + [f"skipped {p}: {m}" for p, m in r.skipped]
         + [f"ignored {p}: {m}" for p, m in r.ignored]),
        ("h2", "Claims", None),
        ("table", "", report.claims[["claim_id", "claim", "metric", "target", "comparison", "paper_value",
                                      "measured_value", "p_value", "verdict"]]),
        ("h2", "Definitions", None),
    ]
    chosen_sets = defs.resolve(report.definitions)
    for d in defs.SWITCHED.values():
        choice = chosen_sets[d.name]
        formula = d.paper_formula if choice == "paper" else d.scripts_formula
        source = d.paper_source if choice == "paper" else d.scripts_source
        other = "scripts" if choice == "paper" else "paper"
        blocks.append(("p", f"**{d.label}**, {choice} (`{', '.join(d.columns(choice))}`): {formula}. "
                            f"Source: {source}. The {other} reading is in "
                            f"`{', '.join(d.columns(other))}` of the tables.", None))
    blocks.append(("h2", "Figures", None))
    blocks.append(("p", "Each figure is in `figures/` as a 300-dpi PNG with vector PDF and SVG files of the same "
                        "name; the captions are here, not in the images.", None))
    own = {subject: [n for n in report.figures if n == f"case_study_{subject}" or n.endswith(f"_case_{subject}")]
           for subject in cases}
    for name, info in report.figures.items():
        if not any(name in names for names in own.values()):
            blocks.append(("figure", name, info))
    for subject in cases:
        blocks.append(("h2", f"Case study {subject}", None))
        blocks.append(("p", f"{subject}'s values per modality and target against the population's subjects "
                            f"(mean, sd, n, fraction of population subjects below {subject}); no statistics: "
                            "one subject.", None))
        for name in own[subject]:
            blocks.append(("figure", name, report.figures[name]))
        blocks.append(("table", "", report.figures[f"case_study_{subject}"]["table"]))
    return blocks


def _render(blocks, rules: Mapping[str, Callable[[str, Any], list[str]]]) -> list[str]:
    """The lines of ``blocks`` (kind, text, payload), each from its kind's rule (text, payload) ->
    lines; a list (``ul``) without items is left out."""
    out: list[str] = []
    for kind, text, payload in blocks:
        if kind != "ul" or payload:
            out += rules[kind](text, payload)
    return out


def _figure_md(name: str, info: dict) -> list[str]:
    stem = Path(info["path"]).stem
    return [f"![{name}](figures/{stem}.png)\n\n*{name}* ([PDF](figures/{stem}.pdf), [SVG](figures/{stem}.svg)): "
            f"{caption_of(info)}\n"]


def _markdown(blocks) -> str:
    return "\n".join(_render(blocks, {
        "h1": lambda text, _: [f"# {text}\n"],
        "h2": lambda text, _: [f"\n## {text}\n"],
        "p": lambda text, _: [text + "\n"],
        "ul": lambda _, items: [*(f"- {item}" for item in items), ""],
        "table": lambda _, frame: [_md_table(frame) + "\n"],
        "figure": _figure_md,
    }))


def _inline(text: str) -> str:
    """Markdown ``**bold**`` and ```code``` in a paragraph, HTML-escaped."""
    parts = html.escape(text).split("**")
    text = "".join(f"<b>{p}</b>" if k % 2 else p for k, p in enumerate(parts))
    parts = text.split("`")
    return "".join(f"<code>{p}</code>" if k % 2 else p for k, p in enumerate(parts))


def _html(blocks, fig_dir: Path) -> str:
    def figure(name: str, info: dict) -> list[str]:
        data = base64.b64encode((fig_dir / Path(info["path"]).name).read_bytes()).decode("ascii")
        return [f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
                f"<figcaption><b>{html.escape(name)}</b>: {html.escape(caption_of(info))}</figcaption></figure>"]

    body = _render(blocks, {
        "h1": lambda text, _: [f"<h1>{html.escape(text)}</h1>"],
        "h2": lambda text, _: [f"<h2>{html.escape(text)}</h2>"],
        "p": lambda text, _: [f"<p>{_inline(text)}</p>"],
        "ul": lambda _, items: ["<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in items) + "</ul>"],
        "table": lambda _, frame: [frame.to_html(index=False, na_rep="", float_format=lambda v: f"{v:.4g}",
                                                 classes="data", border=0)],
        "figure": figure,
    })
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
             "table.data{border-collapse:collapse;font-size:12px}table.data td,table.data th"
             "{border:1px solid #ccc;padding:2px 4px;vertical-align:top}img{max-width:100%}"
             "figcaption{font-size:12px;color:#333}")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>synergy report</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def build_report(dataset_root: str | Path, out_dir: str | Path, *, force: bool = False, definitions: str = defs.DEFAULT,
                 subjects: list[str] | None = None, exclude: list[str] | None = None,
                 pool_case_studies: bool = False, use_cache: bool = True, skip_bad: bool = False,
                 progress=None, workers: int | None = None, alpha: float = 0.05,
                 claims_file: str | Path | None = None, model: str = "means", keep_figures: bool = True) -> Report:
    """Analyse ``dataset_root`` and write the report set into ``out_dir`` (module notes). An existing
    ``out_dir`` is an ``OutputExistsError`` unless ``force``, checked before any work.
    ``keep_figures=False``: the figure records (``Report.figures``) leave out the drawn Matplotlib
    figures, which the forked workers would otherwise send back (the files are the same)."""
    defs.check(definitions)
    claims_data = load_claims(claims_file)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputExistsError(f"{out_dir}: exists and is not a folder")
    if out_dir.exists() and not force:
        raise OutputExistsError(f"{out_dir}: exists; pass --force to replace the report")
    parent = out_dir.parent
    created = []  # parent folders made here, removed again if the report fails
    for folder in [parent, *parent.parents]:
        if folder.exists():
            if not folder.is_dir():
                raise SynergyInputError(f"{folder}: not a folder, cannot hold the report")
            break
        created.append(folder)
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-{os.getpid()}-", dir=parent))
    try:
        cache = None
        if use_cache:
            cache = out_dir / ".cache" if (out_dir / ".cache").is_dir() else tmp / ".cache"
        result = analyze(dataset_root, skip_bad=skip_bad, cache_dir=cache, workers=workers,
                         progress=_importing_figure_libraries(progress),
                         subjects=subjects, exclude=exclude, pool_case_studies=pool_case_studies)
        from toolkit.analysis.stats import glm_tests

        forked = forked_workers(workers)  # the statistics and the figures, after the trials
        stats = glm_tests(result.trials, result.summary, alpha=alpha, definitions=definitions, workers=forked,
                          model=model)
        claims = evaluate_claims(claims_data, result, stats, definitions, alpha)
        report = Report(out_dir, result, stats, claims, definitions=definitions, model=model)
        figure_cache = FigureCache(None if cache is None else cache / "figures")
        report.figures = report_figures(result, stats, definitions, tmp / "figures", figure_cache, workers=forked,
                                        keep_figures=keep_figures)
        report.figure_cache_hits = figure_cache.hits
        report.missing = missing_logs(result)
        report.untestable = untestable(result, stats, claims, report.missing)
        tables = {"trials.csv": result.trials, "summary.csv": result.summary, "stats.csv": stats,
                  "subjects.csv": result.subjects, "claims.csv": claims}
        for subject in result.case_studies:
            tables[f"case_study_{subject}.csv"] = report.figures[f"case_study_{subject}"]["table"]
        for name, table in tables.items():
            (tmp / name).write_text(table.to_csv(index=False, float_format="%.10g"), encoding="utf-8")
        blocks = _sections(report, str(dataset_root))
        (tmp / "report.md").write_text(_markdown(blocks), encoding="utf-8")
        (tmp / "report.html").write_text(_html(blocks, tmp / "figures"), encoding="utf-8")
        if cache is not None and cache.parent == out_dir and cache.is_dir():
            shutil.move(str(cache), str(tmp / ".cache"))
        _swap(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for folder in created:
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    for info in report.figures.values():
        if "path" in info:
            info["path"] = out_dir / "figures" / Path(info["path"]).name
    return report


def _swap(tmp: Path, out_dir: Path) -> None:
    """Put the finished set ``tmp`` at ``out_dir``: one rename, after moving an old set aside."""
    old = None
    if out_dir.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
        os.rmdir(old)
        os.replace(out_dir, old)
    try:
        os.replace(tmp, out_dir)
    except BaseException:
        if old is not None:
            os.replace(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)

"""The paper's Results section reproduced from raw VRProEP logs: figures, a claims table with
verdicts computed from the data's statistics, ``report.md`` and an offline ``report.html``.

``build_report(dataset_root, out_dir)`` runs ``analysis.analyze`` and ``stats.glm_tests`` (``model``,
the paper's cell-means model by default; the report states it) and
writes, as one set (a temporary folder renamed into place; an existing ``out_dir`` is replaced
only with ``force``): ``trials.csv``, ``summary.csv``, ``stats.csv``, ``subjects.csv``,
``claims.csv``, ``case_study_<S>.csv``, ``figures/*.png``, ``report.md``, ``report.html``. The
per-trial cache lives in ``out_dir/.cache`` and is carried over when the set is replaced.

Claims (``toolkit/report/claims.json``, shipped with the package) are data: the quoted claim, its
metric (a column under the paper's definitions, mapped by ``toolkit.analysis.definitions`` under the
scripts'), targets, kind and expected direction or size. :func:`evaluate_claims` computes each
verdict from the population statistics:

- ``tukey``: every listed pair at every listed target; ``expect`` ``lower``/``higher`` (first of
  the pair lower/higher than the second, Tukey ``p < alpha``) or ``ns`` (``p >= alpha``). The
  ``p_value`` column is the deciding one (the largest for a significance claim, the smallest for
  an n.s. claim).
- ``reduction``: ``1 - mean(a) / mean(b)``, means over the population subjects of the summary
  values (the bars of the figures; for SPARC, both negative, the reduction of its magnitude),
  reproduced when within ``tolerance`` (absolute, 0.10 = 10 points) of the paper's value.
- ``lowest``: ``a`` has the lowest population mean among ``among`` at every listed target.
- ``below``: every modality's population mean is below ``threshold`` (in ``unit``) at every target.
- ``decreases``: the population median per cumulative iteration (``report_figures.iteration_table``),
  averaged over the listed modalities and the targets, has a negative Spearman correlation with the
  iteration at ``p < alpha``; needs more than one set per subject.
- ``case_lowest`` / ``case_lower``: on a case-study subject's own values (no statistics).

``not comparable`` says why: the metric could not be tested (stats note), a modality or target is
absent, a unit differs under the chosen definitions, one set only, no case-study subject.
"""

from __future__ import annotations

import base64
import hashlib
import html
import math
import os
import shutil
import tempfile
from collections.abc import Collection
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from toolkit.analysis import definitions as defs
from toolkit.analysis.dataset import AnalysisResult, analyze
from toolkit.errors import OutputExistsError, SynergyInputError
from toolkit.io import json_text
from toolkit.io.json_text import JSONLimitError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.runtime.executor import forked_workers, map_tasks
from toolkit.viz import figures as rf

if TYPE_CHECKING:
    import pandas as pd
# pandas, SciPy's statistics, statsmodels (toolkit.analysis.stats) and matplotlib (toolkit.viz.plots), about
# a second and a half to import, are imported where they are used: after the trials, so that the
# analysis's worker processes are forked without them (``synergy report`` imports them meanwhile).
REPORT_LIBRARIES = ("pandas", "scipy.stats", "toolkit.analysis.stats", "toolkit.viz.plots")
"""The modules the report needs after the trials, for a caller to import while the workers compute."""

CLAIM_COLUMNS = ("claim_id", "claim", "metric", "target", "comparison", "paper_value", "measured_value",
                 "p_value", "verdict", "reason")
"""Schema of ``claims.csv``."""
VERDICTS = ("reproduced", "not reproduced", "not comparable")
KINDS = ("tukey", "reduction", "lowest", "below", "decreases", "case_lowest", "case_lower")
PATH_TARGETS = TARGETS
"""Targets with hand and joint path figures."""


def load_claims(path: str | Path | None = None) -> list[dict]:
    """The claims shipped with the package (``toolkit/report/claims.json``), or those of ``path``
    (same format); each is checked for the fields its kind needs."""
    try:
        if path is None:
            text = resources.files("toolkit").joinpath("report/claims.json").read_text(encoding="utf-8")
            name = "toolkit/report/claims.json"
        else:
            text, name = Path(path).read_text(encoding="utf-8"), str(path)
        claims = json_text.loads(text)["claims"]
    except JSONLimitError as exc:
        raise SynergyInputError(f"{name}: {exc}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SynergyInputError(f"{path or 'toolkit/report/claims.json'}: cannot read the claims ({exc})") from None
    for c in claims:
        if not isinstance(c, dict) or c.get("kind") not in KINDS:
            raise SynergyInputError(f"{name}: claim {c!r}: kind must be one of {', '.join(KINDS)}")
        need = {"tukey": ("pairs", "expect"), "reduction": ("a", "b", "value", "tolerance"),
                "lowest": ("a", "among"), "below": ("threshold", "unit"), "decreases": ("modalities",),
                "case_lowest": ("a", "among"), "case_lower": ("pairs",)}[c["kind"]]
        missing = [k for k in ("claim_id", "claim", "metric", "targets", "paper_value", *need) if k not in c]
        if missing:
            raise SynergyInputError(f"{name}: claim {c.get('claim_id', '?')}: missing field(s) {', '.join(missing)}")
        bad = [t for t in c["targets"] if t not in TARGETS]
        if bad:
            raise SynergyInputError(f"{name}: claim {c['claim_id']}: target(s) {bad} not in {TARGETS}")
    return claims


# --- claim evaluation ---------------------------------------------------------------------

def _verdict(ok: bool) -> str:
    return "reproduced" if ok else "not reproduced"


def _index_stats(stats: pd.DataFrame) -> dict:
    """(metric, target) -> {"none": note or None, (group1, group2): (statistic, p, transform)}."""
    out: dict = {}
    for r in stats.itertuples(index=False):
        entry = out.setdefault((r.metric, r.target), {"none": None})
        if r.test == "none":
            entry["none"] = r.note
        elif r.test == "tukey":
            entry[(r.group1, r.group2)] = (float(r.statistic), float(r.p_value), r.transform)
    return out


def _tukey_row(stats: dict, column: str, target: str, a: str, b: str):
    entry = stats.get((column, target))
    if entry is None:
        return None, f"{column} at {target}: no statistics (no population data)"
    if entry["none"] is not None:
        return None, f"{column} at {target} not tested: {entry['none']}"
    if (b, a) in entry:
        diff, p, transform = entry[(b, a)]  # statistic = a minus b
    elif (a, b) in entry:
        diff, p, transform = entry[(a, b)]
        diff = -diff
    else:
        return None, f"no {a}-{b} comparison of {column} at {target} (a modality or the target is absent)"
    return (diff, p, transform), None


def _pop_means(summary: pd.DataFrame, column: str, target: str) -> dict[str, float]:
    rows = summary[(summary["target"] == target)].dropna(subset=[column])
    return rows.groupby("modality")[column].mean().to_dict()


def _evaluate(claim: dict, result: AnalysisResult, stats: dict, definitions: str,
              alpha: float) -> dict:
    from scipy.stats import spearmanr

    from toolkit.analysis.stats import population_rows

    column = defs.column_for(claim["metric"], definitions)
    kind = claim["kind"]
    out = {"claim_id": claim["claim_id"], "claim": claim["claim"], "metric": column,
           "target": " ".join(claim["targets"]), "paper_value": claim["paper_value"], "measured_value": "",
           "p_value": math.nan, "verdict": "not comparable", "reason": ""}
    pop_summary = population_rows(result.summary)
    if kind == "tukey":
        word = {"lower": "<", "higher": ">", "ns": "n.s. vs"}[claim["expect"]]
        out["comparison"] = "; ".join(f"{a} {word} {b}" for a, b in claim["pairs"]) + f" (Tukey, alpha {alpha})"
        measured, ps, oks = [], [], []
        for target in claim["targets"]:
            for a, b in claim["pairs"]:
                got, why = _tukey_row(stats, column, target, a, b)
                if got is None:
                    out["reason"] = why
                    return out
                diff, p, transform = got
                ps.append(p)
                sig = p < alpha
                if claim["expect"] == "ns":
                    oks.append(not sig)
                else:
                    oks.append(sig and (diff < 0 if claim["expect"] == "lower" else diff > 0))
                shown = f"{a}/{b} = {math.exp(diff):.3g}" if transform == "log" else f"{a}-{b} = {diff:.3g}"
                measured.append(f"{target}: {shown}, p = {p:.3g}")
        out["measured_value"] = "; ".join(measured)
        out["p_value"] = min(ps) if claim["expect"] == "ns" else max(ps)
        out["verdict"] = _verdict(all(oks))
        return out
    if kind == "reduction":
        a, b = claim["a"], claim["b"]
        out["comparison"] = (f"1 - mean({', '.join(a)}) / mean({b}) = {claim['value']:.0%} +- "
                             f"{claim['tolerance']:.0%} (population means)")
        (target,) = claim["targets"]
        means = _pop_means(pop_summary, column, target)
        missing = [m for m in [*a, b] if m not in means]
        if missing:
            out["reason"] = f"no population values of {column} at {target} for {', '.join(missing)}"
            return out
        value = 1.0 - float(np.mean([means[m] for m in a])) / means[b]
        out["measured_value"] = f"{value:.1%}"
        if len(a) == 1:
            got, _ = _tukey_row(stats, column, target, a[0], b)
            if got is not None:
                out["p_value"] = got[1]
        out["verdict"] = _verdict(abs(value - claim["value"]) <= claim["tolerance"])
        return out
    if kind == "lowest":
        out["comparison"] = f"{claim['a']} lowest among {', '.join(claim['among'])} (population means)"
        measured, oks = [], []
        for target in claim["targets"]:
            means = _pop_means(pop_summary, column, target)
            missing = [m for m in claim["among"] if m not in means]
            if missing:
                out["reason"] = f"no population values of {column} at {target} for {', '.join(missing)}"
                return out
            lowest = min(claim["among"], key=lambda m: means[m])
            oks.append(lowest == claim["a"])
            measured.append(f"{target}: lowest {lowest} ({means[lowest]:.3g})")
        out["measured_value"] = "; ".join(measured)
        out["verdict"] = _verdict(all(oks))
        return out
    if kind == "below":
        out["comparison"] = f"every modality's population mean < {claim['threshold']} {claim['unit']}"
        unit = rf.COLUMN_LABELS.get(column, ("", "", ""))[1]
        if unit != claim["unit"]:
            out["reason"] = (f"{column} is in {unit or 'other units'} under the definitions "
                             f"{defs.describe(definitions)}, the claim in {claim['unit']}")
            return out
        worst = -math.inf
        where = ""
        for target in claim["targets"]:
            for m, v in _pop_means(pop_summary, column, target).items():
                if v > worst:
                    worst, where = v, f"{m} at {target}"
        if not math.isfinite(worst):
            out["reason"] = f"no population values of {column}"
            return out
        out["measured_value"] = f"largest mean {worst:.3g} {unit} ({where})"
        out["verdict"] = _verdict(worst < claim["threshold"])
        return out
    if kind == "decreases":
        out["comparison"] = (f"Spearman correlation of the population median with the iteration < 0, p < {alpha} "
                             f"({', '.join(claim['modalities'])}, mean over targets)")
        pop = population_rows(result.trials)
        if pop.groupby("subject")["session"].nunique().max() < 2:
            out["reason"] = "one set per subject: learning over sets cannot be tested"
            return out
        table = rf.iteration_table(pop, column)
        table = table[table["modality"].isin(claim["modalities"]) & table["target"].isin(claim["targets"])]
        curve = table.groupby("iteration")["value"].mean()
        if len(curve) < 3:
            out["reason"] = f"fewer than 3 iterations of {column}"
            return out
        rho, p = spearmanr(curve.index.to_numpy(), curve.to_numpy())
        out["measured_value"] = (f"rho = {rho:.3g} over iterations {curve.index.min()}-{curve.index.max()}; "
                                 f"first {curve.iloc[:10].mean():.3g}, last {curve.iloc[-10:].mean():.3g}")
        out["p_value"] = float(p)
        out["verdict"] = _verdict(bool(rho < 0 and p < alpha))
        return out
    # case-study kinds
    cases = result.case_studies
    if kind == "case_lowest":
        out["comparison"] = f"case study: {claim['a']} lowest among {', '.join(claim['among'])}"
    else:
        out["comparison"] = "case study: " + "; ".join(f"{a} < {b}" for a, b in claim["pairs"])
    if not cases:
        out["reason"] = "no case-study subject (userInfo type 0) in the data set"
        return out
    measured, oks = [], []
    for subject in cases:
        own = result.summary[result.summary["subject"] == subject]
        for target in claim["targets"]:
            values = own[own["target"] == target].set_index("modality")[column].dropna().to_dict()
            if kind == "case_lowest":
                missing = [m for m in claim["among"] if m not in values]
                if missing:
                    out["reason"] = f"{subject} has no {column} at {target} for {', '.join(missing)}"
                    return out
                lowest = min(claim["among"], key=lambda m: values[m])
                oks.append(lowest == claim["a"])
                measured.append(f"{subject} {target}: lowest {lowest}")
            else:
                for a, b in claim["pairs"]:
                    if a not in values or b not in values:
                        out["reason"] = f"{subject} has no {column} at {target} for {a} or {b}"
                        return out
                    oks.append(values[a] < values[b])
                    measured.append(f"{subject} {target}: {a} {values[a]:.3g} vs {b} {values[b]:.3g}")
    out["measured_value"] = "; ".join(measured)
    out["verdict"] = _verdict(all(oks))
    return out


def evaluate_claims(claims: list[dict], result: AnalysisResult, stats: pd.DataFrame, definitions: str = "paper",
                    alpha: float = 0.05) -> pd.DataFrame:
    """One row per claim (``CLAIM_COLUMNS``), verdicts from ``result`` and ``stats`` (module notes)."""
    defs.check(definitions)
    by_test = _index_stats(stats)
    rows = [_evaluate(c, result, by_test, definitions, alpha) for c in claims]
    import pandas as pd

    return pd.DataFrame(rows, columns=list(CLAIM_COLUMNS))


# --- what could not be tested -------------------------------------------------------------

def untestable(result: AnalysisResult, stats: pd.DataFrame, claims: pd.DataFrame) -> list[str]:
    """Plain sentences: every part of the paper's analysis this data set cannot test, and why."""
    from toolkit.analysis.stats import population_rows

    out = []
    pop = population_rows(result.trials)
    subjects = result.population
    if not subjects:
        return ["The population is empty: every selected subject is a case study, so no statistics and no "
                "population claims (--pool-case-studies counts them in the population)."] + [
                f"Claim {r.claim_id} not comparable: {r.reason}." for r in
                claims[claims["verdict"] == "not comparable"].itertuples()]
    if len(subjects) < 2:
        out.append(f"The population has {len(subjects)} subject(s) ({' '.join(subjects)}): no subject factor "
                   "(the cell-means model needs two; --model trials fits one-way models), no spread across "
                   "subjects, and the per-subject path metrics (variability, difference) have one value per cell, "
                   "so they cannot be tested.")
    for m in MODALITIES:
        if m not in set(pop["modality"]):
            out.append(f"Modality {m} is absent from the population's trials: comparisons with it cannot be made.")
    for t in TARGETS:
        if t not in set(pop["target"]):
            out.append(f"Target {t} is absent from the population's trials.")
    if pop.empty or pop.groupby("subject")["session"].nunique().max() < 2:
        out.append("Every subject has one set: learning over sets (the paper's iteration figures) cannot be tested.")
    if not result.case_studies:
        out.append("No case-study subject (userInfo type 0): the case-study section and its claims cannot be tested.")
    none = stats[stats["test"] == "none"]
    for (metric, note), rows in none.groupby(["metric", "note"]):
        out.append(f"{metric} not tested at {', '.join(rows['target'])}: {note}.")
    for r in claims[claims["verdict"] == "not comparable"].itertuples():
        out.append(f"Claim {r.claim_id} not comparable: {r.reason}.")
    return out


# --- writing ------------------------------------------------------------------------------

@dataclass
class Report:
    """What :func:`build_report` wrote and computed."""

    out_dir: Path
    result: AnalysisResult
    stats: pd.DataFrame
    claims: pd.DataFrame
    figures: dict[str, dict] = field(default_factory=dict)
    untestable: list[str] = field(default_factory=list)
    definitions: str | dict = "paper"
    figure_cache_hits: int = 0
    model: str = "means"


FIGURE_VERSION = "1"
"""Bumped whenever a figure's drawing changes: invalidates the figure cache."""


class _FigureCache:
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
            (self.folder / f"{key}.txt").write_text(_caption_of(info), encoding="utf-8")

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


def _draw_figures(jobs: dict[str, tuple], cache: _FigureCache, workers: int,
                  first: Collection[str] = ()) -> dict[str, dict]:
    """``{name: (parts, path, draw)}`` -> ``{name: record}`` in the same order: each figure from
    the cache, or drawn (``draw()``, which writes ``path``), on ``workers`` forked processes when
    more than one. ``first``: names to start first, the slowest, so that no worker is left idle
    at the end while another draws one of them."""
    out, todo = {}, []
    for name, (parts, path, draw) in jobs.items():
        key, out[name] = cache.lookup(parts, path)
        if out[name] is None:
            todo.append((name, key, path, draw))
    todo.sort(key=lambda job: job[0] not in first)  # stable: the rest keep their order
    if workers > 1 and len(todo) > 1:
        _PENDING[:] = [draw for *_, draw in todo]
        try:
            drawn = map_tasks(_draw_pending, range(len(todo)), workers=workers, chunksize=1)
        finally:
            _PENDING.clear()
    else:
        drawn = [draw() for *_, draw in todo]
    for (name, key, path, _), info in zip(todo, drawn, strict=True):
        cache.store(key, path, info)
        out[name] = info
    return out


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
        for i in rows:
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


def _figures(result: AnalysisResult, stats: pd.DataFrame, definitions, fig_dir: Path,
             cache: _FigureCache, workers: int = 1) -> dict[str, dict]:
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


def _caption_of(info: dict) -> str:
    if "caption" in info:
        return info["caption"]
    fig = info.get("figure")
    if fig is not None:
        for t in fig.texts:
            if t.get_gid() == "caption":
                return t.get_text().replace("\n", " ")
    return ""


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
        ("ul", "", [f"skipped {p}: {m}" for p, m in r.skipped] + [f"ignored {p}: {m}" for p, m in r.ignored]),
        ("h2", "What this data set cannot test", None),
        ("ul", "", report.untestable or ["Nothing: every claim and figure could be evaluated."]),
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
    for name, info in report.figures.items():
        if name.startswith("case_study_"):
            continue
        blocks.append(("figure", name, info))
    for subject in cases:
        blocks.append(("h2", f"Case study {subject}", None))
        blocks.append(("p", f"{subject}'s values per modality and target against the population's subjects "
                            f"(mean, sd, n, fraction of population subjects below {subject}); no statistics: "
                            "one subject.", None))
        info = report.figures[f"case_study_{subject}"]
        blocks.append(("figure", f"case_study_{subject}", info))
        blocks.append(("table", "", info["table"]))
    return blocks


def _markdown(blocks) -> str:
    out = []
    for kind, text, payload in blocks:
        if kind == "h1":
            out.append(f"# {text}\n")
        elif kind == "h2":
            out.append(f"\n## {text}\n")
        elif kind == "p":
            out.append(text + "\n")
        elif kind == "ul" and payload:
            out += [f"- {item}" for item in payload] + [""]
        elif kind == "table":
            out.append(_md_table(payload) + "\n")
        elif kind == "figure":
            out.append(f"![{text}](figures/{Path(payload['path']).name})\n\n*{text}*: {_caption_of(payload)}\n")
    return "\n".join(out)


def _inline(text: str) -> str:
    """Markdown ``**bold**`` and ```code``` in a paragraph, HTML-escaped."""
    parts = html.escape(text).split("**")
    text = "".join(f"<b>{p}</b>" if k % 2 else p for k, p in enumerate(parts))
    parts = text.split("`")
    return "".join(f"<code>{p}</code>" if k % 2 else p for k, p in enumerate(parts))


def _html(blocks, fig_dir: Path) -> str:
    body = []
    for kind, text, payload in blocks:
        if kind == "h1":
            body.append(f"<h1>{html.escape(text)}</h1>")
        elif kind == "h2":
            body.append(f"<h2>{html.escape(text)}</h2>")
        elif kind == "p":
            body.append(f"<p>{_inline(text)}</p>")
        elif kind == "ul" and payload:
            body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in payload) + "</ul>")
        elif kind == "table":
            body.append(payload.to_html(index=False, na_rep="", float_format=lambda v: f"{v:.4g}",
                                        classes="data", border=0))
        elif kind == "figure":
            data = base64.b64encode((fig_dir / Path(payload["path"]).name).read_bytes()).decode("ascii")
            body.append(f'<figure><img alt="{html.escape(text)}" src="data:image/png;base64,{data}">'
                        f"<figcaption><b>{html.escape(text)}</b>: {html.escape(_caption_of(payload))}"
                        "</figcaption></figure>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
             "table.data{border-collapse:collapse;font-size:12px}table.data td,table.data th"
             "{border:1px solid #ccc;padding:2px 4px;vertical-align:top}img{max-width:100%}"
             "figcaption{font-size:12px;color:#333}")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>synergy report</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def build_report(dataset_root: str | Path, out_dir: str | Path, *, force: bool = False, definitions: str = "paper",
                 subjects: list[str] | None = None, exclude: list[str] | None = None,
                 pool_case_studies: bool = False, use_cache: bool = True, skip_bad: bool = False,
                 progress=None, workers: int | None = None, alpha: float = 0.05,
                 claims_file: str | Path | None = None, model: str = "means") -> Report:
    """Analyse ``dataset_root`` and write the report set into ``out_dir`` (module notes). An existing
    ``out_dir`` is an ``OutputExistsError`` unless ``force``, checked before any work."""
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
        result = analyze(dataset_root, skip_bad=skip_bad, cache_dir=cache, progress=progress, workers=workers,
                         subjects=subjects, exclude=exclude, pool_case_studies=pool_case_studies)
        from toolkit.analysis.stats import glm_tests

        forked = forked_workers(workers)  # the statistics and the figures, after the trials
        stats = glm_tests(result.trials, result.summary, alpha=alpha, definitions=definitions, workers=forked,
                          model=model)
        claims = evaluate_claims(claims_data, result, stats, definitions, alpha)
        report = Report(out_dir, result, stats, claims, definitions=definitions, model=model)
        figure_cache = _FigureCache(None if cache is None else cache / "figures")
        report.figures = _figures(result, stats, definitions, tmp / "figures", figure_cache, workers=forked)
        report.figure_cache_hits = figure_cache.hits
        report.untestable = untestable(result, stats, claims)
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

"""The paper's claims and their verdicts on a data set.

Claims (``toolkit/report/claims.json``, shipped with the package; :func:`load_claims`) are data:
the quoted claim, its metric (a column under the paper's definitions, mapped by
``toolkit.analysis.definitions`` under the scripts'), targets, kind and expected direction or size.
:func:`evaluate_claims` computes each verdict from the population statistics:

- ``tukey``: every listed pair at every listed target; ``expect`` ``lower``/``higher`` (first of
  the pair lower/higher than the second, Tukey ``p < alpha``) or ``ns`` (``p >= alpha``). The
  ``p_value`` column is the deciding one (the largest for a significance claim, the smallest for
  an n.s. claim).
- ``reduction``: ``1 - mean(a) / mean(b)``, means over the population subjects of the summary
  values (for SPARC, both negative, the reduction of its magnitude); with ``baseline`` the
  reduction of what exceeds it, ``1 - (mean(a) - mean(base)) / (mean(b) - mean(base))`` (the
  paper's trunk percentages: the compensation above AB). Reproduced when within ``tolerance``
  (absolute, 0.10 = 10 points) of the paper's value.
- ``lowest``: ``a`` has the lowest population mean among ``among`` at every listed target; with
  ``pooled`` (a sentence that names no target) the lowest of the means averaged over the targets.
- ``below``: every modality's population mean is below ``threshold`` (in ``unit``) at every target.
- ``decreases``: the population median per cumulative iteration (``toolkit.viz.figures.iteration_table``),
  averaged over the listed modalities and the targets, has a negative Spearman correlation with the
  iteration at ``p < alpha``; needs more than one set per subject.
- ``slope``: the authors' learning regression (``toolkit.viz.figures.first_set_slopes``, their
  ``time_table.csv``/``hdiff_table.csv``) per modality and target over the first set; ``expect``
  ``negative``: every population slope < 0; with ``group`` ``case``: no case-study slope with
  ``p < alpha``. Needs every subject's first set.
- ``joint_range``: the shoulder and elbow ranges of each subject's mean joint path; ``a`` widest
  in both (population means), or with ``group`` ``case`` the case-study subject's total range
  below the population's in every modality of ``among``.
- ``case_lowest`` / ``case_lower``: on a case-study subject's own values (no statistics).

A claim with an ``untestable`` reason is ``not comparable`` on every data set (terminal error: the
logs hold no target positions). Otherwise ``not comparable`` says why: the metric could not be
tested (stats note), a modality or target is absent, a unit differs under the chosen definitions,
one set only, a first set absent, no case-study subject.
:func:`untestable` says, in sentences, everything the data set cannot test.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.analysis import definitions as defs
from toolkit.analysis.dataset import AnalysisResult
from toolkit.analysis.tables import SUMMARY_COLUMNS, TRIAL_COLUMNS
from toolkit.errors import SynergyInputError
from toolkit.io import json_text
from toolkit.io.json_text import JSONLimitError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.viz import figures as rf

if TYPE_CHECKING:
    import pandas as pd

CLAIM_COLUMNS = ("claim_id", "claim", "metric", "target", "comparison", "paper_value", "measured_value",
                 "p_value", "verdict", "reason")
"""Schema of ``claims.csv``."""
VERDICTS = ("reproduced", "not reproduced", "not comparable")
KINDS = ("tukey", "reduction", "lowest", "below", "decreases", "slope", "joint_range", "case_lowest", "case_lower")


def load_claims(path: str | Path | None = None) -> list[dict]:
    """The claims shipped with the package (``toolkit/report/claims.json``), or those of ``path``
    (same format); each is checked for the fields its kind needs."""
    try:
        if path is None:
            text = resources.files("toolkit").joinpath("report/claims.json").read_text(encoding="utf-8")
            name = "toolkit/report/claims.json"
        else:
            text, name = Path(path).read_text(encoding="utf-8"), str(path)
        data: Any = json_text.loads(text)  # a JSON value: anything but an object is the TypeError below
        claims = data["claims"]
    except JSONLimitError as exc:
        raise SynergyInputError(f"{name}: {exc}") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SynergyInputError(f"{path or 'toolkit/report/claims.json'}: cannot read the claims ({exc})") from None
    if not isinstance(claims, list):
        raise SynergyInputError(f"{name}: claims: expected a list of claims, got {type(claims).__name__}")
    for c in claims:
        if not isinstance(c, dict) or not isinstance(c.get("kind"), str) or c.get("kind") not in KINDS:
            raise SynergyInputError(f"{name}: claim {c!r}: kind must be one of {', '.join(KINDS)}")
        need = {"tukey": ("pairs", "expect"), "reduction": ("a", "b", "value", "tolerance"),
                "lowest": ("a", "among"), "below": ("threshold", "unit"), "decreases": ("modalities",),
                "slope": ("modalities", "expect"), "joint_range": ("a", "among"),
                "case_lowest": ("a", "among"), "case_lower": ("pairs",)}[c["kind"]]
        missing = [k for k in ("claim_id", "claim", "metric", "targets", "paper_value", *need) if k not in c]
        if missing:
            raise SynergyInputError(f"{name}: claim {c.get('claim_id', '?')}: missing field(s) {', '.join(missing)}")
        problem = _claim_problem(c)
        if problem is not None:
            raise SynergyInputError(f"{name}: claim {c['claim_id']}: {problem}")
    return claims


EXPECT = ("lower", "higher", "ns")
"""Accepted ``expect`` of a ``tukey`` claim."""


SLOPE_EXPECT = ("negative", "no_change")
"""A ``slope`` claim's ``expect``: every population slope < 0, or no slope of a case study differs from 0."""
GROUPS = ("population", "case")
"""A claim's optional ``group``: whose trials it reads, the population (default) or the case study."""
DERIVED_METRICS = {"joint_range": "joint_range_deg"}
"""Metrics a claim kind computes itself rather than reads from a table: the range of the mean
joint paths (deg) of a ``joint_range`` claim."""


def _claim_problem(c: dict) -> str | None:
    """What is wrong with the values of claim ``c`` (its fields present), as ``"field: value;
    accepted"``, or None: every value is checked before any analysis runs."""
    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    def modality_list(field: str, v, non_empty: bool = True) -> str | None:
        if not isinstance(v, list) or (non_empty and not v) or not all(m in MODALITIES for m in v):
            return f"{field}: {v!r}; accepted: a non-empty list of {', '.join(MODALITIES)}"
        return None

    def pair_list(field: str, v) -> str | None:
        if not isinstance(v, list) or not v or not all(
                isinstance(p, list) and len(p) == 2 and all(m in MODALITIES for m in p) and p[0] != p[1] for p in v):
            return (f"{field}: {v!r}; accepted: a non-empty list of pairs [A, B] of two different modalities "
                    f"({', '.join(MODALITIES)})")
        return None

    for field in ("claim_id", "claim", "metric"):
        if not isinstance(c[field], str) or not c[field]:
            return f"{field}: {c[field]!r}; accepted: a non-empty string"
    known = set(TRIAL_COLUMNS) | set(SUMMARY_COLUMNS)
    derived = DERIVED_METRICS.get(str(c.get("kind")))
    if c["metric"] not in known and c["metric"] != derived:
        also = f" (nor {derived!r}, which a {c.get('kind')} claim computes)" if derived else ""
        return f"metric: {c['metric']!r} is not a column of the trials or summary table{also}"
    targets = c["targets"]
    if not isinstance(targets, list) or not targets:
        return f"targets: {targets!r}; accepted: a non-empty list of {', '.join(TARGETS)}"
    bad = [t for t in targets if not isinstance(t, str) or t not in TARGETS]
    if bad:
        return f"target(s) {bad} not in {TARGETS}"
    if "group" in c and c["group"] not in GROUPS:
        return f"group: {c['group']!r}; accepted: {', '.join(GROUPS)}"
    kind = c["kind"]
    if kind in ("tukey", "case_lower"):
        problem = pair_list("pairs", c["pairs"])
        if problem is None and kind == "tukey" and c["expect"] not in EXPECT:
            problem = f"expect: {c['expect']!r}; accepted: {', '.join(EXPECT)}"
        return problem
    if kind == "reduction":
        problem = modality_list("a", c["a"])
        if problem is not None:
            return problem
        if c["b"] not in MODALITIES:
            return f"b: {c['b']!r}; accepted: one of {', '.join(MODALITIES)}"
        if "baseline" in c and (c["baseline"] not in MODALITIES or c["baseline"] in (*c["a"], c["b"])):
            return f"baseline: {c['baseline']!r}; accepted: one of {', '.join(MODALITIES)}, not a or b"
        for field in ("value", "tolerance"):
            if not number(c[field]) or (field == "tolerance" and c[field] < 0):
                return (f"{field}: {c[field]!r}; accepted: a number (a fraction: 0.2 for 20 %)"
                        + (" >= 0" if field == "tolerance" else ""))
        if len(targets) != 1:
            return f"targets: {targets!r}; a reduction claim is about one target"
        return None
    if kind == "slope":
        if c["expect"] not in SLOPE_EXPECT:
            return f"expect: {c['expect']!r}; accepted: {', '.join(SLOPE_EXPECT)}"
        return modality_list("modalities", c["modalities"])
    if kind in ("lowest", "case_lowest", "joint_range"):
        problem = modality_list("among", c["among"])
        if problem is None and c["a"] not in c["among"]:
            problem = f"a: {c['a']!r}; accepted: one of among ({', '.join(c['among'])})"
        return problem
    if kind == "below":
        if not number(c["threshold"]):
            return f"threshold: {c['threshold']!r}; accepted: a number (in unit)"
        if not isinstance(c["unit"], str):
            return f"unit: {c['unit']!r}; accepted: a string"
        return None
    return modality_list("modalities", c["modalities"])  # decreases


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


class _PopMeans:
    """The population's mean of a summary column per modality at a target, ``means(column,
    target)``: each column grouped once for all the claims that read it."""

    def __init__(self, summary: pd.DataFrame):
        from toolkit.analysis.stats import population_rows

        self.summary = population_rows(summary)
        self._by_column: dict[str, dict[str, dict[str, float]]] = {}

    def __call__(self, column: str, target: str) -> dict[str, float]:
        if column not in self._by_column:
            rows = self.summary.dropna(subset=[column])
            grouped = rows.groupby(["target", "modality"])[column].mean()
            self._by_column[column] = {}
            for (t, m), v in grouped.items():
                self._by_column[column].setdefault(t, {})[m] = float(v)
        return dict(self._by_column[column].get(target, {}))


def _evaluate(claim: dict, result: AnalysisResult, stats: dict, definitions: str,
              alpha: float, pop_means: _PopMeans) -> dict:
    from scipy.stats import spearmanr

    from toolkit.analysis.stats import population_rows

    column = defs.column_for(claim["metric"], definitions)
    kind = claim["kind"]
    out = {"claim_id": claim["claim_id"], "claim": claim["claim"], "metric": column,
           "target": " ".join(claim["targets"]), "paper_value": claim["paper_value"], "measured_value": "",
           "p_value": math.nan, "verdict": "not comparable", "reason": ""}
    if claim.get("untestable"):
        out["comparison"] = "cannot be tested from the logs"
        out["reason"] = claim["untestable"]
        return out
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
        return _reduction(claim, out, pop_means(column, claim["targets"][0]), stats, column)
    if kind == "lowest":
        if claim.get("pooled"):
            out["comparison"] = (f"{claim['a']} lowest among {', '.join(claim['among'])} (population means, "
                                 f"averaged over {', '.join(claim['targets'])})")
            per_target = [pop_means(column, t) for t in claim["targets"]]
            pooled = {m: float(np.mean([v[m] for v in per_target])) for m in claim["among"]
                      if all(m in v for v in per_target)}
            cells: Iterable = [(" ".join(claim["targets"]), pooled,
                                f"no population values of {column} at every target")]
        else:
            out["comparison"] = f"{claim['a']} lowest among {', '.join(claim['among'])} (population means)"
            cells = ((target, pop_means(column, target), f"no population values of {column} at {target}")
                     for target in claim["targets"])
        return _lowest(claim, cells, out, with_value=True)
    if kind == "slope":
        return _slope(claim, result, column, out, alpha)
    if kind == "joint_range":
        return _joint_range(claim, result, out)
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
            for m, v in pop_means(column, target).items():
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
    if kind == "case_lowest":
        out["comparison"] = f"case study: {claim['a']} lowest among {', '.join(claim['among'])}"
    else:
        out["comparison"] = "case study: " + "; ".join(f"{a} < {b}" for a, b in claim["pairs"])
    if not result.case_studies:
        out["reason"] = "no case-study subject (userInfo type 0) in the data set"
        return out
    if kind == "case_lowest":
        return _lowest(claim, _case_cells(result, column, claim["targets"]), out, with_value=False)
    measured, oks = [], []
    for where, values, absent in _case_cells(result, column, claim["targets"]):
        for a, b in claim["pairs"]:
            if a not in values or b not in values:
                out["reason"] = f"{absent} for {a} or {b}"
                return out
            oks.append(values[a] < values[b])
            measured.append(f"{where}: {a} {values[a]:.3g} vs {b} {values[b]:.3g}")
    out["measured_value"] = "; ".join(measured)
    out["verdict"] = _verdict(all(oks))
    return out


def _reduction(claim: dict, out: dict, means: dict[str, float], stats: dict, column: str) -> dict:
    """``reduction``: ``1 - mean(a) / mean(b)``, or with ``baseline`` the reduction of what exceeds
    the baseline, ``1 - (mean(a) - mean(base)) / (mean(b) - mean(base))`` (the compensation above
    able-bodied the paper's trunk percentages measure)."""
    a, b, base = claim["a"], claim["b"], claim.get("baseline")
    what = f"mean({', '.join(a)})"
    formula = f"1 - ({what} - mean({base})) / (mean({b}) - mean({base}))" if base else f"1 - {what} / mean({b})"
    out["comparison"] = f"{formula} = {claim['value']:.0%} +- {claim['tolerance']:.0%} (population means)"
    (target,) = claim["targets"]
    missing = [m for m in [*a, b, *([base] if base else [])] if m not in means]
    if missing:
        out["reason"] = f"no population values of {column} at {target} for {', '.join(missing)}"
        return out
    floor = means[base] if base else 0.0
    if means[b] == floor:
        out["reason"] = f"mean({b}) equals mean({base}) of {column} at {target}: no compensation to reduce"
        return out
    value = 1.0 - (float(np.mean([means[m] for m in a])) - floor) / (means[b] - floor)
    out["measured_value"] = f"{value:.1%}"
    if len(a) == 1:
        got, _ = _tukey_row(stats, column, target, a[0], b)
        if got is not None:
            out["p_value"] = got[1]
    out["verdict"] = _verdict(abs(value - claim["value"]) <= claim["tolerance"])
    return out


def _slope(claim: dict, result: AnalysisResult, column: str, out: dict, alpha: float) -> dict:
    """``slope``: the linear regression over the first set's iterations (``rf.first_set_slopes``,
    as the authors' ``time_table.csv``/``hdiff_table.csv``) per modality and target; ``expect``
    ``negative`` (population: every slope < 0) or ``no_change`` (a case-study subject: no slope with
    p < alpha)."""
    case = claim.get("group") == "case"
    subjects = result.case_studies if case else result.population
    out["comparison"] = ("case study: no first-set slope with p < alpha" if case else
                         "every first-set slope of the population mean < 0") + f" ({', '.join(claim['modalities'])})"
    if not subjects:
        out["reason"] = "no case-study subject (userInfo type 0) in the data set" if case else "no population"
        return out
    parts, lacking = [], []
    for who in subjects if case else [subjects]:
        group = [who] if case else who
        fits, absent = rf.first_set_slopes(result.trials[result.trials["subject"].isin(group)], column)
        parts.append(fits.assign(subject=who if case else ""))
        lacking += absent
    import pandas as pd

    fits = pd.concat(parts, ignore_index=True)
    fits = fits[fits["modality"].isin(claim["modalities"]) & fits["target"].isin(claim["targets"])]
    out["measured_value"] = "; ".join(
        f"{r.subject + ' ' if case else ''}{r.modality} {r.target}: {r.slope:.3g}/iteration (p {r.p_value:.2g})"
        for r in fits.itertuples())
    if lacking:
        out["reason"] = (f"the first set (the protocol's session_1) is absent for {' '.join(lacking)}: the slopes "
                         "need every subject's first set" + ("; shown on the others" if len(fits) else ""))
        return out
    need = len(claim["modalities"]) * len(claim["targets"]) * (len(subjects) if case else 1)
    if len(fits) < need:
        out["reason"] = f"{need - len(fits)} modality x target cell(s) without a first set of {column}"
        return out
    if case:
        out["p_value"] = float(fits["p_value"].min())
        out["verdict"] = _verdict(bool((fits["p_value"] >= alpha).all()))
    else:
        out["p_value"] = float(fits["p_value"].max())
        out["verdict"] = _verdict(bool((fits["slope"] < 0).all()))
    return out


def _joint_range(claim: dict, result: AnalysisResult, out: dict) -> dict:
    """``joint_range``: the shoulder and elbow ranges (deg) of each subject's mean joint path over
    its last 10 trials; population: ``a`` has the widest population mean of both among ``among``;
    ``group`` ``case``: the case-study subject's total range (shoulder + elbow) is below the
    population mean in every modality of ``among``."""
    case = claim.get("group") == "case"
    ranges = {key: np.ptp(np.degrees(joint), axis=0) for key, (_, joint) in result.mean_paths.items()}
    pop = set(result.population)
    measured, oks = [], []
    for target in claim["targets"]:
        mean: dict[str, np.ndarray] = {}
        for m in claim["among"]:
            got = [r for (s, mm, t), r in ranges.items() if s in pop and mm == m and t == target]
            if not got:
                out["reason"] = f"no population joint paths of {m} at {target}"
                return out
            mean[m] = np.mean(got, axis=0)
        if not case:
            for k, angle in enumerate(("shoulder", "elbow")):
                widest = max(claim["among"], key=lambda m: float(mean[m][k]))
                oks.append(widest == claim["a"])
                measured.append(f"{target} {angle}: widest {widest} ({mean[widest][k]:.0f} deg)")
            continue
        if not result.case_studies:
            out["reason"] = "no case-study subject (userInfo type 0) in the data set"
            return out
        for subject in result.case_studies:
            for m in claim["among"]:
                if (subject, m, target) not in ranges:
                    out["reason"] = f"{subject} has no {m} joint paths at {target}"
                    return out
                own = float(ranges[(subject, m, target)].sum())
                oks.append(own < float(mean[m].sum()))
                measured.append(f"{subject} {m} {target}: {own:.0f} vs population {float(mean[m].sum()):.0f} deg")
    out["comparison"] = (f"case study: shoulder + elbow range below the population mean ({', '.join(claim['among'])})"
                         if case else f"{claim['a']} widest shoulder and elbow range among {', '.join(claim['among'])}"
                         " (population mean of each subject's mean joint path)")
    out["measured_value"] = "; ".join(measured)
    out["verdict"] = _verdict(all(oks))
    return out


def _case_cells(result: AnalysisResult, column: str,
                targets: list[str]) -> Iterable[tuple[str, dict[str, float], str]]:
    """(where, a case-study subject's values of ``column`` by modality, what is absent if one is
    missing) per case-study subject and target."""
    for subject in result.case_studies:
        own = result.summary[result.summary["subject"] == subject]
        for target in targets:
            values = own[own["target"] == target].set_index("modality")[column].dropna().to_dict()
            yield f"{subject} {target}", values, f"{subject} has no {column} at {target}"


def _lowest(claim: dict, cells: Iterable[tuple[str, dict[str, float], str]], out: dict, with_value: bool) -> dict:
    """``lowest`` and ``case_lowest``: ``claim["a"]`` has the lowest value among ``claim["among"]``
    in every cell (where, values by modality, what is absent if one is missing); ``with_value``:
    the measured value shows the lowest value too."""
    measured, oks = [], []
    for where, values, absent in cells:
        missing = [m for m in claim["among"] if m not in values]
        if missing:
            out["reason"] = f"{absent} for {', '.join(missing)}"
            return out
        lowest = min(claim["among"], key=lambda m: values[m])
        oks.append(lowest == claim["a"])
        measured.append(f"{where}: lowest {lowest}" + (f" ({values[lowest]:.3g})" if with_value else ""))
    out["measured_value"] = "; ".join(measured)
    out["verdict"] = _verdict(all(oks))
    return out


def evaluate_claims(claims: list[dict], result: AnalysisResult, stats: pd.DataFrame, definitions: str = defs.DEFAULT,
                    alpha: float = 0.05) -> pd.DataFrame:
    """One row per claim (``CLAIM_COLUMNS``), verdicts from ``result`` and ``stats`` (module notes)."""
    defs.check(definitions)
    by_test = _index_stats(stats)
    pop_means = _PopMeans(result.summary)
    rows = [_evaluate(c, result, by_test, definitions, alpha, pop_means) for c in claims]
    import pandas as pd

    return pd.DataFrame(rows, columns=list(CLAIM_COLUMNS))


# --- what could not be tested -------------------------------------------------------------

def untestable(result: AnalysisResult, stats: pd.DataFrame, claims: pd.DataFrame,
               missing: Sequence[str] = ()) -> list[str]:
    """Plain sentences: every part of the paper's analysis this data set cannot test, and why;
    ``missing``: the gaps in the logs (``toolkit.report.coverage.missing_logs``), counted here."""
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
    if missing:
        out.append(f"Logs of the protocol's sequence are absent ({len(missing)} line(s) under Missing and skipped "
                   "logs): every statistic and figure uses the logs present, and the claims that need an absent set "
                   "say so.")
    return out


"""The paper's statistics: per target and metric, a general linear model with subject and
modality as factors, a two-way ANOVA and Tukey-adjusted pairwise comparisons of modalities.

What is computed, exactly:

- Data: per-trial metrics from the last 10 trials of each subject x modality x target
  (``in_last_10``); per-group metrics (path variability, path difference) from the summary, one
  value per subject x modality x target.
- Transform: natural log of every metric except smoothness (``hand_sparc``, ``joint_sparc`` and
  their scripts' forms)
  and shoulder (acromion) displacement, as the paper did. A metric with a value <= 0 where a log
  is needed is not tested (note).
- Model (``model``, ``MODELS``): OLS ``y ~ C(modality) + C(subject)`` (main effects, no
  interaction, as a two-factor GLM).

  * ``"means"`` (default, the paper's): fitted on each subject's cell mean, the mean over the
    subject's trials of that modality and target of the (transformed) value, so each subject
    counts once per modality: residual df (modalities - 1) x (subjects - 1) in a full layout. It
    needs at least 2 subjects (else not testable, ``note``).
  * ``"trials"`` (not the paper's): fitted on every trial, so each subject counts once per trial
    and the residual df (and the significance) grow with the trials. With one subject the
    subject factor has one level and is dropped: the model is ``y ~ C(modality)`` (one-way),
    said in the ``note`` and ``model`` columns.

  A fit with (numerically) zero residual variance, where F and the Tukey p-values are undefined,
  is reported as not testable with that reason instead of an infinite F.
- ANOVA: Type II sums of squares (``statsmodels.stats.anova.anova_lm(typ=2)``); one row per term.
- Pairwise comparisons: Tukey-Kramer on the model's adjusted (least-squares) modality means:
  each difference of modality coefficients, its standard error from the fitted covariance
  (statsmodels), ``q = |diff| / se * sqrt(2)`` and ``p = P(Q_{k, df_resid} > q)`` from scipy's
  studentized range, with ``k`` modalities and the model's residual degrees of freedom (what
  Minitab's GLM comparisons do). Significant when ``p < alpha`` (0.05). Differences are on the
  transformed scale (log ratios for logged metrics).
- Subjects: rows whose ``group`` is ``population`` (``analysis``: the able-bodied subjects by
  default; case studies are reported apart). The ``subjects`` column lists the subjects of each test.
- Definitions: ``definitions="scripts"`` (default) or ``"paper"`` picks, for the five switched
  metrics of ``toolkit.analysis.definitions``, which column is tested (``stat_metrics``); the ``metric``
  column names the column used.
- Exports: ``pairs_table`` (``pairs.csv``: one row per tested metric, target and pair, the
  authors' metric names ``AUTHORS_NAMES`` where the metric is one of theirs) and
  ``anova_table`` (the ANOVA rows and the reasons of what was not testable). ``table_tests`` runs
  the same tests on any long tables (``subject, modality, target, <metric>``), e.g. the authors'
  published ones (``toolkit.analysis.paper_tables``).
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from scipy.special import gammaln, ndtr
from scipy.stats import chi
from statsmodels.stats.anova import anova_lm
from threadpoolctl import threadpool_limits

from toolkit.analysis import definitions as defs
from toolkit.errors import SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial_files import natural_key
from toolkit.runtime.executor import check_workers, map_tasks

STAT_METRICS: dict[str, tuple[str, bool]] = {
    "completion_time_s": ("trials", True),
    "release_time_s": ("trials", True),
    "terminal_error_m": ("trials", True),
    "hand_sparc": ("trials", False),
    "joint_sparc": ("trials", False),
    "c7_displacement_m": ("trials", True),
    "acromion_displacement_m": ("trials", False),
    "hand_path_variability": ("summary", True),
    "joint_path_variability_rad": ("summary", True),
    "hand_path_difference": ("summary", True),
    "joint_path_difference_rad": ("summary", True),
}
"""Metric -> (table it comes from, log-transformed?), paper definitions (``stat_metrics``)."""
SCRIPTS_METRICS: dict[str, tuple[str, bool]] = {
    "acromion_minus_c7_m": ("trials", False),  # shoulder displacement: not logged, can be negative
    "terminal_error_norm": ("trials", True),
    "hand_path_variability_xy": ("summary", True),
    "joint_path_variability_xy_rad": ("summary", True),
    "hand_path_difference_iter": ("trials", True),  # one value per iteration, as the scripts
    "hand_sparc_scripts": ("trials", False),
    "joint_sparc_scripts": ("trials", False),
}
"""The scripts' variants of the switched metrics (``toolkit.analysis.definitions``)."""
VERSUS_AB = ("hand_path_difference", "joint_path_difference_rad", "hand_path_difference_iter")
"""Metrics defined against AB: AB rows are not applicable and left out of their tests."""

STATS_COLUMNS = (
    "target", "metric", "transform", "test", "term", "group1", "group2", "df", "statistic",
    "p_value", "significant", "n_obs", "n_subjects", "model", "note", "subjects",
)
"""Schema of ``stats.csv``: ``test`` is ``anova`` (``term`` = modality/subject/Residual,
``statistic`` = F) or ``tukey`` (``group1``/``group2``, ``statistic`` = adjusted mean of group2
minus group1, transformed scale), or ``none`` when the metric could not be tested (``note``)."""


MODELS: dict[str, str] = {
    "means": "the paper's model: per target and metric, the general linear model y ~ subject + modality "
             "(additive) on each subject's cell mean (the mean of the log where the metric is logged: every "
             "metric but smoothness and shoulder displacement), a two-way ANOVA and Tukey-adjusted pairwise "
             "comparisons of the modalities with that model's residual degrees of freedom",
    "trials": "not the paper's model: the same y ~ subject + modality fitted on every one of the last 10 trials, "
              "so each subject counts once per trial and the residual degrees of freedom, and with them the "
              "significance, are inflated",
}
"""``model`` choices of the statistics -> what they fit, in one sentence (``describe_model``)."""
AUTHORS_NAMES: dict[str, str] = {
    "completion_time_s": "time", "c7_displacement_m": "d_c7", "acromion_displacement_m": "d_sh",
    "hand_sparc": "s_h", "joint_sparc": "s_j", "hand_path_variability": "v_h",
    "joint_path_variability_rad": "v_j", "hand_path_difference": "h_diff",
}
"""Paper-definition column -> the metric's name in the authors' tables (``StatsAnalysis/`` of
``Rigaro/TaskSpaceSynergyData2019``); a switched metric's scripts column takes the same name."""
PAIRS_COLUMNS = ("metric", "target", "a", "b", "estimate", "p_adj", "significant")
"""Schema of ``pairs.csv``: ``estimate`` = adjusted mean of ``b`` minus ``a`` on the transformed
scale (a log ratio for a logged metric), ``p_adj`` its Tukey-adjusted p-value, ``target`` spelt as
in the authors' tables (``Close``...)."""
ANOVA_COLUMNS = ("metric", "target", "term", "df", "F", "p_value", "n_obs", "n_subjects", "model", "note")
"""Schema of ``anova_table``: the ANOVA rows; a metric and target that could not be tested has one
row with an empty ``term`` and the reason in ``note``."""


def check_model(model: str) -> str:
    """``model`` if it is one of ``MODELS``, else ``SynergyInputError``."""
    if model not in MODELS:
        raise SynergyInputError(f"model: {model!r} is not one of {', '.join(MODELS)}")
    return model


def describe_model(model: str) -> str:
    """One sentence saying which model the statistics fitted."""
    return f"Statistics (model {check_model(model)}): {MODELS[model]}."


def stat_metrics(definitions: str = defs.DEFAULT) -> dict[str, tuple[str, bool]]:
    """``STAT_METRICS`` with each switched metric replaced by its column under ``definitions``,
    in the same order."""
    every = STAT_METRICS | SCRIPTS_METRICS
    return {defs.column_for(m, definitions): every[defs.column_for(m, definitions)] for m in STAT_METRICS}


def _row(**kw) -> dict:
    return {c: kw.get(c, math.nan if c in ("df", "statistic", "p_value") else "") for c in STATS_COLUMNS}


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(128)


def studentized_range_sf(q, k: int, df: float) -> np.ndarray:
    """``P(Q_{k, df} > q)`` for the studentized range of ``k`` means with ``df`` degrees of freedom,
    vectorised over ``q``: the double integral over the chi-distributed scale ``s`` and the range
    of ``k`` standard normals, by 128 x 128-point Gauss-Legendre quadrature (``s`` between its
    1e-15 and 1 - 1e-15 quantiles, the normal variable over [-8.5, 8.5]), the upper tail formed
    directly so small p-values keep their precision. The same quantity as
    ``scipy.stats.studentized_range.sf``, to an absolute 1e-11 (a test checks), about 100 times
    faster: scipy integrates each value on its own (17 ms), which dominated the statistics."""
    q = np.atleast_1d(np.asarray(q, dtype=np.float64))
    z = 8.5 * _GL_NODES
    wz = 8.5 * _GL_WEIGHTS
    lo, hi = chi.ppf([1e-15, 1 - 1e-15], df) / math.sqrt(df)
    s = 0.5 * (hi - lo) * _GL_NODES + 0.5 * (hi + lo)
    ws = 0.5 * (hi - lo) * _GL_WEIGHTS
    log_f = (0.5 * df * math.log(df) - gammaln(0.5 * df) - (0.5 * df - 1) * math.log(2)
             + (df - 1) * np.log(s) - 0.5 * df * s * s)
    phi_z = ndtr(z)
    lower = ndtr(z[None, None, :] - q[:, None, None] * s[None, :, None])  # P(Z < z - w)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.minimum(np.where(phi_z > 0, lower / phi_z, 1.0), 1.0)
        # Phi(z)^(k-1) - (Phi(z) - Phi(z - w))^(k-1), without cancellation.
        tail = phi_z ** (k - 1) * -np.expm1((k - 1) * np.log1p(-frac))
    density_z = np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
    p_range = k * np.einsum("abz,z->ab", np.nan_to_num(tail), density_z * wz)  # P(range > q s)
    out = np.einsum("ab,b->a", p_range, np.exp(log_f) * ws)
    return np.clip(np.where(np.isinf(q), 0.0, out), 0.0, 1.0)


def tukey_glm(fit, modalities: list[str], alpha: float = 0.05) -> list[dict]:
    """Tukey-Kramer comparisons of the levels of ``C(modality)`` in a fitted statsmodels OLS
    formula model (treatment coding, first level = reference): adjusted mean differences, their
    standard errors from ``fit.cov_params()``, studentized-range p-values with the model's
    residual df."""
    params = fit.params
    cov = fit.cov_params()
    names = list(params.index)
    k = len(modalities)
    df = float(fit.df_resid)

    def contrast(level: str) -> np.ndarray:
        c = np.zeros(len(names))
        if level != modalities[0]:
            c[names.index(f"C(modality)[T.{level}]")] = 1.0
        return c

    pairs, diffs, qs = [], [], []
    for a, b in itertools.combinations(modalities, 2):
        c = contrast(b) - contrast(a)
        diff = float(c @ params.to_numpy())
        se = float(np.sqrt(c @ cov.to_numpy() @ c))
        pairs.append((a, b))
        diffs.append(diff)
        qs.append(abs(diff) / se * math.sqrt(2.0) if se > 0 else math.inf)
    ps: np.ndarray | list[float] = studentized_range_sf(qs, k, df) if pairs else []
    return [{"group1": a, "group2": b, "statistic": d, "p_value": float(p), "significant": bool(p < alpha), "df": df}
            for (a, b), d, p in zip(pairs, diffs, ps, strict=True)]


def _test_one(data: pd.DataFrame, metric: str, log: bool, target: str, alpha: float,
              model: str = "means") -> list[dict]:
    base: dict[str, object] = {"target": target, "metric": metric, "transform": "log" if log else "none"}
    if metric in VERSUS_AB:
        data = data[data["modality"] != "AB"]
    d = data[["subject", "modality", metric]].dropna()
    dropped = len(data) - len(d)
    note = [f"{dropped} missing value(s) left out"] if dropped else []
    modalities = [m for m in MODALITIES if m in set(d["modality"])]
    subjects = sorted(set(d["subject"]), key=natural_key)
    base.update(n_obs=len(d), n_subjects=len(subjects), subjects=" ".join(subjects))
    if len(modalities) < 2:
        return [_row(**base, test="none", note="; ".join(note + ["fewer than 2 modalities"]))]
    y = d[metric].to_numpy(dtype=float)
    if log:
        if (y <= 0).any():
            return [_row(**base, test="none", note="; ".join(note + ["values <= 0: cannot log-transform"]))]
        y = np.log(y)
    frame = pd.DataFrame({"y": y, "modality": pd.Categorical(d["modality"], categories=modalities),
                          "subject": d["subject"].astype(str).to_numpy()})
    use_subject = len(subjects) > 1
    formula = "y ~ C(modality) + C(subject)" if use_subject else "y ~ C(modality)"
    if model == "means":
        formula = "cell means: y ~ C(modality) + C(subject)"
        if not use_subject:
            note.append("one subject: the model on cell means needs at least 2 subjects; not testable")
            return [_row(**base, test="none", model=formula, note="; ".join(note))]
        frame = frame.groupby(["subject", "modality"], observed=True, as_index=False)["y"].mean()
        base["n_obs"] = len(frame)
    elif not use_subject:
        note.append("one subject: subject factor dropped (one-way model)")
    n_params = len(modalities) + (len(subjects) - 1 if use_subject else 0)
    if len(frame) - n_params < 1:
        note.append("no residual degrees of freedom (one value per cell): not testable")
        return [_row(**base, test="none", model=formula, note="; ".join(note))]
    base.update(model=formula)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fit = smf.ols(formula.removeprefix("cell means: "), data=frame).fit()
        # Zero residual variance to rounding: F and the Tukey p-values are undefined, not huge.
        if not fit.ssr > 1e-20 * float(frame["y"] @ frame["y"]):
            note.append("zero residual variance (the model fits every value exactly): F and Tukey p-values "
                        "undefined; not testable")
            return [_row(**base, test="none", note="; ".join(note))]
        table = anova_lm(fit, typ=2)
    base.update(note="; ".join(note))
    rows = []
    for term, rec in table.iterrows():
        name = {"C(modality)": "modality", "C(subject)": "subject"}.get(str(term), str(term))
        f_value = float(rec["F"]) if "F" in rec and pd.notna(rec["F"]) else math.nan
        p_value = float(rec["PR(>F)"]) if pd.notna(rec.get("PR(>F)")) else math.nan
        rows.append(_row(**base, test="anova", term=name, df=float(rec["df"]), statistic=f_value,
                         p_value=p_value, significant=bool(p_value < alpha) if math.isfinite(p_value) else ""))
    rows += [_row(**base, test="tukey", term="modality", **r) for r in tukey_glm(fit, modalities, alpha)]
    return rows


def population_rows(table: pd.DataFrame) -> pd.DataFrame:
    """Rows of the population (``group == "population"``); all rows of a table without ``group``."""
    return table[table["group"] == "population"] if "group" in table else table


def glm_tests(trials: pd.DataFrame, summary: pd.DataFrame, alpha: float = 0.05,
              metrics: dict[str, tuple[str, bool]] | None = None, definitions: str = defs.DEFAULT,
              workers: int = 1, model: str = "means") -> pd.DataFrame:
    """The paper's tests for every target and metric (``stat_metrics(definitions)`` by default) on
    the population rows of the tables of ``analysis.analyze``, fitting ``model`` (``MODELS``);
    returns a table with ``STATS_COLUMNS`` (see the module notes). ``workers`` > 1: the targets are
    tested in that many local processes (the same table, row for row)."""
    _check_alpha(alpha)
    metrics = stat_metrics(definitions) if metrics is None else metrics
    trials, summary = population_rows(trials), population_rows(summary)
    tables = {"trials": trials[trials["in_last_10"]] if "in_last_10" in trials else trials,
              "summary": summary}
    for source, metric in ((s, m) for m, (s, _) in metrics.items()):
        if metric not in tables[source]:
            raise SynergyInputError(f"metric: {metric!r} is not a column of the {source} table")
    return table_tests({metric: (tables[source], log) for metric, (source, log) in metrics.items()},
                       alpha=alpha, workers=workers, model=model)


def table_tests(tables: dict[str, tuple[pd.DataFrame, bool]], alpha: float = 0.05, workers: int = 1,
                model: str = "means") -> pd.DataFrame:
    """The tests of ``glm_tests`` on ``tables``: metric -> (a table with the columns ``subject,
    modality, target, <metric>``, log-transform?), every target of ``TARGETS`` found in it."""
    _check_alpha(alpha)
    check_model(model)
    workers = check_workers(workers)
    # One task per target, each with only its rows and columns (cheap to send to a process).
    tasks = []
    for target in TARGETS:
        cases = []
        for metric, (table, log) in tables.items():
            data = table.loc[table["target"] == target, ["subject", "modality", metric]]
            if not data.empty:
                cases.append((data, metric, log))
        tasks.append((target, cases, alpha, model))
    rows = [row for part in map_tasks(_tests_of_target, tasks, workers=workers, chunksize=1) for row in part]
    return pd.DataFrame(rows, columns=list(STATS_COLUMNS))


def _check_alpha(alpha) -> None:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not (0 < alpha < 1):
        raise SynergyInputError(f"alpha: expected a significance level in (0, 1), got {alpha!r}")


def _tests_of_target(task: tuple) -> list[dict]:
    target, cases, alpha, model = task
    rows = []
    # One BLAS thread: the fits are small, and BLAS threads contending for 2 cores made the
    # statistics of the published set 6 times slower.
    with threadpool_limits(limits=1, user_api="blas"):
        for data, metric, log in cases:
            rows += _test_one(data, metric, log, target, alpha, model)
    return rows


def authors_name(column: str) -> str:
    """The authors' name of a metric column (``AUTHORS_NAMES``; a switched metric's scripts column
    by its paper column); ``column`` itself for the metrics the authors' tables do not have."""
    for d in defs.SWITCHED.values():
        if column in d.scripts_columns:
            column = d.paper_columns[d.scripts_columns.index(column)]
    return AUTHORS_NAMES.get(column, column)


def pairs_table(stats: pd.DataFrame) -> pd.DataFrame:
    """``pairs.csv`` (``PAIRS_COLUMNS``) from a table of ``glm_tests`` or ``table_tests``: its Tukey
    rows. A metric and target that could not be tested has no rows (``anova_table`` says why)."""
    tukey = stats[stats["test"] == "tukey"]
    return pd.DataFrame({
        "metric": [authors_name(m) for m in tukey["metric"]],
        "target": [str(t).capitalize() for t in tukey["target"]],
        "a": tukey["group1"].to_numpy(), "b": tukey["group2"].to_numpy(),
        "estimate": tukey["statistic"].to_numpy(dtype=float), "p_adj": tukey["p_value"].to_numpy(dtype=float),
        "significant": tukey["significant"].astype(bool).to_numpy(),
    }, columns=list(PAIRS_COLUMNS))


def anova_table(stats: pd.DataFrame) -> pd.DataFrame:
    """The ANOVA rows of a table of ``glm_tests`` or ``table_tests`` (``ANOVA_COLUMNS``), and one row
    per metric and target that could not be tested, with the reason."""
    rows = stats[stats["test"].isin(["anova", "none"])]
    return pd.DataFrame({
        "metric": [authors_name(m) for m in rows["metric"]],
        "target": [str(t).capitalize() for t in rows["target"]],
        "term": rows["term"].to_numpy(), "df": rows["df"].to_numpy(dtype=float),
        "F": rows["statistic"].to_numpy(dtype=float), "p_value": rows["p_value"].to_numpy(dtype=float),
        "n_obs": rows["n_obs"].to_numpy(), "n_subjects": rows["n_subjects"].to_numpy(),
        "model": rows["model"].to_numpy(), "note": rows["note"].to_numpy(),
    }, columns=list(ANOVA_COLUMNS))

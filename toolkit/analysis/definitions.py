"""Two readings of five of the paper's metrics: the paper's text, and the authors' published
analysis scripts (folder ``Scripts/`` and ``StatsAnalysis/GenerateTables.m`` of
``Rigaro/TaskSpaceSynergyData2019``), whose output is the authors' tables.

Every per-trial table carries both variants as separate columns (so nothing is recomputed when
the switch changes); ``definitions="scripts"`` (the default, :data:`DEFAULT`: the authors' tables,
from which the paper's figures and statistics were made) or ``"paper"`` (the paper's text)
chooses which column *is* the metric in the statistics, the figures and the claims. The other
metrics (completion time, release time, C7 displacement, joint path difference) have one
definition.

=====================  ==========================================  ==============================================
metric                 paper (column)                              scripts (column)
=====================  ==========================================  ==============================================
shoulder displacement  |SH(t_end) - SH(t_0)|, m                    |SH(t_end) - SH(t_0)| - |C7(t_end) - C7(t_0)|, m
                       (``acromion_displacement_m``)               (``acromion_minus_c7_m``)
smoothness             SPARC of the 3-D hand speed; of |(dq_s/dt,  SPARC of the speed of the planar hand path (in
                       dq_e/dt)| (``hand_sparc``, ``joint_sparc``)  the target's frame); of |(aDotUA, qDotE)|, the
                                                                   logged rates
                                                                   (``hand_sparc_scripts``, ``joint_sparc_scripts``)
path variability       mean_n sqrt(sum_d var_k x_kd(n)) (RMS        hypot(mean_n sd_x(n), mean_n sd_y(n)) of the
                       distance from the mean path, all coords)    raw-length paths padded with their last sample
                                                                   (``*_path_variability_xy``)
path difference        sum_n |mean AB(n) - mean PC(n)| of the      per iteration k of the last 10: sum_n |x_AB,k -
                       mean paths (``hand_path_difference``)       x_PC,k| over the PC trial's raw samples (their
                                                                   norm(sum_x, sum_y) is |sum_x| in MATLAB)
                                                                   (``hand_path_difference_iter``)
terminal error         |p(t_f) - p_d|, m (``terminal_error_m``)    |p(t_f) - p_d| / |p_d - p(0)| in the sagittal
                                                                   plane: normalised units (``terminal_error_norm``)
=====================  ==========================================  ==============================================

``p_d`` is the target estimate of ``analysis`` (targets are not logged): the median end point of
the subject's last 10 AB trials at that target. The scripts' paths are the raw logged samples
(no resampling): the hand path of ``trial_metrics.scripts_hand_path``, the joint path ``gS``,
``qE`` of ``trial_metrics.scripts_joint_angles``.

What the published scripts leave open, and how it was settled against the authors' tables
(S1-S9, per trial; docs/analysis.md has the numbers): the planar hand path comes from
``NormalizePaths``, which is not published. Their tables are reproduced to their five digits by
``metrics.target_frame_path``: the reach from its start, turned towards the protocol's target
placed by the subject's arm length and height (``metrics.scripts_target``), the first coordinate
divided by the target's distance, the second in metres. With that path the hand path variability,
the per-iteration path difference (of the first coordinate alone: ``norm(sum_x, sum_y)`` of two
scalars is ``|sum_x|`` in MATLAB) and the hand smoothness (forward differences of the path over the
log's time step) are exact. The tables' joint smoothness (``CalculateSmoothnessPerIteration``, not
published) is not: of the inputs tried, the logged rates agree best (differenced angles and the
coordinates that ``CalculateIndividualSmoothness.m`` passes agree worse). The joint path
variability reproduces the tables to 1e-5.
"""

from __future__ import annotations

from dataclasses import dataclass

from toolkit.errors import SynergyInputError

DEFINITION_SETS = ("paper", "scripts")
DEFAULT = "scripts"
"""The definitions a metric takes when none is named: the scripts', whose tables the paper's
figures and statistics were made from (they reproduce those tables on S1-S9: docs/analysis.md)."""
"""The two readings; ``definitions`` arguments take one of them, or per-metric choices (``resolve``)."""


@dataclass(frozen=True)
class Definition:
    """One switchable metric: its column and formula under each reading, and where each comes from."""

    name: str
    label: str
    paper_columns: tuple[str, ...]
    scripts_columns: tuple[str, ...]
    paper_formula: str
    scripts_formula: str
    paper_source: str
    scripts_source: str

    def columns(self, choice: str) -> tuple[str, ...]:
        """The columns under ``choice`` (``"paper"`` or ``"scripts"``)."""
        if choice not in DEFINITION_SETS:
            raise SynergyInputError(f"definitions: {choice!r} is not one of {', '.join(DEFINITION_SETS)}")
        return self.paper_columns if choice == "paper" else self.scripts_columns


SWITCHED: dict[str, Definition] = {d.name: d for d in (
    Definition(
        "smoothness", "hand and joint smoothness (SPARC)",
        ("hand_sparc", "joint_sparc"), ("hand_sparc_scripts", "joint_sparc_scripts"),
        "SPARC of the 3-D hand speed and of the joint speed |(dq_s/dt, dq_e/dt)| over the whole log",
        "SPARC of the speed (forward differences) of the planar hand path in the target's frame "
        "(metrics.target_frame_path), and of |(aDotUA, qDotE)|, the logged shoulder and elbow rates "
        "(AB: gDotE - gDotUA)",
        "paper, Data Gathering and Analysis: spectral arc length of the hand and joint speed profiles",
        "StatsAnalysis/GenerateTables.m: S_Hand_new_pi, S_qSE_new_pi of CalculateSmoothnessPerIteration (not "
        "published); inputs settled against the tables",
    ),
    Definition(
        "shoulder_displacement", "shoulder (acromion) displacement",
        ("acromion_displacement_m",), ("acromion_minus_c7_m",),
        "|SH(t_end) - SH(t_0)| (m): distance between the initial and final acromion tracker positions",
        "|SH(t_end) - SH(t_0)| - |C7(t_end) - C7(t_0)| (m): acromion travel minus C7 travel",
        "paper, Data Gathering and Analysis: 'Euclidean distance between initial and final positions of the "
        "C7 and shoulder sensors'",
        "Scripts/Process/CalculateStatisticalData.m: d_SH = norm(endPos - startPos) - d_UB",
    ),
    Definition(
        "path_variability", "path variability",
        ("hand_path_variability", "joint_path_variability_rad"),
        ("hand_path_variability_xy", "joint_path_variability_xy_rad"),
        "mean over samples of sqrt(sum over coordinates of the variance across iterations): the RMS "
        "distance of the last 10 paths from their mean path, all coordinates",
        "hypot(mean over samples of sd_x, mean over samples of sd_y): the standard deviations across the "
        "last 10 iterations, raw samples padded with each path's last, of the planar hand path (hand) or of "
        "gS and qE (joint)",
        "paper, Data Gathering and Analysis: 'the mean over time of the standard deviation' of the "
        "normalised paths",
        "StatsAnalysis/GenerateTables.m: norm([mean(xData_std_Hand_new), mean(yData_std_Hand_new)])",
    ),
    Definition(
        "path_difference", "hand path difference from AB",
        ("hand_path_difference",), ("hand_path_difference_iter",),
        "sum over samples of |mean AB path - mean prosthetic path| (eq. handDiff), on the mean paths of "
        "the last 10 trials",
        "per iteration k of the last 10: sum_n |x_AB,k - x_PC,k| over the prosthetic trial's raw samples of "
        "the planar hand path (the AB path padded with its last; the script's norm(sum_x, sum_y) of two "
        "scalars is |sum_x| in MATLAB), the prosthetic trial against the AB trial of the same rank in the "
        "same set; the summary is their mean",
        "paper, eq. (handDiff)",
        "Scripts/Process/CalculateDifferencePerIteration.m: handPathDiffTotalNorm",
    ),
    Definition(
        "terminal_error", "terminal error",
        ("terminal_error_m",), ("terminal_error_norm",),
        "|p(t_f) - p_d| (m), p_d the target estimate",
        "|p(t_f) - p_d| / |p_d - p(0)| in the sagittal plane (log -x forward, y up): the distance of the "
        "normalised end point from (1, 0), dimensionless",
        "paper, Data Gathering and Analysis: delta = ||p(t_f) - p_d||",
        "Scripts/Process/CalculateAccuracy.m: norm([|x_new(end) - 1|, |y_new(end) - 0|])",
    ),
)}
"""The five metrics whose definition the switch changes, by name."""


def resolve(definitions) -> dict[str, str]:
    """Switched metric name -> ``"paper"`` or ``"scripts"``. ``definitions`` is ``"paper"``,
    ``"scripts"``, a mapping, or a comma-separated spec ``"name=scripts,..."`` (optionally led by a
    default: ``"paper,terminal_error=scripts"``); names not given take the default (:data:`DEFAULT`)."""
    if isinstance(definitions, dict):
        items, default = list(definitions.items()), DEFAULT
    elif isinstance(definitions, str):
        parts = [p.strip() for p in definitions.split(",")]
        if not all(parts):  # "" or "scripts," is a mistake, not the paper's defaults
            raise SynergyInputError(f"definitions: {definitions!r} has an empty item; accepted: paper, scripts or "
                                    "NAME=paper|scripts, comma-separated")
        default = DEFAULT
        if parts and "=" not in parts[0]:
            default = parts.pop(0)
        items = []
        for part in parts:
            if "=" not in part:
                raise SynergyInputError(f"definitions: {part!r} in {definitions!r} is not NAME=paper|scripts")
            name, _, value = part.partition("=")
            items.append((name.strip(), value.strip()))
    else:
        raise SynergyInputError(f"definitions: expected 'paper', 'scripts' or NAME=VALUE pairs, got {definitions!r}")
    if default not in DEFINITION_SETS:
        raise SynergyInputError(f"definitions: {default!r} is not one of {', '.join(DEFINITION_SETS)}")
    out = dict.fromkeys(SWITCHED, default)
    for name, value in items:
        if name not in SWITCHED:
            raise SynergyInputError(f"definitions: unknown metric {name!r}; accepted {', '.join(SWITCHED)}")
        if value not in DEFINITION_SETS:
            raise SynergyInputError(f"definitions: {name}={value!r}; accepted {', '.join(DEFINITION_SETS)}")
        out[name] = value
    return out


def check(definitions) -> dict[str, str]:
    """``resolve(definitions)``: raises ``SynergyInputError`` on anything else."""
    return resolve(definitions)


def describe(definitions) -> str:
    """``paper``, ``scripts``, or e.g. ``paper, terminal_error=scripts``."""
    chosen = resolve(definitions)
    values = set(chosen.values())
    if len(values) == 1:
        return values.pop()
    return "paper, " + ", ".join(f"{k}=scripts" for k, v in chosen.items() if v == "scripts")


def column_for(column: str, definitions) -> str:
    """The column that stands for the paper-definition ``column`` under ``definitions``
    (``column`` itself when it has one definition)."""
    chosen = resolve(definitions)
    for d in SWITCHED.values():
        if column in d.paper_columns:
            return d.columns(chosen[d.name])[d.paper_columns.index(column)]
    return column


def switched_by(column: str) -> str | None:
    """Name of the switched metric a column belongs to (either variant), or ``None``."""
    for d in SWITCHED.values():
        if column in d.paper_columns or column in d.scripts_columns:
            return d.name
    return None

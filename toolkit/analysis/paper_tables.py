"""Analysis tables in the authors' format (``StatsAnalysis/*_table_cat.csv`` of the data set
``Rigaro/TaskSpaceSynergyData2019``), read and checked for ``synergy stats``, and written from an
analysis (``paper_tables``) so that the authors' notebook and ``synergy stats`` run on them.

A table is a CSV file with the header ``sub_num, case_nm, target, <metric>``: ``sub_num`` the
subject number (a positive integer; subject ``S<n>``), ``case_nm`` the modality (AB, EP, TS,
JS), ``target`` Close, Mid, Far or High (any case), and one metric column named as the authors
name it (``stats.AUTHORS_NAMES``: time, d_c7, d_sh, s_h, s_j, v_h, v_j, h_diff), whose name says
whether the statistics log it. Either every cell (subject x modality x target) has one row (a
per-cell metric: path variability) or every cell has at least two (one row per trial).

Every subject must have every modality and target that the table has (the authors' path
difference has no AB rows, so AB is absent from the whole table, not from one subject). A table
that breaks a rule is a ``SynergyInputError``, one line naming the file, the row (data rows
counted from 1 below the header, with the file's line number) and the column.
"""

from __future__ import annotations

import csv
import math
import re
from collections import defaultdict
from pathlib import Path

import pandas as pd

from toolkit.analysis import definitions as defs
from toolkit.analysis.stats import AUTHORS_NAMES, SCRIPTS_METRICS, STAT_METRICS, VERSUS_AB
from toolkit.analysis.subjects import CASE_STUDY, POPULATION
from toolkit.errors import SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS
from toolkit.recordings.trial_files import natural_key

KEYS = ("sub_num", "case_nm", "target")
"""The columns every table has before its metric column."""
TABLE_GLOB = "*_table_cat.csv"
"""The tables of a folder that ``read_tables`` reads (the authors' ``*_complete.csv`` and
regression tables have other columns)."""
LOGGED = {name: STAT_METRICS[column][1] for column, name in AUTHORS_NAMES.items()}
"""The authors' metric name -> log-transformed in the statistics? (as the paper: all but
smoothness and shoulder displacement)."""


def table_files(paths: list[str | Path]) -> list[Path]:
    """The table files of ``paths``: a file as given, a folder's ``TABLE_GLOB`` files by name."""
    files = []
    for path in map(Path, paths):
        if path.is_dir():
            found = sorted(path.glob(TABLE_GLOB))
            if not found:
                raise SynergyInputError(f"TABLES {path}: no {TABLE_GLOB} file in this folder")
            files += found
        elif path.exists():
            files.append(path)
        else:
            raise SynergyInputError(f"TABLES {path}: no such file or folder")
    return files


def _where(path: Path, row: int, line: int, column: str) -> str:
    return f"{path}: row {row} (line {line}), column {column}"


def read_table(path: str | Path) -> tuple[str, pd.DataFrame]:
    """The metric name of one table and its rows as ``subject, modality, target, <metric>``
    (subject ``S<n>``, target as in ``TARGETS``), in the file's order; checked (module notes)."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8-sig") as fh:  # -sig: a spreadsheet's byte-order mark
        reader = csv.reader(fh)
        try:
            return _read(path, reader)
        except csv.Error as exc:
            raise SynergyInputError(f"{path}: line {reader.line_num}: not a CSV table ({exc})") from None


def _read(path: Path, reader) -> tuple[str, pd.DataFrame]:
    """``read_table`` on an open ``csv.reader``."""
    header = [h.strip() for h in next(reader, [])]
    if not any(header):
        raise SynergyInputError(f"{path}: empty; expected the header {', '.join(KEYS)}, <metric>")
    for key in KEYS:
        if key not in header:
            raise SynergyInputError(f"{path}: row 0 (line 1, the header), column {key!r} missing; expected "
                                    f"{', '.join(KEYS)} and one metric column")
    others = [h for h in header if h not in KEYS]
    if len(others) != 1:
        raise SynergyInputError(f"{path}: row 0 (line 1, the header): expected one metric column after "
                                f"{', '.join(KEYS)}, found {len(others)} ({', '.join(others) or 'none'})")
    metric = others[0]
    if metric not in LOGGED:
        raise SynergyInputError(f"{path}: row 0 (line 1, the header), column {metric!r}: not one of the authors' "
                                f"metrics ({', '.join(LOGGED)})")
    at = {name: header.index(name) for name in (*KEYS, metric)}
    rows, lines = [], []
    for row, fields in enumerate(reader, start=1):
        if not fields:
            continue
        rows.append(_parse(path, row, reader.line_num, fields, header, at, metric))
        lines.append((row, reader.line_num))
    if not rows:
        raise SynergyInputError(f"{path}: no data rows below the header")
    table = pd.DataFrame(rows, columns=["subject", "modality", "target", metric])
    _check_layout(path, table, metric, lines)
    return metric, table


def _parse(path: Path, row: int, line: int, fields: list[str], header: list[str], at: dict[str, int],
           metric: str) -> tuple:
    if len(fields) != len(header):
        raise SynergyInputError(f"{path}: row {row} (line {line}): {len(fields)} fields, expected {len(header)} "
                                f"({', '.join(header)})")
    sub, case, target, text = (fields[at[k]].strip() for k in (*KEYS, metric))
    if not sub.isdigit() or int(sub) < 1:
        raise SynergyInputError(f"{_where(path, row, line, 'sub_num')}: {sub!r} is not a subject number "
                                "(a positive integer)")
    if case not in MODALITIES:
        raise SynergyInputError(f"{_where(path, row, line, 'case_nm')}: {case!r} is not a modality; accepted "
                                f"{', '.join(MODALITIES)}")
    if target.lower() not in TARGETS:
        raise SynergyInputError(f"{_where(path, row, line, 'target')}: {target!r} is not a target; accepted "
                                f"{', '.join(t.capitalize() for t in TARGETS)}")
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise SynergyInputError(f"{_where(path, row, line, metric)}: {text!r} is not a finite number")
    return f"S{int(sub)}", case, target.lower(), value


def _check_layout(path: Path, table: pd.DataFrame, metric: str, lines: list[tuple[int, int]]) -> None:
    """Every subject has every modality and target of the table; cells of one row or of two or more."""
    cells: dict[tuple, list[int]] = defaultdict(list)
    for i, key in enumerate(zip(table["subject"], table["modality"], table["target"], strict=True)):
        cells[key].append(i)
    modalities = [m for m in MODALITIES if m in set(table["modality"])]
    targets = [t for t in TARGETS if t in set(table["target"])]
    first: dict[str, int] = {}
    for i, subject in enumerate(table["subject"]):
        first.setdefault(subject, i)
    for subject, i in first.items():
        row, line = lines[i]
        for target in targets:
            for modality in modalities:
                if (subject, modality, target) not in cells:
                    raise SynergyInputError(
                        f"{path}: sub_num {subject[1:]} (first at row {row}, line {line}), column case_nm: no "
                        f"{modality} rows at target {target.capitalize()}; every subject needs every modality of "
                        f"the table ({', '.join(modalities)}) at every target")
    if max(len(v) for v in cells.values()) > 1:
        for (subject, modality, target), rows in cells.items():
            if len(rows) == 1:
                row, line = lines[rows[0]]
                raise SynergyInputError(
                    f"{_where(path, row, line, metric)}: the only trial of sub_num {subject[1:]}, {modality}, "
                    f"{target.capitalize()}, where other cells of the table have several; a per-trial table "
                    "needs two or more trials per cell")


def read_tables(paths: list[str | Path]) -> dict[str, tuple[pd.DataFrame, bool]]:
    """Metric -> (its table, log-transformed?) for every table of ``paths`` (``table_files``), in the
    form ``stats.table_tests`` takes; one metric in two files is an error."""
    out: dict[str, tuple[pd.DataFrame, bool]] = {}
    source: dict[str, Path] = {}
    for path in table_files(paths):
        metric, table = read_table(path)
        if metric in out:
            raise SynergyInputError(f"{path}: metric {metric!r} again (also in {source[metric]})")
        out[metric], source[metric] = (table, LOGGED[metric]), path
    return out


EXPORTS = (
    ("time_full_table_cat.csv", "completion_time_s"), ("d_c7_table_cat.csv", "c7_displacement_m"),
    ("d_sh_table_cat.csv", "acromion_displacement_m"), ("s_h_table_cat.csv", "hand_sparc"),
    ("s_j_table_cat.csv", "joint_sparc"), ("v_h_table_cat.csv", "hand_path_variability"),
    ("v_j_table_cat.csv", "joint_path_variability_rad"), ("hdiff_full_table_cat.csv", "hand_path_difference"),
)
"""The authors' table files (``StatsAnalysis/Population/``) -> the paper-definition column each holds."""
GROUP_FOLDERS = {POPULATION: "Population", CASE_STUDY: "CaseStudy"}
"""Subject group -> the authors' folder of its tables."""


def subject_number(subject: str, subjects: list[str]) -> int:
    """``sub_num`` of a subject: the number its name ends with (``S12`` -> 12), else its position
    (from 1) in ``subjects`` in natural order."""
    digits = re.search(r"(\d+)$", subject)
    if digits and int(digits.group(1)) > 0:
        return int(digits.group(1))
    return sorted(subjects, key=natural_key).index(subject) + 1


def paper_tables(trials: pd.DataFrame, summary: pd.DataFrame, definitions=defs.DEFAULT) -> dict[str, pd.DataFrame]:
    """The authors' tables of an analysis (``AnalysisResult.trials``, ``.summary``):
    ``<Population|CaseStudy>/<file>`` (``EXPORTS``, ``GROUP_FOLDERS``) -> table with the columns
    ``sub_num, case_nm, target, <metric>`` and the authors' row order: target (Close, Mid, Far,
    High), then subject, then modality (AB, EP, TS, JS), then the last 10 trials in order (session,
    iteration) or the cell's one value. Each metric is the column ``definitions`` chooses
    (``definitions.column_for``), per trial or per cell as the statistics take it; AB rows are left
    out of the path difference (as the authors'), and cells without a value (NaN) are left out."""
    sources = {**STAT_METRICS, **SCRIPTS_METRICS}
    last = trials[trials["in_last_10"]].sort_values(["session", "iteration"], kind="stable")
    names = sorted(set(summary["subject"]), key=natural_key)
    rank = {s: i for i, s in enumerate(names)}
    out: dict[str, pd.DataFrame] = {}
    for file, paper_column in EXPORTS:
        column = defs.column_for(paper_column, definitions)
        table = last if sources[column][0] == "trials" else summary
        if column in VERSUS_AB:
            table = table[table["modality"] != "AB"]
        table = table[table[column].notna()]
        order = (table["target"].map(TARGETS.index) * 10 ** 6
                 + table["subject"].map(rank) * 10
                 + table["modality"].map(MODALITIES.index))
        table = table.assign(_order=order.to_numpy()).sort_values("_order", kind="stable")
        for group, folder in GROUP_FOLDERS.items():
            rows = table[table["group"] == group]
            if rows.empty:
                continue
            out[f"{folder}/{file}"] = pd.DataFrame({
                "sub_num": [subject_number(s, names) for s in rows["subject"]],
                "case_nm": rows["modality"].to_numpy(),
                "target": [t.capitalize() for t in rows["target"]],
                AUTHORS_NAMES[paper_column]: rows[column].to_numpy(),
            })
    return out

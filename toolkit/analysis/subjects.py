"""Which subjects a data set's analysis takes, and which group each counts in.

Subjects: ``type`` in ``Raw/<S>/userInfo.json`` is 2 for able-bodied subjects and 0 for a case
study (the published S16). Every table has a ``group`` column, ``population`` or ``case study``;
the statistics (``stats.glm_tests``) use the population rows only, and a case study keeps its own
summary rows. :func:`subject_groups` says, per subject, the type read and where it came from;
:func:`select_subjects` applies the ``subjects``/``exclude`` choice.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.io import json_text
from toolkit.io.json_text import JSONLimitError
from toolkit.recordings.trial_files import natural_key

if TYPE_CHECKING:
    import pandas as pd

POPULATION, CASE_STUDY = "population", "case study"
"""Values of the ``group`` column."""
SUBJECT_TYPES = {2: "able-bodied", 0: "case study"}
"""``type`` of a VRProEP ``userInfo.json`` -> what the subject is."""
SUBJECT_COLUMNS = ("subject", "type", "group", "n_trials", "type_source")
"""Schema of ``AnalysisResult.subjects`` (``subjects.csv``)."""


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
    found = sorted({f.subject for f in files}, key=natural_key)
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

    return pd.DataFrame(subject_rows(dataset_root, subjects, pool_case_studies), columns=list(SUBJECT_COLUMNS))


def subject_rows(dataset_root: str | Path, subjects: list[str], pool_case_studies: bool) -> list[dict]:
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

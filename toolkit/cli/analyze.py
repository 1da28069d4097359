"""``synergy analyze``: the paper's analysis of a folder of VRProEP logs -> trials.csv, summary.csv,
subjects.csv, stats.csv, pairs.csv (the Tukey comparisons, the authors' metric names), PNG
figures (unless --no-figures) and paper_tables/ (the authors' tables,
``Population/<name>_table_cat.csv`` and ``CaseStudy/...``, for their notebook or ``synergy
stats``). Statistics use the population (able-bodied subjects by default; --model means, the
paper's model on each subject's cell means); case-study subjects keep their own summary rows."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from toolkit.analysis.definitions import DEFAULT as DEFAULT_DEFINITIONS
from toolkit.cli import checks
from toolkit.cli.printing import one_line

OUTPUTS = ("trials.csv", "summary.csv", "stats.csv", "pairs.csv", "subjects.csv")
PAPER_TABLES = "paper_tables"
"""The folder of the authors' tables (``toolkit.analysis.paper_tables``) in the output folder."""
_LATER = ("pandas", "toolkit.analysis.stats", "matplotlib.figure", "matplotlib.backends.backend_agg")
"""What the tables, statistics and figures import (about a second and a half), imported while the
workers compute: the workers are forked before any of it, which they do not need (the last two:
the figures', not imported with ``--no-figures``)."""


def add_selection_options(p) -> None:
    """``--subjects``, ``--exclude``, ``--pool-case-studies``, ``--definitions`` (shared with ``report``)."""
    checks.add_subject_options(p, "count case-study subjects (userInfo type 0) in the population statistics",
                               subjects_help="analyse only these subjects (comma-separated)")
    p.add_argument("--definitions", default=DEFAULT_DEFINITIONS, metavar="scripts|paper|NAME=VALUE,...",
                   help="the authors' scripts (their tables, from which the paper's figures were made) or the "
                        "paper's text for smoothness, shoulder_displacement, path_variability, path_difference "
                        "and terminal_error: all at once (scripts, paper) or per metric, e.g. "
                        f"terminal_error=paper (default: {DEFAULT_DEFINITIONS})")


def add_model_option(p) -> None:
    """``--model means|trials`` of ``analyze``, ``report`` and ``stats``; the choices are
    ``toolkit.analysis.stats.MODELS``, not imported here (pandas, statsmodels)."""
    p.add_argument("--model", choices=("means", "trials"), default="means",
                   help="means (default, the paper's): y ~ subject + modality per target on each subject's cell "
                        "mean (of the log where the paper logs); trials: the same model on every trial, NOT the "
                        "paper's (each subject counts once per trial, which inflates the significance)")


def progress_bar():
    """The progress callback of ``analyze`` and ``report``: the text bar on a terminal's stderr,
    none when stderr is a file or a pipe (a log should not fill with ``\\r`` redraws)."""
    from toolkit.analysis.dataset import print_progress

    return print_progress if sys.stderr.isatty() else None


def importing_meanwhile(modules: Sequence[str], progress):
    """``progress`` for ``analyze`` (and ``build_report``), which first imports ``modules`` (the
    table, statistics and figure libraries, a second or two) when the first trials arrive: the
    worker processes are running then and go on computing, so the import overlaps their work
    instead of following it."""
    from toolkit.runtime.executor import import_guard

    pending = list(modules)

    def call(done: int, total: int) -> None:
        while pending:
            with import_guard():  # a Ctrl-C inside an extension's initialisation ends as a Ctrl-C
                importlib.import_module(pending.pop(0))
        if progress is not None:
            progress(done, total)
    return call


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="metrics, statistics and figures of recorded VRProEP trials",
                       description=__doc__)
    p.add_argument("dataset_root", type=checks.path, metavar="DATASET_ROOT", help="folder holding Raw/<Subject>/...")
    p.add_argument("-o", "--output", type=checks.path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-figures", action="store_true",
                   help="tables and statistics only, no figures (on a large data set they take longer than the "
                        "analysis; figures of an earlier run in DIR are left as they are)")
    checks.add_reading_options(p)
    add_selection_options(p)
    add_model_option(p)
    checks.add_processes_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.analysis.dataset import analyze
    from toolkit.analysis.definitions import check, describe
    from toolkit.errors import OutputExistsError
    from toolkit.io.atomic import publish_files, staged_output, write_atomic
    from toolkit.runtime.heap import freeze_heap
    from toolkit.viz.figures import FIGURES

    check(args.definitions)
    checks.input_folder(args.dataset_root, "DATASET_ROOT")
    checks.output_outside_input(args.output, {"data set DATASET_ROOT": args.dataset_root})
    out = checks.output_folder(args.output)
    planned = ([out / name for name in OUTPUTS] + [out / f"{name}.png" for name in FIGURES if not args.no_figures]
               + [out / PAPER_TABLES])
    existing = [p for p in planned if p.exists()]
    if existing and not args.force:  # fail before the work, not after
        raise OutputExistsError(f"{existing[0]}: exists; pass --force to overwrite")
    freeze_heap()
    result = analyze(args.dataset_root, skip_bad=args.skip_bad,
                     cache_dir=None if args.no_cache else out / ".cache",
                     progress=importing_meanwhile(_LATER[:2] if args.no_figures else _LATER, progress_bar()),
                     subjects=args.subjects, exclude=args.exclude, pool_case_studies=args.pool_case_studies,
                     workers=args.processes)
    from toolkit.analysis.paper_tables import paper_tables
    from toolkit.analysis.stats import glm_tests, pairs_table
    from toolkit.io.atomic import publish_tree
    from toolkit.runtime.executor import forked_workers
    from toolkit.viz.figures import plot_summary

    freeze_heap()  # and the libraries imported meanwhile, and the analysis result
    # The statistics per target and the figures in worker processes too, forked now with the
    # libraries already imported: they would otherwise leave all but one core idle.
    workers = forked_workers(args.processes)
    stats = glm_tests(result.trials, result.summary, definitions=args.definitions, workers=workers,
                      model=args.model)
    assert result.subjects is not None  # analyze() always sets it
    tables = (result.trials, result.summary, stats, pairs_table(stats), result.subjects)
    with staged_output(out) as stage:  # the outputs appear together, or (error, Ctrl-C) not at all
        for name, table in zip(OUTPUTS, tables, strict=True):
            write_atomic(stage / name, table.to_csv(index=False, float_format="%.10g"))
        figures = {} if args.no_figures else plot_summary(result.summary, stage, stats=stats,
                                                          definitions=args.definitions, workers=workers)
        exported = paper_tables(result.trials, result.summary, args.definitions)
        for name, table in exported.items():
            (stage / PAPER_TABLES / name).parent.mkdir(parents=True, exist_ok=True)
            write_atomic(stage / PAPER_TABLES / name, table.to_csv(index=False, float_format="%.10g"))
        (stage / PAPER_TABLES).mkdir(exist_ok=True)
        publish_tree(stage / PAPER_TABLES, out / PAPER_TABLES, force=args.force)
        publish_files(stage, out, force=args.force)
    for path, reason in result.ignored:
        print(f"ignored {path}: {reason}", file=sys.stderr)
    for path, message in result.skipped:
        print(f"skipped {path}: {message}", file=sys.stderr)
    print(f"{len(result.trials)} trials ({result.cache_hits} from cache), {len(result.population)} subject(s) "
          f"in the population statistics ({' '.join(result.population)}), case studies: "
          f"{' '.join(result.case_studies) or 'none'}; definitions {describe(args.definitions)}; model {args.model}; "
          f"{len(result.skipped)} skipped")
    for path in [out / name for name in OUTPUTS] + [out / f["path"].name for f in figures.values()]:
        print(one_line(f"wrote {path}"))
    print(one_line(f"wrote {out / PAPER_TABLES}/ ({len(exported)} tables in the authors' format)"))
    return 0

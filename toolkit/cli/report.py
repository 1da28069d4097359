"""``synergy report``: the paper's Results section from raw VRProEP logs: every results figure,
claims.csv (one verdict per quantitative claim, computed from the data), report.md and an offline
report.html, written as one set."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli import checks
from toolkit.cli.analyze import add_model_option, add_selection_options, importing_meanwhile, progress_bar
from toolkit.cli.printing import one_line


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="reproduce the paper's Results (figures, claims, report) from raw logs",
                       description=__doc__)
    p.add_argument("dataset_root", type=checks.path, metavar="DATASET_ROOT", help="folder holding Raw/<Subject>/...")
    p.add_argument("-o", "--output", type=checks.path, required=True, metavar="DIR",
                   help="output folder (written as a set)")
    p.add_argument("--force", action="store_true", help="replace an existing report folder")
    checks.add_reading_options(p)
    p.add_argument("--claims", type=checks.path, metavar="JSON",
                   help="claims file (default: the paper's, shipped with the toolkit)")
    add_selection_options(p)
    add_model_option(p)
    checks.add_processes_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.analysis.definitions import describe
    from toolkit.report.claims import VERDICTS
    from toolkit.report.document import REPORT_LIBRARIES, build_report
    from toolkit.runtime.heap import freeze_heap
    from toolkit.runtime.stop_signals import register_staging_root

    checks.input_folder(args.dataset_root, "DATASET_ROOT")
    if args.claims is not None:
        checks.input_file(args.claims, "--claims")
    out = Path(args.output)
    inputs = {"data set DATASET_ROOT": args.dataset_root} | ({"--claims": args.claims} if args.claims else {})
    checks.output_outside_input(out, inputs)
    partial = f".{out.name}.partial-"  # build_report's staging folder, beside the report's
    checks.remove_leftovers(out.parent, partial)
    register_staging_root(out.parent, partial)
    freeze_heap()
    # The libraries the report needs after the trials are imported while the workers compute them.
    report = build_report(args.dataset_root, Path(args.output), force=args.force, definitions=args.definitions,
                          subjects=args.subjects, exclude=args.exclude, pool_case_studies=args.pool_case_studies,
                          use_cache=not args.no_cache, skip_bad=args.skip_bad,
                          progress=importing_meanwhile(REPORT_LIBRARIES, progress_bar()),
                          claims_file=args.claims, workers=args.processes, model=args.model,
                          keep_figures=False)  # the command writes the files; no Matplotlib figure is read back
    r = report.result
    counts = report.claims["verdict"].value_counts()
    print(f"{len(r.trials)} trials ({r.cache_hits} from cache); population {' '.join(r.population) or 'none'}; "
          f"case studies {' '.join(r.case_studies) or 'none'}; definitions {describe(report.definitions)}; "
          f"model {report.model}")
    print("claims: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS))
    for line in report.untestable:
        print(f"cannot test: {line}")
    print(one_line(f"wrote {report.out_dir}/ (report.md, report.html, claims.csv, stats.csv, "
                   f"{len(report.figures)} figures)"))
    return 0

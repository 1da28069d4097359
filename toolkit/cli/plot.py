"""``synergy plot``: paper-style figures (hand paths, joint paths, metric summary) of a recorded
VRProEP data set for one target."""

from __future__ import annotations

import argparse

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.protocol import TARGETS


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="figures of a VRProEP data set for one target", description=__doc__)
    p.add_argument("dataset", type=checks.path, metavar="DATASET_ROOT",
                   help="data set folder holding Raw/<Subject>/...")
    p.add_argument("--target", choices=TARGETS, default="far", help="target (default: far)")
    p.add_argument("--last", type=checks.count, default=None,
                   help="trials per subject x modality, the last ones (default: the analysis's 10)")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="output folder for the PNG files")
    p.add_argument("--force", action="store_true", help="overwrite existing figures")
    checks.add_subject_options(p, "include case-study subjects (userInfo type 0; left out by default)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import OutputExistsError
    from toolkit.viz import plots  # matplotlib and scipy load only when plotting

    checks.input_folder(args.dataset, "DATASET_ROOT")
    checks.output_outside_input(args.output, {"data set DATASET_ROOT": args.dataset})
    out = checks.output_folder(args.output)
    for name in plots.FIGURE_FILES.values():  # refused before the logs are read, not after
        if (out / name.format(target=args.target)).exists() and not args.force:
            raise OutputExistsError(f"{out / name.format(target=args.target)}: exists; pass --force to overwrite")
    last = plots.LAST_TRIALS if args.last is None else args.last
    trials = plots.last_trials(args.dataset, args.target, last=last, subjects=args.subjects, exclude=args.exclude,
                               pool_case_studies=args.pool_case_studies)
    counts: dict[str, int] = {}
    for tr in trials:
        counts[tr.modality] = counts.get(tr.modality, 0) + 1
    who = " ".join(sorted({tr.subject for tr in trials}, key=lambda s: (len(s), s)))
    print(f"{len(trials)} trials to target {args.target}: " + ", ".join(f"{m} {n}" for m, n in counts.items())
          + f"; subjects {who}")
    for name, path in plots.plot_trials(trials, args.target, args.output, force=args.force).items():
        print(one_line(f"wrote {path} ({name})"))
    return 0

"""``synergy stats``: the paper's statistics on analysis tables in the authors' format
(``sub_num, case_nm, target, <metric>``, e.g. ``StatsAnalysis/Population/*_table_cat.csv`` of the
published data set, or a lab's own pipeline) -> pairs.csv (one row per metric, target and pair of
modalities: ``metric, target, a, b, estimate, p_adj, significant``) and anova.csv (the two-way
ANOVA per metric and target, and the reason wherever a test could not be computed)."""

from __future__ import annotations

import argparse
import sys

from toolkit.cli import checks
from toolkit.cli.analyze import add_model_option
from toolkit.cli.printing import one_line

OUTPUTS = ("pairs.csv", "anova.csv")


def add_parser(sub) -> None:
    p = sub.add_parser("stats", help="the paper's statistics on tables in the authors' format",
                       description=__doc__)
    p.add_argument("tables", nargs="+", type=checks.path, metavar="TABLES",
                   help="table files, or folders whose *_table_cat.csv files are read")
    p.add_argument("-o", "--output", type=checks.path, required=True, metavar="OUT", help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    add_model_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.analysis.paper_tables import read_tables
    from toolkit.analysis.stats import anova_table, pairs_table, table_tests
    from toolkit.errors import OutputExistsError
    from toolkit.io.atomic import publish_files, staged_output, write_atomic

    out = checks.output_folder(args.output)
    existing = [out / name for name in OUTPUTS if (out / name).exists()]
    if existing and not args.force:  # fail before the work, not after
        raise OutputExistsError(f"{existing[0]}: exists; pass --force to overwrite")
    tables = read_tables(args.tables)
    stats = table_tests(tables, model=args.model)
    pairs, anova = pairs_table(stats), anova_table(stats)
    with staged_output(out) as stage:
        for name, table in zip(OUTPUTS, (pairs, anova), strict=True):
            write_atomic(stage / name, table.to_csv(index=False, float_format="%.10g"))
        publish_files(stage, out, force=args.force)
    for metric in tables:
        mine = pairs[pairs["metric"] == metric]
        print(f"{metric}: {int(mine['significant'].sum())} of {len(mine)} pairs significant (Tukey, alpha 0.05)")
    for r in anova[anova["term"] == ""].itertuples():
        print(f"not computable: {r.metric} at {r.target}: {r.note}", file=sys.stderr)
    for name in OUTPUTS:
        print(one_line(f"wrote {out / name}"))
    return 0

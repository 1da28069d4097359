"""``synergy calibrate``: fit virtual users on recorded VRProEP logs and write the population model,
or cross-validate the fit by leaving one subject out.

    synergy calibrate DATASET -o model.json [--subjects S1,S2] [--no-fallback] [--force]
    synergy calibrate --cross-validate DATASET -o table.csv [--iterations N] [--seed S] [--force]

Fits, per subject and modality, the simulated users' timing, trunk participation, speed-profile,
path and accuracy figures and the platform's hinge (:mod:`planners.calibrate`), prints each
parameter's population mean, spread and range, and writes the model JSON that
``synergy simulate --model`` reads. What the data cannot support (no AB trials, one subject: no
spread) is taken from the shipped model and listed; ``--no-fallback`` makes that an error.

``--cross-validate``: for each subject, the population fitted on the others simulates it (its own
``userInfo.json``, ``--iterations`` reaches per cell; :func:`planners.crossval.leave_one_out`);
prints per modality and target how many subjects the simulation predicts within tolerance
(completion time within 20 %, C7 within max(1.5 cm, 30 %)) and its median error, beside the
ceiling, the other subjects' own recorded mean (:func:`planners.crossval.with_ceiling`), and
writes the per subject x cell table as CSV (atomically).
"""

from __future__ import annotations

import argparse
import math

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.errors import OutputExistsError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("calibrate", help="fit virtual users on recorded VRProEP logs",
                              description=__doc__.splitlines()[0])
    p.add_argument("dataset", type=checks.path, metavar="DATASET", help="data set folder (holding Raw/<Subject>/...)")
    p.add_argument("-o", "--output", type=checks.path, required=True,
                   help="model JSON to write (with --cross-validate: the table, CSV)")
    p.add_argument("--subjects", type=checks.comma_list, help="comma list of subject folders to fit (default: all)")
    p.add_argument("--no-fallback", action="store_true",
                   help="fail instead of taking unfittable parameters from the shipped model")
    p.add_argument("--cross-validate", action="store_true",
                   help="leave one subject out: predict each from the others and write the comparison table")
    p.add_argument("--iterations", type=checks.count, default=10,
                   help="with --cross-validate: simulated reaches per subject and cell (default 10)")
    p.add_argument("--seed", type=checks.seed, default=0, help="with --cross-validate: random seed (default 0)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(run=run)
    return p


def _fmt(v) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def run(args) -> int:
    checks.input_folder(args.dataset, "DATASET")
    checks.output_outside_input(args.output, {"data set DATASET": args.dataset}, holding=False)
    out = checks.output_file(args.output)  # before the fit (seconds), naming -o and the path as given
    if out.exists() and not args.force:
        raise OutputExistsError(f"{out}: exists; pass --force to overwrite")
    from planners.calibrate import calibrate

    model = calibrate(args.dataset, args.subjects, fallback=None if args.no_fallback else "default")
    print(f"fitted {len(model.subjects)} subject(s): {', '.join(model.subjects)}")
    if args.cross_validate:
        for line in model.fallbacks:
            print(f"fallback: {line}")
        return _cross_validate(args, model, out)
    print(f"{'parameter':<30}{'mean':>10}{'sd':>10}{'min':>10}{'max':>10}{'n':>4}  unit")
    for key, e in model.population.items():
        mark = " (fallback)" if e.get("fallback") else (" (sd: fallback)" if e.get("sd_fallback") else "")
        print(f"{key:<30}{_fmt(e['mean']):>10}{_fmt(e.get('sd')):>10}{_fmt(e.get('min')):>10}"
              f"{_fmt(e.get('max')):>10}{e.get('n', 0):>4}  {e.get('unit', '')}{mark}")
    for line in model.fallbacks:
        print(f"fallback: {line}")
    for name in model.girdle.get("fitted", []):
        print(f"girdle: {model.girdle.get('lines', {}).get(name, name)}")
    out = model.save(out, force=args.force)
    print(one_line(f"wrote {out}"))
    return 0


def _cross_validate(args, model, out) -> int:
    from planners.crossval import leave_one_out, with_ceiling
    from toolkit.io.atomic import write_atomic

    table = leave_one_out(args.dataset, args.iterations, args.seed, model, processes=2)
    for line in table.attrs.get("fallbacks", []):
        print(f"fallback: {line}")
    table = with_ceiling(table)
    print(f"\nleave one subject out, {args.iterations} simulated reaches per subject and cell (seed {args.seed}); "
          "per cell: subjects within tolerance and median |error|, simulation | ceiling (the others' recorded mean)")
    print(f"{'modality':<9}{'target':<7}{'n':>3}{'t_f ok':>12}{'t_f |error| (%)':>20}{'C7 ok':>12}"
          f"{'C7 |error| (cm)':>20}")
    for (m, t), g in table.groupby(["modality", "target"], sort=False):
        t_err = f"{100 * g.t_f_error.abs().median():.0f} | {100 * g.t_f_ceiling_error.abs().median():.0f}"
        c_err = f"{100 * g.c7_error_m.abs().median():.1f} | {100 * g.c7_ceiling_error_m.abs().median():.1f}"
        print(f"{m:<9}{t:<7}{len(g):>3}{f'{g.t_f_ok.sum()} | {g.t_f_ceiling_ok.sum()}':>12}{t_err:>20}"
              f"{f'{g.c7_ok.sum()} | {g.c7_ceiling_ok.sum()}':>12}{c_err:>20}")
    print(f"{'all':<16}{len(table):>3}{f'{table.t_f_ok.sum()} | {table.t_f_ceiling_ok.sum()}':>12}{'':>20}"
          f"{f'{table.c7_ok.sum()} | {table.c7_ceiling_ok.sum()}':>12}")
    written = write_atomic(out, table.to_csv(index=False, float_format="%.6g"), force=args.force)
    print(one_line(f"wrote {written}"))
    return 0

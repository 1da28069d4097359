"""``synergy calibrate``: fit virtual users on recorded VRProEP logs and write the population model.

    synergy calibrate DATASET -o model.json [--subjects S1,S2] [--no-fallback] [--force]

Fits, per subject and modality, the simulated users' timing, trunk participation, speed-profile,
path and accuracy figures and the platform's hinge (:mod:`planners.calibrate`), prints each
parameter's population mean, spread and range, and writes the model JSON that
``synergy simulate --model`` reads. What the data cannot support (no AB trials, one subject: no
spread) is taken from the shipped model and listed; ``--no-fallback`` makes that an error.
"""

from __future__ import annotations

import argparse
import math

from toolkit.cli import checks
from toolkit.errors import OutputExistsError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("calibrate", help="fit virtual users on recorded VRProEP logs",
                              description=__doc__.splitlines()[0])
    p.add_argument("dataset", type=checks.path, metavar="DATASET", help="data set folder (holding Raw/<Subject>/...)")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="model JSON to write")
    p.add_argument("--subjects", type=checks.comma_list, help="comma list of subject folders to fit (default: all)")
    p.add_argument("--no-fallback", action="store_true",
                   help="fail instead of taking unfittable parameters from the shipped model")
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
    print(f"{'parameter':<30}{'mean':>10}{'sd':>10}{'min':>10}{'max':>10}{'n':>4}  unit")
    for key, e in model.population.items():
        mark = " (fallback)" if e.get("fallback") else (" (sd: fallback)" if e.get("sd_fallback") else "")
        print(f"{key:<30}{_fmt(e['mean']):>10}{_fmt(e.get('sd')):>10}{_fmt(e.get('min')):>10}"
              f"{_fmt(e.get('max')):>10}{e.get('n', 0):>4}  {e.get('unit', '')}{mark}")
    for line in model.fallbacks:
        print(f"fallback: {line}")
    out = model.save(out, force=args.force)
    print(f"wrote {out}")
    return 0

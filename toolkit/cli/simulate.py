"""``synergy simulate``: simulated reaches of the paper's protocol, written in the VRProEP layout.

    synergy simulate [subject options as for `synergy urdf`] --target far|close|mid|high|all
                     --modality ab,ts,js,ep|all [--iterations N] [--seed S] [--force] -o DIR

Writes ``DIR/Raw/<subject>/userInfo.json`` and
``DIR/Raw/<subject>/Data/<Able|Jac|Lin|EMG>/Motion/session_1/i_<n>.csv`` and prints, per modality
and target, the median completion time, the mean terminal error and the mean C7 displacement.
The simulation lives in :mod:`planners` (imported here, at the top layer, only).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.urdf import add_subject_arguments, subject_from_args
from toolkit.errors import OutputExistsError
from toolkit.io.vrproep import trial_path, write_subject, write_trial


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate",
        help="simulate the reaching protocol (AB, TS, JS, EP users)",
        description=__doc__.splitlines()[0],
    )
    add_subject_arguments(p)
    p.add_argument("--target", default="all", help="close, mid, far, high, a comma list or all (default all)")
    p.add_argument("--modality", default="all", help="ab, ts, js, ep, a comma list or all (default all)")
    p.add_argument("--iterations", type=int, default=10, help="reaches per target and modality (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--processes", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("-o", "--output", type=Path, required=True, help="output data set folder DIR")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from planners.experiment import parse_modalities, run_experiment, summary_table
    from planners.targets import parse_targets

    subject = subject_from_args(args)
    targets, modalities = parse_targets(args.target), parse_modalities(args.modality)
    info = args.output / "Raw" / subject.name / "userInfo.json"
    if info.exists() and not args.force:
        raise OutputExistsError(f"{info} exists; pass --force to overwrite the simulated data set")
    trials = run_experiment(
        [subject], targets, modalities, args.iterations, seed=args.seed, processes=args.processes
    )
    write_subject(subject, info, force=args.force)
    for tr in trials:
        write_trial(
            tr, trial_path(args.output, subject.name, tr.modality, tr.session, tr.iteration), force=args.force
        )
    print(
        f"wrote {len(trials)} trials of subject {subject.name} (h = {subject.height:.3f} m) "
        f"to {args.output / 'Raw' / subject.name}"
    )
    print(summary_table(trials, subject))
    return 0

"""``synergy simulate``: simulated reaches of the paper's protocol, written in the VRProEP layout.

    synergy simulate [--height H [--sex S] | --user userInfo.json] --target far|close|mid|high|all
                     --modality ab,ts,js,ep|all [--iterations N] [--seed S] [--force] -o DIR

Writes ``DIR/Raw/<subject>/userInfo.json`` and
``DIR/Raw/<subject>/Data/<Able|Jac|Lin|EMG>/Motion/session_1/i_<n>.csv`` and prints, per modality
and target, the median completion time, the mean terminal error and the mean C7 displacement.
The simulation lives in :mod:`planners` (imported here, at the top layer, only).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from toolkit import metrics
from toolkit.errors import OutputExistsError, SubjectError
from toolkit.io.vrproep import trial_path, write_subject, write_trial
from toolkit.subject import DEFAULT_SUBJECT, Subject


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate",
        help="simulate the reaching protocol (AB, TS, JS, EP users)",
        description=__doc__.splitlines()[0],
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument("--height", type=float, help="subject height (m); segment lengths from de Leva")
    who.add_argument("--user", type=Path, help="VRProEP userInfo.json of the subject")
    p.add_argument("--sex", default="male", help="with --height: male or female (default male)")
    p.add_argument("--name", default=None, help="subject folder name (default: from --user, else SIM)")
    p.add_argument("--target", default="all", help="close, mid, far, high, a comma list or all (default all)")
    p.add_argument("--modality", default="all", help="ab, ts, js, ep, a comma list or all (default all)")
    p.add_argument("--iterations", type=int, default=10, help="reaches per target and modality (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--processes", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("-o", "--output", type=Path, required=True, help="output data set folder DIR")
    p.set_defaults(run=run)
    return p


def _subject(args) -> Subject:
    """The subject from --user, --height (de Leva lengths) or the default subject; --name renames."""
    if args.user is not None:
        subject = Subject.from_vrproep(args.user)
    elif args.height is not None:
        if args.sex not in ("male", "female"):
            raise SubjectError(f"--sex: {args.sex!r} is not one of 'male', 'female'")
        subject = Subject.from_height(args.height, sex=args.sex, name="SIM")
    else:
        subject = DEFAULT_SUBJECT
    return subject if args.name is None else replace(subject, name=args.name)


def run(args) -> int:
    from planners.experiment import parse_modalities, run_experiment, to_log
    from planners.targets import parse_targets, target_position

    subject = _subject(args)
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
    print(
        f"{'modality':<9}{'target':<7}{'n':>4}{'t_f median (s)':>16}{'terminal error (mm)':>21}"
        f"{'C7 displacement (mm)':>22}"
    )
    for modality in modalities:
        for name in targets:
            group = [t for t in trials if t.modality == modality and t.target == name]
            goal = to_log(target_position(subject, name))
            tf = np.median([metrics.completion_time(t.t) for t in group])
            err = np.mean([metrics.terminal_error(t.hand[-1], goal) for t in group])
            c7 = np.mean([metrics.displacement(t.c7) for t in group])
            print(f"{modality:<9}{name:<7}{len(group):>4}{tf:>16.2f}{err * 1e3:>21.1f}{c7 * 1e3:>22.1f}")
    return 0

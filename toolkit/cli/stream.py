"""``synergy stream``: publish recorded VRProEP logs as live Lab Streaming Layer streams, in real
time or ``--speed`` times faster: a lab's sensors simulated, for demos, tests and dry runs of
``synergy online``. The trials are marked on ``N-markers`` (``trial_start <target>`` /
``trial_end``); ``--joints`` adds each log's reconstructed joint angles, the general interface's
inputs. Streams stay on this machine unless ``--network lab``."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path

from toolkit.cli import checks
from toolkit.errors import LogFormatError


def add_network_option(p) -> None:
    p.add_argument("--network", choices=("machine", "lab"), default="machine",
                   help="machine: LSL on this machine only (default; the toolkit's liblsl configuration); "
                        "lab: liblsl's own configuration, the lab's network")


def add_parser(sub) -> None:
    p = sub.add_parser("stream", help="publish VRProEP logs as live LSL streams (simulated sensors)",
                       description=__doc__)
    p.add_argument("source", type=checks.path, metavar="LOG|DATASET",
                   help="a prosthetic trial log (EP, TS or JS), or a data set folder (Raw/<S>/...)")
    p.add_argument("--name", required=True, metavar="N", help="stream name prefix: streams N-motion, N-elbow, ...")
    p.add_argument("--user", type=checks.path, metavar="USERINFO",
                   help="the subject's userInfo.json (default: Raw/<S>/userInfo.json above the log)")
    p.add_argument("--modality", choices=("EP", "TS", "JS"),
                   help="with a DATASET: the modality whose trials to publish (required if it holds several)")
    p.add_argument("--speed", type=checks.seconds, default=1.0, metavar="X", help="times real time (default 1)")
    p.add_argument("--joints", action="store_true",
                   help="also publish the joint angles reconstructed from the trackers (for --interface general)")
    p.add_argument("--wait", type=checks.seconds, default=10.0, metavar="S",
                   help="wait up to S s for a consumer on every stream before publishing (default 10)")
    add_network_option(p)
    p.set_defaults(run=run)


@contextlib.contextmanager
def sigterm_interrupts():
    """SIGTERM ends the command as Ctrl-C does (``KeyboardInterrupt``; a second one is ignored)."""
    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _trials(args: argparse.Namespace) -> tuple[list, list]:
    """The trials to publish and their subjects."""
    from toolkit.cli.replay import _user_path
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import find_trials
    from toolkit.recordings.vrproep import read_trial

    source = Path(args.source)
    if source.is_dir():
        checks.input_folder(source, "DATASET")
        files = [f for f in find_trials(source) if f.modality != "AB"]
        modalities = sorted({f.modality for f in files})
        if args.modality is None and len(modalities) > 1:
            raise LogFormatError(f"{source}: holds {', '.join(modalities)} trials; choose one with --modality")
        files = [f for f in files if args.modality in (None, f.modality)]
        if not files:
            raise LogFormatError(f"{source}: no prosthetic trial logs{f' of {args.modality}' if args.modality else ''}")
        subjects = {f.subject for f in files}
        if len(subjects) > 1:
            raise LogFormatError(f"{source}: trials of {len(subjects)} subjects; streams carry one subject's trials "
                                 "(point at one subject's data set)")
        people = [read_subject(_user_path(args, f.path)) for f in files]
        return [read_trial(f.path, subject=s) for f, s in zip(files, people, strict=True)], people
    path = checks.input_file(source, "LOG")
    subject = read_subject(_user_path(args, path))
    trial = read_trial(path, subject=subject)
    if not trial.is_prosthetic:
        raise LogFormatError(f"{path}: an AB (able-bodied) trial has no elbow interface to stream for")
    return [trial], [subject]


def run(args: argparse.Namespace) -> int:
    from toolkit.streams.layout import joint_columns
    from toolkit.streams.publish import publish

    trials, subjects = _trials(args)
    joints = [joint_columns(t, s) for t, s in zip(trials, subjects, strict=True)] if args.joints else None
    with sigterm_interrupts():
        rows = publish(trials, args.name, speed=args.speed, wait=args.wait, network=args.network,
                       say=lambda text: print(text, file=sys.stderr), joints=joints)
    print(f"published {rows} samples of {len(trials)} trial(s) on {args.name}-*")
    return 0

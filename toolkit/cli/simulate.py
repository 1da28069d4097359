"""``synergy simulate``: simulated reaches of the paper's protocol, written in the VRProEP layout.

    synergy simulate [subject options as for `synergy urdf`] --target far|close|mid|high|all
                     --modality ab,ts,js,ep|all [--iterations N] [--seed S] [--processes P]
                     [--scheduler ADDRESS] [--force] [--model model.json | --idealised] [--population N] -o DIR

Writes ``DIR/Raw/<subject>/userInfo.json`` and
``DIR/Raw/<subject>/Data/<Able|Jac|Lin|EMG>/Motion/session_1/i_<n>.csv`` and prints, per modality
and target, the median completion time, the mean terminal error and the mean C7 displacement.
The virtual users are calibrated on recorded people (:mod:`planners.calibrate`): by default the
shipped population model (fitted on the shared S1-S9 logs), ``--model`` one written by
``synergy calibrate``, ``--idealised`` the uncalibrated planners. ``--population N`` simulates N
subjects drawn from the model (anthropometrics and behaviour, ``SIM1..SIMN``) instead of the
subject given by the subject options.
The simulation lives in :mod:`planners` (imported here, at the top layer, only). The subject's
folder ``DIR/Raw/<subject>`` is this command's: it appears complete or not at all, and
``--force`` replaces it as a whole, unless it holds recorded data (then it is refused).
"""

from __future__ import annotations

import argparse
import functools
import logging
import re
import socket
from pathlib import Path

from toolkit.cli import checks
from toolkit.cli.analyze import progress_bar
from toolkit.cli.printing import one_line
from toolkit.cli.urdf import add_subject_arguments, subject_from_args
from toolkit.errors import OutputExistsError, SynergyError, SynergyInputError
from toolkit.io.atomic import publish_tree, staged_output, write_atomic
from toolkit.protocol import SIMULATED
from toolkit.recordings.subject_files import write_subject
from toolkit.recordings.trial_files import trial_path
from toolkit.runtime.executor import default_workers


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate",
        help="simulate the reaching protocol (AB, TS, JS, EP users)",
        description=__doc__.splitlines()[0],
    )
    add_subject_arguments(p)
    p.add_argument("--target", type=checks.comma_list, default="all",
                   help="close, mid, far, high, a comma list or all (default all)")
    p.add_argument("--modality", type=checks.comma_list, default="all",
                   help="ab, ts, js, ep, a comma list or all (default all)")
    p.add_argument("--iterations", type=checks.count, default=10,
                   help="reaches per target and modality (default 10)")
    p.add_argument("--seed", type=checks.seed, default=0, help="random seed, an integer >= 0 (default 0)")
    checks.add_processes_option(p)
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the reaches on the Dask cluster whose scheduler is at ADDRESS (e.g. "
                   "tcp://127.0.0.1:8786, started with `dask scheduler`); the trials are the same")
    users = p.add_mutually_exclusive_group()
    users.add_argument("--model", type=checks.path, metavar="MODEL.json",
                       help="population model from `synergy calibrate` (default: the shipped S1-S9 model)")
    users.add_argument("--idealised", action="store_true", help="uncalibrated, idealised users (no model)")
    p.add_argument("--population", type=checks.count, metavar="N",
                   help="simulate N subjects sampled from the model instead of the given subject")
    p.add_argument("--force", action="store_true",
                   help="replace the subjects' earlier simulated data sets (DIR/Raw/<subject>) as a whole; a "
                   "subject folder holding recorded data (a log without the 'simulated' column, avatarInfo.json) "
                   "is refused")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="output data set folder DIR")
    p.set_defaults(run=run)
    return p


WORKER_WAIT = 30.0
"""Seconds ``--scheduler`` waits for a first worker before giving up (a scheduler alone would
leave the run waiting for ever)."""


def _connect(address: str):
    """A Dask ``distributed`` client of the scheduler at ``address``; ``SynergyInputError`` if
    the package is missing or nothing answers there."""
    try:
        from distributed import Client
    except ImportError:
        raise SynergyInputError("--scheduler: needs the `distributed` package (pip install distributed)") from None
    shape = re.fullmatch(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[^\]\s]+\]|[^\[\]:/\s]+):(\d{1,5})", address)
    if shape is None or not 0 < int(shape.group(3)) < 65536:
        # Dask would try to resolve anything for 10 s and then complain from a finaliser.
        raise SynergyInputError(f"--scheduler {address!r}: expected an address HOST:PORT, optionally with a scheme "
                                "(tcp://127.0.0.1:8786, tls://..., ws://..., ucx://...)")
    scheme, host, port = shape.groups()
    if scheme != "ucx":  # over TCP: a refused or unreachable port is said now, not after Dask's retries
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
        except OSError as exc:
            raise SynergyInputError(f"--scheduler {address}: cannot connect to a Dask scheduler "
                                    f"({exc.strerror or exc})") from None
    try:
        client = Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise SynergyInputError(f"--scheduler {address}: cannot connect to a Dask scheduler ({exc})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT)
    except (OSError, TimeoutError):
        client.close()
        raise SynergyInputError(f"--scheduler {address}: no worker joined the scheduler within {WORKER_WAIT:g} s "
                                "(start some: dask worker ADDRESS)") from None
    return client


def _check_simulated(dest: Path) -> None:
    """``OutputExistsError`` if ``dest`` holds recorded data: a trial log without the ``simulated``
    column that every log of this command carries, or the platform's ``avatarInfo.json``.
    ``--force`` replaces a simulated data set as a whole; a recorded one in the same place (e.g. a
    copy of the published set given as ``-o``) must not go with it."""
    def refuse(path: Path) -> None:
        raise OutputExistsError(f"{dest}: holds {path.relative_to(dest)}, which `synergy simulate` did not write "
                                "(recorded data?); --force replaces simulated data sets only: choose another -o")

    if (dest / "avatarInfo.json").exists():
        refuse(dest / "avatarInfo.json")
    for path in sorted((dest / "Data").rglob("*.csv")):
        try:
            with path.open("rb") as f:
                header = f.readline(1 << 16).decode("utf-8", "replace").strip().split(",")
        except OSError:
            header = []
        if SIMULATED not in header:
            refuse(path)


def run(args) -> int:
    from planners.experiment import parse_modalities, run_experiment
    from planners.subjects import population_subjects, resolve_model
    from planners.summary import summary_table, trial_log
    from planners.targets import parse_targets
    from toolkit.errors import PlannerError

    if args.user is not None:  # a subject of a data set: -o may add a subject to it, not go inside it
        checks.output_outside_input(args.output, {"data set of --user": checks.dataset_of(args.user)},
                                    holding=False, same=True)
    out = checks.output_folder(args.output)
    if args.model is not None:
        checks.input_file(args.model, "--model")
    targets, modalities = parse_targets(args.target), parse_modalities(args.modality)
    model = None if args.idealised else resolve_model(Path(args.model) if args.model is not None else "default")
    if args.population is not None:
        if model is None:
            raise PlannerError("--population: sampling subjects needs a model; drop --idealised")
        given = [f"--{k.replace('_', '-')}" for k in ("height", "upper_arm", "forearm", "hand", "side", "user",
                                                      "from_height", "sex", "name")
                 if getattr(args, k, None) is not None]
        if given:
            raise PlannerError(f"--population: the subjects are drawn from the model; drop {', '.join(given)}")
        subjects, users = population_subjects(model, args.population, args.seed)
    else:
        subjects, users = [subject_from_args(args)], None
    for s in subjects:
        checks.folder_name(s.name, "subject")
    dests = [out / "Raw" / s.name for s in subjects]
    for dest, s in zip(dests, subjects, strict=True):
        if dest.exists() and not args.force:
            raise OutputExistsError(f"{dest}: exists; pass --force to replace the simulated data set of {s.name}")
        if dest.exists():
            _check_simulated(dest)
    client = _connect(args.scheduler) if args.scheduler is not None else None
    by_name = {s.name: s for s in subjects}
    rows: dict[str, list] = {s.name: [] for s in subjects}
    write_failed: list[OSError] = []
    progress = progress_bar()  # on a terminal: a sweep can run for minutes
    total, done = len(subjects) * len(modalities) * len(targets) * args.iterations, 0

    def write_block(logs) -> None:
        nonlocal done
        # Each task's logs (formatted where the reaches ran) are written as the task finishes and
        # only their summaries kept: the memory does not grow with the number of trials.
        for log in logs:
            try:
                write_atomic(trial_path(stage, log.subject, log.modality, log.session, log.iteration), log.text)
            except OSError as exc:  # the disk's fault, not the cluster's (below)
                write_failed.append(exc)
                raise
            key = (modalities.index(log.modality), log.iteration)  # the run's order: modality, i_1, i_2...
            rows[log.subject].append((key, log.summary))
        done += len(logs)
        if progress is not None:
            progress(done, total)

    # Written aside, then put in place one folder per subject: no partial data set on an error or
    # Ctrl-C, and with --force no file of an earlier run survives that this run did not write.
    try:
        with staged_output(out) as stage:
            for subject in subjects:
                write_subject(subject, stage / "Raw" / subject.name / "userInfo.json")
            try:
                run_experiment(subjects, targets, modalities, args.iterations, seed=args.seed,
                               processes=args.processes if args.processes is not None else default_workers(),
                               model=model, users=users,
                               measure=functools.partial(trial_log, subjects=by_name), sink=write_block,
                               executor=client.get_executor() if client is not None else None)
            except (SynergyError, KeyboardInterrupt):
                raise
            except Exception as exc:
                if client is None or exc in write_failed:
                    raise
                first = (str(exc).strip().splitlines() or [""])[0]
                raise SynergyInputError(f"--scheduler {args.scheduler}: the cluster could not run the reaches "
                                        f"({type(exc).__name__}: {first}); its workers need this toolkit "
                                        "installed") from None
            for subject, dest in zip(subjects, dests, strict=True):
                publish_tree(stage / "Raw" / subject.name, dest, force=args.force)
    except KeyboardInterrupt:
        if client is not None:
            # Stopped: the results still on their way back from the cluster are dropped, and the
            # client's closing would log a traceback for each (tornado's CommClosedError).
            logging.disable(logging.CRITICAL)
        raise
    finally:
        if client is not None:
            client.close()
    users_text = "idealised users" if model is None else f"users from {args.model or 'the shipped population model'}"
    for subject, dest in zip(subjects, dests, strict=True):
        own = [r for _, r in sorted(rows[subject.name], key=lambda x: x[0])]
        print(one_line(f"wrote {len(own)} trials of subject {subject.name!r} (h = {subject.height:.3f} m, "
                       f"{users_text}) to {dest}"))
        print(summary_table(own))
    return 0

"""``synergy replay``: replay a recorded VRProEP trial through a toolkit interface and print the
agreement with the logged elbow (RMS and max, deg; sample-aligned and at the best lag)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.errors import LogFormatError, OutputExistsError, SynergyInputError
from toolkit.io.atomic import write_atomic
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial

_DEFAULT_INTERFACE = {"TS": "ts", "JS": "js", "EP": "ep"}


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="replay a VRProEP trial through an interface", description=__doc__)
    p.add_argument("trial", type=checks.path, metavar="TRIAL.csv", help="VRProEP trial log (EMG, Jac or Lin modality)")
    p.add_argument("--user", type=checks.path, metavar="USERINFO",
                   help="the subject's userInfo.json (default: Raw/<S>/userInfo.json above the trial)")
    p.add_argument("--interface", choices=("ts", "js", "ep"),
                   help="interface to replay (default: the trial's own, from its folder)")
    p.add_argument("--max-lag", type=checks.samples, default=None,
                   help="largest lag searched, samples (default 15, or the trial's length - 1 if shorter)")
    p.add_argument("-o", "--output", type=checks.path, help="write t, qE, ref (rad, log convention) and enabled as CSV")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(run=run)


def _user_path(args: argparse.Namespace, trial_path: Path) -> Path:
    if args.user is not None:
        return checks.input_file(args.user, "--user")
    # .../Raw/<S>/{Data|Jacobian}/<Folder>/Motion/session_k/i_n.csv
    parents = trial_path.resolve().parents
    candidate = parents[4] / "userInfo.json" if len(parents) > 4 else None
    if candidate is None or not candidate.is_file():
        raise LogFormatError(f"{trial_path}: no --user given and no userInfo.json found at {candidate}")
    return candidate


def run(args: argparse.Namespace) -> int:
    from toolkit.recordings.replay import agreement, replay

    path = checks.input_file(args.trial, "TRIAL.csv")
    if args.output is not None:
        checks.output_file(args.output)
    if args.output is not None and Path(args.output).exists() and not args.force:
        raise OutputExistsError(f"{args.output}: exists; pass --force to overwrite")
    subject = read_subject(_user_path(args, path))
    trial = read_trial(path, subject=subject)  # the subject's lefty/type decide the arm
    if args.max_lag is None:
        args.max_lag = min(15, trial.n - 1)
    elif args.max_lag >= trial.n:
        raise SynergyInputError(f"--max-lag {args.max_lag}: not shorter than the trial ({trial.n} samples, "
                                f"{path}); accepted: 0..{trial.n - 1}")
    interface = args.interface or _DEFAULT_INTERFACE.get(trial.modality)
    if interface is None:
        raise LogFormatError(f"{path}: modality {trial.modality} has no prosthetic interface to replay")
    ref = replay(trial, subject, interface)
    print(f"{path}: {trial.modality} trial ({trial.target}, {trial.n} samples), interface {interface}, "
          f"subject {subject.name!r} (l_u {subject.l_u:.4f} m, l_l {subject.l_l:.4f} m), {trial.side} arm")
    if not np.isfinite(ref).any():
        # A valid trial: the user never switched the interface on (or only before the log began).
        print("  the interface is never on in a replayable stretch of this trial: nothing to compare")
    else:
        a = agreement(ref, trial, max_lag=args.max_lag)
        print(f"  enabled samples replayed: {a.n}")
        print(f"  sample-aligned: RMS {a.rms_deg:.3f} deg, max {a.max_deg:.3f} deg")
        print(f"  best lag {a.lag} samples ({a.lag * 1000 / 90:.0f} ms): RMS {a.rms_lag_deg:.3f} deg, "
              f"max {a.max_lag_deg:.3f} deg")
    if args.output is not None:
        on = np.isfinite(ref)
        logged = trial.elbow_angle
        assert logged is not None  # replay() refuses a trial without qE
        rows = "".join(f"{t!r},{q!r},{'' if not e else repr(r)},{e}\n"
                       for t, q, r, e in zip(trial.t.tolist(), logged.tolist(), ref.tolist(),
                                             on.tolist(), strict=True))
        out = write_atomic(args.output, "t,qE,ref,enabled\n" + rows, force=args.force)
        print(one_line(f"wrote {out}"))
    return 0

"""``synergy codegen``: write the C source and header of a subject's synergy step (one prosthetic
elbow, limits compiled in, no solver library needed)."""

from __future__ import annotations

import argparse

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.cli.urdf import PROSTHESES, add_subject_arguments, subject_from_args
from toolkit.errors import SynergyInputError


def add_parser(sub) -> None:
    p = sub.add_parser("codegen", help="write the synergy step as C source + header", description=__doc__)
    add_subject_arguments(p)
    p.add_argument("--prosthesis", choices=sorted(PROSTHESES), default="paper",
                   help="paper: elbow 5..140 deg, 3 rad/s (default); vrproep: 0..145 deg")
    p.add_argument("--gain", type=checks.gain, default=0.0,
                   help="closed-loop gain on the perpendicular hand error, 1/s: 0..100 and at most --rate "
                   "(default 0: open loop, the paper's)")
    p.add_argument("--damping", type=checks.damping, default=1e-6,
                   help="damping of the least squares, m^2: 1e-15..1e-2 (default 1e-6)")
    p.add_argument("--rate", type=checks.control_rate, default=90.0,
                   help="control rate, Hz: 10..10000 (default 90, the VR platform's)")
    p.add_argument("--function", dest="function_name", type=checks.c_identifier, default="synergy_step",
                   help="C function and file name: a C identifier, not a keyword (default synergy_step)")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.arm.model import ArmModel
    from toolkit.synergy.codegen import generate_c

    checks.output_folder(args.output)
    if args.gain > args.rate:  # the loop would correct more than the whole error in one period: it overshoots
        raise SynergyInputError(f"--gain {args.gain:g}: above --rate {args.rate:g}; accepted: a gain (1/s) at most "
                                "the control rate (Hz), else each step corrects more than the whole hand error")
    subject = subject_from_args(args)
    model = ArmModel.from_subject(subject, PROSTHESES[args.prosthesis])
    paths = generate_c(model, args.output, name=args.function_name, gain=args.gain, damping=args.damping,
                       dt=1.0 / args.rate, force=args.force)
    for path in paths:
        print(one_line(f"wrote {path}"))
    print(f"subject {subject.name!r}: l_u {subject.l_u:.4f} m, l_l {subject.l_l:.4f} m, {subject.side} side; "
          f"compile with: cc -O2 -c {paths[0].name} (C99, needs -lm)")
    return 0

"""``synergy urdf``: write a subject's URDF (from measurements, a VRProEP userInfo.json, or height)."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

from toolkit.arm.prosthesis import PAPER_ELBOW, VRPROEP_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.arm.urdf import write_urdf
from toolkit.cli import checks
from toolkit.cli.printing import one_line

PROSTHESES = {"paper": PAPER_ELBOW, "vrproep": VRPROEP_ELBOW}


def add_subject_arguments(parser: argparse.ArgumentParser) -> None:
    """Subject options shared by every subcommand that builds a model (default: DEFAULT_SUBJECT)."""
    g = parser.add_argument_group("subject (default: the built-in 1.75 m subject)")
    g.add_argument("--height", type=float, help="height, m")
    g.add_argument("--upper-arm", type=float, help="upper-arm length l_u, m")
    g.add_argument("--forearm", type=float, help="forearm length, m")
    g.add_argument("--hand", type=float, help="hand length, m (grasp point at half of it)")
    g.add_argument("--side", choices=("right", "left"), default=None, help="prosthetic side")
    g.add_argument("--from-vrproep", "--user", "--subject", dest="user", type=checks.path, metavar="USERINFO",
                   help="VRProEP userInfo.json")
    g.add_argument("--from-height", type=float, metavar="H", help="de Leva lengths from height H, m")
    g.add_argument("--sex", choices=("male", "female"), default=None, help="de Leva table (with --from-height)")
    g.add_argument("--name", type=checks.name, default=None,
                   help="subject name (names the output folders: letters, digits, _ . -)")


def subject_from_args(args: argparse.Namespace) -> Subject:
    """The Subject the options describe; one source only, else a clear error."""
    from toolkit.errors import SubjectError

    measured = [args.height, args.upper_arm, args.forearm, args.hand]
    sources = [any(v is not None for v in measured), args.user is not None, args.from_height is not None]
    if sum(sources) > 1:
        raise SubjectError("give one of: --height with --upper-arm/--forearm/--hand, --from-vrproep, --from-height")
    if args.sex is not None and args.from_height is None:
        raise SubjectError("--sex only applies with --from-height")
    subject = _subject(args, measured, sources)
    if args.name is not None and args.name != subject.name:
        subject = dataclasses.replace(subject, name=args.name)
    return subject


def _subject(args: argparse.Namespace, measured: list, sources: list) -> Subject:
    from toolkit.errors import SubjectError

    if args.user is not None:
        subject = Subject.from_vrproep(checks.input_file(args.user, "--user"))
        if args.side is not None and args.side != subject.side:
            raise SubjectError(f"--side {args.side} contradicts lefty={subject.side == 'left'} in {args.user}")
        return subject
    if args.from_height is not None:
        return Subject.from_height(args.from_height, sex=args.sex or "male", side=args.side or "right",
                                   name=args.name or "subject")
    if sources[0]:
        names = ("--height", "--upper-arm", "--forearm", "--hand")
        missing = [n for n, v in zip(names, measured, strict=True) if v is None]
        if missing:
            raise SubjectError(f"missing {', '.join(missing)} (all four measurements are needed)")
        height, upper_arm, forearm, hand = measured
        return Subject(height, upper_arm, forearm, hand, side=args.side or "right", name=args.name or "subject")
    if args.side is not None and args.side != DEFAULT_SUBJECT.side:
        return Subject.from_height(DEFAULT_SUBJECT.height, side=args.side, name=DEFAULT_SUBJECT.name)
    return DEFAULT_SUBJECT


def add_parser(sub) -> None:
    p = sub.add_parser("urdf", help="write a subject's URDF", description=__doc__)
    add_subject_arguments(p)
    p.add_argument("--prosthesis", choices=sorted(PROSTHESES), default="paper",
                   help="paper: elbow 5..140 deg (default); vrproep: the VR platform's 0..145 deg")
    p.add_argument("--elbow-range", nargs=2, type=float, metavar=("MIN", "MAX"), help="elbow range, deg")
    p.add_argument("--wrist", action="store_true", help="add a prosthetic wrist rotator")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="output URDF file")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    checks.output_file(args.output)
    subject = subject_from_args(args)
    base = PROSTHESES[args.prosthesis]
    changes: dict[str, Any] = {}  # Prosthesis fields to replace
    if args.elbow_range is not None:
        changes.update(elbow_min=math.radians(args.elbow_range[0]), elbow_max=math.radians(args.elbow_range[1]))
    if args.wrist:
        changes["wrist"] = True
    prosthesis = dataclasses.replace(base, **changes)
    path = write_urdf(subject, checks.output_file(args.output), prosthesis=prosthesis, force=args.force)
    elbow = f"{math.degrees(prosthesis.elbow_min):.0f}..{math.degrees(prosthesis.elbow_max):.0f} deg"
    print(one_line(f"wrote {path} (subject {subject.name!r}: l_u {subject.l_u:.4f} m, l_l {subject.l_l:.4f} m, "
          f"{subject.side} side, elbow {elbow})"))
    return 0

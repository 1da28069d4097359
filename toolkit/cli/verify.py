"""``synergy verify``: the toolkit's consistency checks on a model (the subject's, or any URDF with
its joint groups), as a pass/fail table with the measured error of each. Exit status 1 when a
check fails (its name is printed), 0 when all pass or are skipped with a reason."""

from __future__ import annotations

import argparse

from toolkit.cli import checks
from toolkit.cli.preview import PROSTHESES
from toolkit.cli.urdf import add_subject_arguments, subject_from_args
from toolkit.errors import ModelError


def _pairs(text: str, option: str) -> dict[str, list[str]]:
    """``"a=x,y;b=z"`` -> {"a": ["x", "y"], "b": ["z"]}."""
    out: dict[str, list[str]] = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        key, eq, value = part.partition("=")
        if not eq or not key.strip() or not value.strip():
            raise ModelError(f"{option}: {part!r} is not NAME=a,b,... (got {text!r})")
        out[key.strip()] = checks.split_list(value, f"{option} {key.strip()}=")
    return out


def add_parser(sub) -> None:
    p = sub.add_parser("verify", help="consistency checks of a model: pass/fail table with measured errors",
                       description=__doc__)
    add_subject_arguments(p)
    p.add_argument("--prosthesis", choices=sorted(PROSTHESES), default="paper", help="prosthetic elbow (subject)")
    p.add_argument("--wrist", action="store_true", help="elbow + wrist rotator prosthesis (subject)")
    p.add_argument("--urdf", metavar="PATH", help="verify this URDF instead of a subject's model "
                   "(the word human_description: example-robot-data's human, left elbow prosthesis, "
                   "toolkit.arm.human_description)")
    p.add_argument("--groups", metavar="SPEC", help="with --urdf: joint groups, "
                   "'trunk=j1,j2;shoulder=j3,j4,j5;prosthesis=j6' (default: the toolkit's joint names)")
    p.add_argument("--frames", metavar="SPEC", help="with --urdf: 'shoulder=F;elbow=F;hand=F' (default: same names)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR", type=checks.existing_folder,
                   help="with --urdf: a folder holding the packages of package:// mesh URIs (repeatable)")
    p.set_defaults(run=run)


def _model(args: argparse.Namespace):
    from toolkit.arm.model import ArmModel
    from toolkit.arm.prosthesis import Prosthesis

    if args.urdf is None:
        if args.groups or args.frames:
            raise ModelError("--groups and --frames apply to --urdf only")
        base = PROSTHESES[args.prosthesis]
        prosthesis = Prosthesis(**{**base.__dict__, "wrist": True}) if args.wrist else base
        subject = subject_from_args(args)
        what = f"subject {subject.name!r} ({subject.side}), {prosthesis.name}" + (" + wrist" if args.wrist else "")
        return ArmModel.from_subject(subject, prosthesis), what
    if args.urdf == "human_description" and not (args.groups or args.frames):
        from toolkit.arm.human_description import HUMAN_URDF, human_description_arm

        return human_description_arm(), f"example-robot-data human_description, left elbow ({HUMAN_URDF})"
    path = args.urdf
    groups = _pairs(args.groups, "--groups") if args.groups else None
    frames = {k: v[0] for k, v in _pairs(args.frames, "--frames").items()} if args.frames else None
    return ArmModel.from_urdf(path, groups=groups, frames=frames, package_dirs=args.package_dir), f"URDF {path}"


def run(args: argparse.Namespace) -> int:
    from toolkit.synergy import verify

    arm, what = _model(args)
    print(f"verifying {what}: {arm.nq} joints, prosthesis {', '.join(arm.groups['prosthesis'])}")
    checks = verify.verify(arm)
    print(verify.table(checks))
    failed = [c.name for c in checks if c.status == "FAIL"]
    if failed:
        print(f"FAILED: {', '.join(failed)}")
        return 1
    skipped = sum(c.status == "SKIP" for c in checks)
    print(f"all {sum(c.status == 'PASS' for c in checks)} checks passed" + (f" ({skipped} skipped)" if skipped else ""))
    return 0

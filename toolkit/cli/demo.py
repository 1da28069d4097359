"""``synergy demo``: the main job on the built-in default subject (what ``make demo`` runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.model import ArmModel
from toolkit.subject import DEFAULT_SUBJECT
from toolkit.urdf import write_urdf


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="build, simulate and preview the default subject", description=__doc__)
    p.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    # The demo regenerates its own outputs on every run: --force is implied inside its folder.
    urdf_path = write_urdf(DEFAULT_SUBJECT, out / "default_subject.urdf", force=True)
    model = ArmModel.from_subject(DEFAULT_SUBJECT)
    print(model.summary())
    print(f"\nwrote {urdf_path}")
    return 0

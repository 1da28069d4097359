"""``synergy preview``: one self-contained, offline HTML file (meshcat) showing a recorded VRProEP
trial or a simulated reach of a subject's arm model, animated at its real rate, or any URDF's
visual geometry (primitives and STL/DAE/OBJ meshes) moving through a joint sweep (``--urdf``).

``--simulate`` runs the ``planners`` package (imported here, inside ``run``, never by the
library: the CLI is the top layer)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from toolkit.arm.prosthesis import PAPER_ELBOW, VRPROEP_ELBOW
from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.cli.urdf import add_subject_arguments, subject_from_args
from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS

PROSTHESES = {"paper": PAPER_ELBOW, "vrproep": VRPROEP_ELBOW}


def add_parser(sub) -> None:
    p = sub.add_parser("preview", help="offline HTML preview of a trial or a simulated reach", description=__doc__)
    add_subject_arguments(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--trial", type=checks.path, metavar="TRIAL.csv", help="a VRProEP trial log (log frame, trackers)")
    src.add_argument("--simulate", metavar="TARGET", choices=TARGETS,
                     help=f"simulate a reach of the subject's model to a target ({', '.join(TARGETS)})")
    src.add_argument("--urdf", type=checks.path, metavar="PATH",
                     help="any URDF: its visual geometry through a joint sweep")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR", type=checks.existing_folder,
                   help="with --urdf: a folder holding the packages of package:// mesh URIs (repeatable; "
                   "example-robot-data's is always searched)")
    p.add_argument("--up", choices=("y", "z"), default="z",
                   help="with --urdf: the model's vertical axis (default z, ROS; y for example-robot-data's human)")
    p.add_argument("--duration", type=checks.sweep_seconds, default=4.0,
                   help="with --urdf: length of the sweep, 0.5..600 s (default 4)")
    p.add_argument("--modality", type=str.upper, choices=MODALITIES, default=None,
                   help="simulated user: AB, EP, TS (default) or JS (case-insensitive); with --trial, the "
                   "modality of a log outside the VRProEP folder layout")
    p.add_argument("--prosthesis", choices=sorted(PROSTHESES), default="paper",
                   help="prosthetic elbow of the simulated model (default: paper, 5..140 deg)")
    p.add_argument("--seed", type=checks.seed, default=None, help="seed of the simulated user's variability "
                   "(default: the nominal, noise-free user)")
    p.add_argument("-o", "--output", type=checks.path, required=True, help="output HTML file")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(run=run)


def _subject_given(args: argparse.Namespace) -> bool:
    return any(getattr(args, k) is not None for k in ("height", "upper_arm", "forearm", "hand", "user", "from_height"))


def _trial_subject(args: argparse.Namespace, trial_path: Path):
    """The subject for a recorded trial: from the options, else the trial's own userInfo.json."""
    if _subject_given(args):
        return subject_from_args(args), "options"
    from toolkit.recordings.subject_files import find_user_info, read_subject

    # <Subject>/{Data|Jacobian}/<Folder>/Motion/session_k/i_n.csv: the subject folder is 4 up.
    parents = trial_path.resolve().parents
    if len(parents) > 4:
        try:
            info = find_user_info(parents[4])
        except LogFormatError:
            pass
        else:
            return read_subject(info), str(info)
    raise SynergyInputError(f"--trial {trial_path}: no userInfo.json in the trial's subject folder; give the "
                            "subject (--user userInfo.json, --from-height H, or the four measurements)")


def run(args: argparse.Namespace) -> int:
    from toolkit.runtime.executor import import_guard

    out = checks.output_file(args.output)
    # The imports (meshcat, trimesh, pinocchio, casadi: seconds) run guarded: inside a C extension's
    # initialisation a Ctrl-C would be an ImportError, and trimesh's guarded optional imports
    # swallow it (the preview was written, exit 0); guarded, it interrupts (executor.import_guard).
    with import_guard():
        from toolkit.viz import scene, skeleton
    start = time.perf_counter()
    if args.urdf is not None:
        with import_guard():
            from toolkit.arm.loading import load_urdf_geometry

        model, visual = load_urdf_geometry(args.urdf, args.package_dir)
        sk = skeleton.urdf_skeleton(model, visual, up=args.up, duration=args.duration,
                                 label=f"{Path(args.urdf).name} ({model.name})")
        path = scene.export_skeleton(sk, out, force=args.force)
        what = f"URDF {args.urdf}: {visual.ngeoms} visual objects, {model.nq} joints swept over {args.duration:g} s"
    elif args.trial is not None:
        with import_guard():
            from toolkit.recordings.vrproep import read_trial

        trial_path = checks.input_file(args.trial, "--trial")
        trial = read_trial(trial_path, modality=args.modality)
        subject, source = _trial_subject(args, trial_path)
        path = scene.export_preview(subject, trial, out, force=args.force)
        what = (f"trial {trial_path} ({trial.modality}, target {trial.target}, {trial.n} samples, "
                f"{trial.t[-1] - trial.t[0]:.2f} s); subject {subject.name!r} from {source}")
    else:
        subject = subject_from_args(args)
        modality = args.modality or "TS"
        with import_guard():
            from planners.experiment import simulate_reach

        model, motion = simulate_reach(subject, modality, args.simulate, PROSTHESES[args.prosthesis], args.seed)
        path = scene.export_preview(model, motion, out, force=args.force)
        what = (f"simulated {modality} reach to {args.simulate} ({len(motion.t)} samples, "
                f"{motion.t[-1] - motion.t[0]:.2f} s); subject {subject.name!r}")
    size = path.stat().st_size
    print(one_line(f"wrote {path} ({size / 1e6:.2f} MB, {time.perf_counter() - start:.2f} s): {what}"))
    print("open it in a browser (works offline); add #t=SECONDS to the URL to pause at a time")
    return 0

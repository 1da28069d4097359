"""``synergy demo``: the main job on the built-in default subject (what ``make demo`` runs).

Builds the subject's URDF, simulates reaches to the Far target with the able-bodied reference and
the three prosthetic interfaces (TS, JS, EP), prints their metrics, writes the trials in the
VRProEP layout (so ``synergy analyze OUT/sim`` reads them), a 3-D preview of one TS reach and
the paper-style figures. The demo owns its output folder and rewrites it on every run.
"""

from __future__ import annotations

import argparse
import time

from toolkit.cli import checks


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="build, simulate and preview the default subject", description=__doc__)
    p.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    p.add_argument("--iterations", type=checks.count, default=10, help="reaches per modality (default 10)")
    p.add_argument("--seed", type=checks.seed, default=0, help="random seed (default 0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.executor import sigint_held

    # The imports (pinocchio, casadi, meshcat, trimesh, matplotlib: a second or two) run with Ctrl-C
    # held: inside a C extension's initialisation it would be an ImportError, and trimesh's guarded
    # optional imports swallow it; held, it interrupts right after the import.
    with sigint_held():
        from planners.experiment import run_experiment, simulate_reach, summary_row, summary_table
        from toolkit.io.vrproep import trial_path, write_subject, write_trial
        from toolkit.model import ArmModel
        from toolkit.subject import DEFAULT_SUBJECT
        from toolkit.urdf import write_urdf
        from toolkit.viz import export_preview, plot_trials

    out, subject = checks.output_folder(args.output), DEFAULT_SUBJECT

    start = time.perf_counter()
    urdf_path = write_urdf(subject, out / "default_subject.urdf", force=True)
    print(ArmModel.from_subject(subject).summary())

    trials = run_experiment([subject], ["far"], ["AB", "TS", "JS", "EP"], args.iterations, seed=args.seed,
                            processes=2)
    print(f"\nFar target, {args.iterations} simulated reaches per modality (seed {args.seed}):")
    print(summary_table([summary_row(t, subject) for t in trials]))

    data = out / "sim"
    write_subject(subject, data / "Raw" / subject.name / "userInfo.json", force=True)
    for tr in trials:
        write_trial(tr, trial_path(data, subject.name, tr.modality, tr.session, tr.iteration), force=True)
    model, motion = simulate_reach(subject, "TS", "far", seed=args.seed)
    preview = export_preview(model, motion, out / "preview.html", force=True)
    figures = plot_trials(trials, "far", out, force=True)

    print(f"\nwrote (in {time.perf_counter() - start:.1f} s):")
    print(f"  {urdf_path}  the default subject's model")
    print(f"  {data}/Raw/  {len(trials)} simulated trials in the VRProEP layout (synergy analyze {data} -o ...)")
    print(f"  {preview}  a TS reach to Far in 3-D: open it in a browser (works offline)")
    for path in figures.values():
        print(f"  {path}")
    return 0

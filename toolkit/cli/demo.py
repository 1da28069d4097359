"""``synergy demo``: the main job on the built-in default subject (what ``make demo`` runs).

Builds the subject's URDF, simulates reaches to the Far target with the able-bodied reference and
the three prosthetic interfaces (TS, JS, EP), prints their metrics, writes the trials in the
VRProEP layout (so ``synergy analyze OUT/sim`` reads them), a 3-D preview of one TS reach and
the paper-style figures. The outputs (``OUT/default_subject.urdf``, ``OUT/preview.html``, the
three figures and ``OUT/sim/Raw/<subject>``) are written aside and appear together, or (error,
Ctrl-C) not at all; an earlier run's need ``--force``, which replaces them as a set (no log of an
earlier run survives in ``OUT/sim/Raw/<subject>``; other files in ``OUT`` stay).
"""

from __future__ import annotations

import argparse
import time

from toolkit.cli import checks

URDF, PREVIEW = "default_subject.urdf", "preview.html"


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="build, simulate and preview the default subject", description=__doc__)
    p.add_argument("-o", "--output", type=checks.path, default="out", help="output folder (default: out)")
    p.add_argument("--iterations", type=checks.count, default=10, help="reaches per modality (default 10)")
    p.add_argument("--seed", type=checks.seed, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier demo's outputs in the folder (as a set; make demo passes it)")
    p.set_defaults(run=run)


def _refuse_existing(paths) -> None:
    from toolkit.errors import OutputExistsError

    for path in paths:
        if path.exists():
            raise OutputExistsError(f"{path}: exists; pass --force to replace the demo's outputs")


COLUMNS = (("t_f median (s)", "completion_time", 1.0, ".2f"), ("C7 median (mm)", "c7_displacement", 1e3, ".1f"),
           ("terminal error median (mm)", "terminal_error", 1e3, ".1f"))
"""The demo table's per-trial figures: column header (naming its one statistic), the
:class:`planners.summary.TrialSummary` field, scale to the unit shown, format."""


def _table(rows) -> str:
    """Per modality (in the order of ``rows``): the trials, the median of each of :data:`COLUMNS`,
    and for prosthetic trials the smallest clearance of the prosthesis from the body over the
    trials and how many had the hand enter it (``rows``: :func:`planners.summary.summary_row`)."""
    import numpy as np

    head = f"{'modality':<9}{'target':<7}{'trials':>7}" + "".join(f"{h:>{len(h) + 3}}" for h, *_ in COLUMNS)
    head += f"{'min clearance (mm)':>21}{'hand in body (trials)':>24}"
    lines = [head]
    for m in dict.fromkeys(r.modality for r in rows):
        group = [r for r in rows if r.modality == m]
        line = f"{m:<9}{group[0].target:<7}{len(group):>7}"
        for h, field, scale, fmt in COLUMNS:
            line += f"{float(np.median([getattr(r, field) for r in group])) * scale:>{len(h) + 3}{fmt}}"
        clears = [r.min_clearance for r in group if r.min_clearance is not None]
        if clears and len(clears) == len(group):
            line += f"{min(clears) * 1e3:>21.1f}{sum(bool(r.hand_enters_body) for r in group):>24d}"
        else:
            line += f"{'-':>21}{'-':>24}"
        lines.append(line)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from toolkit.runtime.executor import import_guard, sigint_held

    out = checks.output_folder(args.output)
    # The imports (pinocchio, casadi, meshcat, trimesh, matplotlib: a second or two) run guarded:
    # inside a C extension's initialisation a Ctrl-C would be an ImportError, and trimesh's guarded
    # optional imports swallow it; guarded, it interrupts (toolkit.runtime.executor.import_guard).
    with import_guard():
        from planners.experiment import run_experiment, simulate_reach
        from planners.summary import summary_row
        from toolkit.arm.model import ArmModel
        from toolkit.arm.subject import DEFAULT_SUBJECT
        from toolkit.arm.urdf import write_urdf
        from toolkit.io.atomic import publish_files, publish_tree, staged_output
        from toolkit.recordings.log_writer import write_trial
        from toolkit.recordings.subject_files import write_subject
        from toolkit.recordings.trial_files import trial_path
        from toolkit.viz import export_preview, plot_trials
        from toolkit.viz.plots import FIGURE_FILES

    subject = DEFAULT_SUBJECT
    names = [URDF, PREVIEW] + [f.format(target="far") for f in FIGURE_FILES.values()]
    data, tree = out / "sim", out / "sim" / "Raw" / subject.name
    if not args.force:  # fail before the work, not after
        _refuse_existing([out / n for n in names] + [tree])

    start = time.perf_counter()
    print(ArmModel.from_subject(subject).summary())
    with staged_output(out) as stage:
        files, staged_tree = stage / "files", stage / "sim" / "Raw" / subject.name
        files.mkdir()
        write_urdf(subject, files / URDF)
        trials = run_experiment([subject], ["far"], ["AB", "TS", "JS", "EP"], args.iterations, seed=args.seed,
                                processes=2)
        assert trials is not None  # no sink: the trials are returned
        print(f"\nFar target, {args.iterations} simulated reaches per modality (seed {args.seed}):")
        print(_table([summary_row(t, subject) for t in trials]))
        write_subject(subject, staged_tree / "userInfo.json")
        for tr in trials:
            write_trial(tr, trial_path(stage / "sim", subject.name, tr.modality, tr.session, tr.iteration))
        model, motion = simulate_reach(subject, "TS", "far", seed=args.seed)
        export_preview(model, motion, files / PREVIEW)
        plot_trials(trials, "far", files)
        with sigint_held():  # the files and the data set appear together: a Ctrl-C waits for the renames
            if not args.force:  # none appeared meanwhile
                _refuse_existing([out / n for n in names] + [tree])
            publish_tree(staged_tree, tree, force=args.force)
            publish_files(files, out, force=args.force)

    print(f"\nwrote (in {time.perf_counter() - start:.1f} s):")
    print(f"  {out / URDF}  the default subject's model")
    print(f"  {data}/Raw/  {len(trials)} simulated trials in the VRProEP layout (synergy analyze {data} -o ...)")
    print(f"  {out / PREVIEW}  a TS reach to Far in 3-D: open it in a browser (works offline)")
    for name in names[2:]:
        print(f"  {out / name}")
    return 0

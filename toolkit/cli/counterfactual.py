"""``synergy counterfactual``: what the planar and general task-space synergies would have done
with a recorded person's motion (reconstructed arm, open-loop replay from each switch-on) ->
stretches.csv, summary.csv and one figure per target."""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.protocol import MODALITIES

OUTPUTS = ("stretches.csv", "summary.csv")
PROSTHETIC = tuple(m for m in MODALITIES if m != "AB")
"""The modalities with a prosthetic interface (EP, TS, JS), in ``toolkit.protocol.MODALITIES`` order."""
SELECTION = ("subjects", "modalities", "sessions")
"""The options that choose trial logs within a data set folder."""


def add_parser(sub) -> None:
    p = sub.add_parser("counterfactual", help="replay recorded motion through other synergies (open loop)",
                       description=__doc__)
    p.add_argument("source", type=checks.path, metavar="TRIAL.csv|DATASET",
                   help="one VRProEP log, or a folder holding Raw/<S>/...")
    p.add_argument("--user", type=checks.path, metavar="USERINFO",
                   help="userInfo.json (default: Raw/<S>/userInfo.json of each trial)")
    p.add_argument("--synergy", type=checks.comma_list, default="planar,general,closed,target,wrist",
                   help="comma-separated list of planar, general, closed, target, wrist (default: all)")
    p.add_argument("--subjects", type=checks.comma_list, metavar="S1,S2,...",
                   help="comma-separated subject folders to include (data set; default all)")
    p.add_argument("--modalities", type=checks.comma_list, help="prosthetic modalities (data set; default TS,JS,EP)")
    p.add_argument("--sessions", type=checks.comma_list,
                   help="comma-separated sessions to include (data set; default: all)")
    p.add_argument("-o", "--output", type=checks.path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--skip-bad", action="store_true", help="leave out trials that fail (listed)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-cache", action="store_true", help="do not use the per-trial cache (DIR/.cache)")
    checks.add_processes_option(p)
    p.set_defaults(run=run)


def _user(path: Path, explicit: str | None) -> Path:
    from toolkit.errors import LogFormatError
    if explicit is not None:
        return Path(explicit)
    parents = path.resolve().parents
    candidate = parents[4] / "userInfo.json" if len(parents) > 4 else None
    if candidate is None or not candidate.is_file():
        raise LogFormatError(f"{path}: no --user given and no userInfo.json found at {candidate}")
    return candidate


def select_trials(root: Path, subjects: list[str] | None, modalities: list[str] | None,
                  sessions: list[str] | None) -> list:
    """The ``TrialFile``s of the data set ``root`` chosen by ``--subjects``, ``--modalities`` and
    ``--sessions`` (lists of the comma-separated values, ``None``: not given; by default every subject and session
    of the TS, JS and EP logs). Nothing named is dropped: a subject not in the data set is an error
    as in ``synergy analyze`` (``analysis.select_subjects``), and so is a modality or session with no
    log among the subjects (and modalities) chosen, or a named subject left without a log; each
    error names the option and the value and lists what there is."""
    from toolkit.analysis.subjects import select_subjects
    from toolkit.errors import LogFormatError
    from toolkit.recordings.counterfactual import CounterfactualError
    from toolkit.recordings.trial_files import find_trials

    files = select_subjects(find_trials(root), subjects, None)
    of = f" of subject(s) {', '.join(subjects)}" if subjects is not None else " in the data set"
    present = [m for m in PROSTHETIC if any(f.modality == m for f in files)]
    if modalities is None:
        wanted_m = list(PROSTHETIC)
    else:
        wanted_m = list(dict.fromkeys(m.upper() for m in modalities))
        if not wanted_m or not set(wanted_m) <= set(PROSTHETIC):
            raise CounterfactualError(f"--modalities: {','.join(modalities)!r}; accepted: TS, JS, EP (comma-separated)")
        missing = [m for m in wanted_m if m not in present]
        if missing:
            raise CounterfactualError(f"--modalities: no {', '.join(missing)} trial logs{of}; found "
                                      f"{', '.join(present) or 'no TS, JS or EP logs'}")
    files = [f for f in files if f.modality in wanted_m]
    mods = ", ".join(m for m in PROSTHETIC if m in wanted_m)
    if sessions is not None:
        try:
            wanted_k = list(dict.fromkeys(int(k) for k in sessions))
        except ValueError:
            raise CounterfactualError(f"--sessions: {','.join(sessions)!r} is not a comma-separated list of "
                                      "session numbers") from None
        have = sorted({f.session for f in files})
        unknown = [k for k in wanted_k if k not in have]
        if unknown:
            raise CounterfactualError(f"--sessions: no session {', '.join(map(str, unknown))} among the {mods} "
                                      f"trial logs{of}; found session(s) {', '.join(map(str, have)) or 'none'}")
        files = [f for f in files if f.session in wanted_k]
    if subjects is not None:
        empty = [n for n in dict.fromkeys(subjects) if not any(f.subject == n for f in files)]
        if empty:
            where = f" in session(s) {','.join(sessions)}" if sessions is not None else ""
            raise CounterfactualError(f"--subjects: {', '.join(empty)} has no {mods} trial logs{where}; found them "
                                      f"for {', '.join(dict.fromkeys(f.subject for f in files)) or 'no subject'}")
    if not files:
        raise LogFormatError(f"{root}: no {mods} trial logs match the selection")
    return files


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from planners.targets import target_position
    from toolkit.cli.analyze import progress_bar
    from toolkit.errors import LogFormatError, OutputExistsError
    from toolkit.io.atomic import publish_files, staged_output, write_atomic
    from toolkit.protocol import TARGETS
    from toolkit.recordings.counterfactual import SYNERGIES, CounterfactualError
    from toolkit.recordings.counterfactual_dataset import run_dataset
    from toolkit.recordings.counterfactual_summary import plot_paths, subject_summary, summary_table
    from toolkit.recordings.subject_files import read_subject
    from toolkit.recordings.trial_files import parse_trial_path

    synergies = args.synergy
    for s in synergies:
        if s not in SYNERGIES:
            raise CounterfactualError(f"--synergy: {s!r} is not one of {', '.join(SYNERGIES)}")
    inputs = {"TRIAL.csv|DATASET": checks.dataset_of(args.source) if Path(args.source).is_file() else args.source}
    if args.user is not None:
        inputs["--user"] = checks.input_file(args.user, "--user")
    checks.output_outside_input(args.output, inputs)
    out = checks.output_folder(args.output)
    planned = [out / n for n in OUTPUTS] + [out / f"paths_{t}.png" for t in TARGETS]
    existing = [p for p in planned if p.exists()]
    if existing and not args.force:
        raise OutputExistsError(f"{existing[0]}: exists; pass --force to overwrite")
    src = Path(args.source)
    if src.is_file():
        given = [f"--{o}" for o in SELECTION if getattr(args, o) is not None]
        if given:
            raise CounterfactualError(f"{', '.join(given)}: select{'s' if len(given) == 1 else ''} trial logs in a "
                                      f"data set folder; {src} is a single trial file (leave "
                                      f"{'it' if len(given) == 1 else 'them'} out, or give the data set folder)")
        files = [(str(src), str(_user(src, args.user)))]
    elif src.is_dir():
        files = [(str(f.path), str(_user(f.path, args.user)))
                 for f in select_trials(src, args.subjects, args.modalities, args.sessions)]
    else:
        raise LogFormatError(f"{src}: no such file or folder")
    # Targets from the subject's table (planners.targets), in the standing frame: the reconstruction's
    # model world, placed at the trial's first sample (toolkit.recordings.reconstruct).
    tables = {}
    for _, user in files:
        if user not in tables:
            subject = read_subject(user)
            tables[user] = {t: target_position(subject, t) for t in TARGETS}
    by_subject = {parse_trial_path(p).subject: tables[u] for p, u in files}
    rows, paths, bad = run_dataset(files, synergies, by_subject,
                                   cache_dir=None if args.no_cache else out / ".cache",
                                   progress=progress_bar() if len(files) > 1 else None,
                                   workers=args.processes)
    if bad and not args.skip_bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise CounterfactualError(bad[0][1] + more)
    for path, message in bad:
        print(f"skipped {path}: {message}", file=sys.stderr)
    if len(bad) == len(files):
        raise CounterfactualError(f"{src}: every selected trial log was bad ({len(bad)} skipped, listed above); "
                                  "nothing to replay")
    if not rows:
        raise CounterfactualError(f"{src}: no replayable enabled stretch in the selected trials")
    stretches = pd.DataFrame(rows)
    summary = subject_summary(rows)
    import matplotlib.pyplot as plt

    with staged_output(out) as stage:  # the outputs appear together, or (error, Ctrl-C) not at all
        write_atomic(stage / "stretches.csv", stretches.to_csv(index=False, float_format="%.6g"))
        write_atomic(stage / "summary.csv", summary.to_csv(index=False, float_format="%.6g"))
        for t in TARGETS:
            if not any(p["target"] == t for p in paths):
                continue
            fig = plot_paths(paths, t)
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=110)
            plt.close(fig)
            write_atomic(stage / f"paths_{t}.png", buf.getvalue())
        written = [out / n for n in OUTPUTS] + [out / f"paths_{t}.png" for t in TARGETS
                                                  if (stage / f"paths_{t}.png").exists()]
        publish_files(stage, out, force=args.force)
    print(summary_table(rows))
    for p in written:
        print(one_line(f"wrote {p}"))
    return 0

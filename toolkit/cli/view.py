"""``synergy view``: a live meshcat viewer on 127.0.0.1 playing a simulated reach, a recorded trial,
a counterfactual replay of one (the reconstructed person with a synergy's elbow) or any URDF's
joint sweep in real time. Prints the URL to open; Ctrl-C stops it and frees the ports (exit 0;
SIGTERM or SIGHUP stop it the same way, exit 143 or 129).

``--simulate`` runs the ``planners`` package (imported here, inside ``run``: the CLI is the top layer)."""

from __future__ import annotations

import argparse
import signal
import time
from pathlib import Path

from toolkit.cli import checks
from toolkit.cli.preview import PROSTHESES, _trial_subject
from toolkit.cli.urdf import add_subject_arguments, subject_from_args
from toolkit.errors import SynergyInputError
from toolkit.protocol import MODALITIES, TARGETS


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="live 3-D viewer (meshcat, 127.0.0.1 only) of a reach, a trial or a URDF",
                       description=__doc__)
    add_subject_arguments(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--simulate", metavar="TARGET", choices=TARGETS,
                     help=f"simulate a reach of the subject's model to a target ({', '.join(TARGETS)})")
    src.add_argument("--trial", type=checks.path, metavar="TRIAL.csv",
                     help="a recorded VRProEP trial log (trackers, rebuilt elbow)")
    src.add_argument("--urdf", type=checks.path, metavar="PATH",
                     help="any URDF: its visual geometry through a joint sweep")
    src.add_argument("--counterfactual", type=checks.path, metavar="TRIAL.csv",
                     help="a recorded TS/JS/EP trial, reconstructed, with the elbow a synergy would have "
                     "commanded (--synergy; open-loop replay of the person's motion)")
    p.add_argument("--synergy", choices=("planar", "general", "closed"), default="general",
                   help="with --counterfactual: the synergy replayed (default general)")
    p.add_argument("--modality", type=str.upper, choices=MODALITIES, default=None,
                   help="simulated user (default TS); with --trial, the modality of a log outside the layout")
    p.add_argument("--prosthesis", choices=sorted(PROSTHESES), default="paper", help="prosthetic elbow (simulation)")
    p.add_argument("--seed", type=checks.seed, default=None, help="seed of the simulated user's variability "
                   "(an integer >= 0; default: the nominal, noise-free user)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR", type=checks.existing_folder,
                   help="with --urdf: a folder holding the packages of package:// mesh URIs (repeatable)")
    p.add_argument("--up", choices=("y", "z"), default="z", help="with --urdf: the model's vertical axis (default z)")
    p.add_argument("--speed", type=checks.playback_speed, default=1.0,
                   help="playback speed, 0.01..100 (default 1 = real time)")
    p.add_argument("--loop", action="store_true", help="play over and over until Ctrl-C")
    p.add_argument("--port", type=checks.port, default=None,
                   help="web port on 127.0.0.1, 1024..65535 (default: first free from 7000)")
    p.add_argument("--stop-after", type=checks.seconds, default=None, metavar="SECONDS",
                   help="stop by itself after this many seconds (default: Ctrl-C; without --loop the last "
                   "frame stays on screen until then)")
    p.set_defaults(run=run)


def _scene(args: argparse.Namespace):
    from toolkit.viz import skeleton

    if args.urdf is not None:
        from toolkit.arm.loading import load_urdf_geometry

        model, visual = load_urdf_geometry(args.urdf, args.package_dir)
        return skeleton.urdf_skeleton(model, visual, up=args.up, label=Path(args.urdf).name), None, f"URDF {args.urdf}"
    if args.counterfactual is not None:
        from toolkit.recordings.counterfactual import counterfactual
        from toolkit.recordings.reconstruct import reconstruct
        from toolkit.recordings.vrproep import read_trial

        path = Path(args.counterfactual)
        trial = read_trial(path, modality=args.modality)
        subject, _ = _trial_subject(args, path)
        rec = reconstruct(trial, subject)
        cf = counterfactual(rec, [args.synergy])
        q = rec.q.copy()
        elbow = int(rec.model.idx_q("prosthesis")[0])
        starts, clearances = [], []
        for (_, name), stretch in cf.paths.items():
            if name == args.synergy:
                q[stretch.start:stretch.stop, elbow] = stretch.q_p[:, 0]
                starts.append(stretch.start)
                clearances.append(stretch.min_clearance)
        if not starts:
            raise SynergyInputError(f"--counterfactual {path}: no stretch could be replayed "
                                    f"({'; '.join(why for _, why in cf.skipped) or 'the interface is never on'})")
        sk = skeleton.model_skeleton(rec.model, trial.t, q, aim_index=min(starts) if args.synergy != "planar" else None)
        what = (f"counterfactual {args.synergy} on {path} ({trial.modality}, {len(starts)} stretch(es), open loop); "
                f"min clearance {min(clearances) * 1e3:.1f} mm")
        return sk, None, what
    if args.trial is not None:
        from toolkit.recordings.vrproep import read_trial

        trial = read_trial(Path(args.trial), modality=args.modality)
        subject, _ = _trial_subject(args, Path(args.trial))
        return skeleton.trial_skeleton(trial, subject), None, f"trial {args.trial} ({trial.modality}, {trial.target})"
    from planners.experiment import simulate_reach

    modality = args.modality or "TS"
    model, motion = simulate_reach(subject_from_args(args), modality, args.simulate, PROSTHESES[args.prosthesis],
                                   args.seed)
    aim = int(motion.switch_on[0]) if modality == "TS" and motion.switch_on else None
    sk = skeleton.model_skeleton(model, motion.t, motion.q, aim_index=aim, prosthetic=modality != "AB")
    info = motion.info
    clear = (f"; min clearance {info['min_clearance'] * 1e3:.0f} mm ({' vs '.join(info['clearance_pair'])})"
             f"{', HAND ENTERS THE BODY' if info['hand_enters_body'] else ''}") if "min_clearance" in info else ""
    return sk, {motion.target_name: motion.target}, f"simulated {modality} reach to {args.simulate}{clear}"


def run(args: argparse.Namespace) -> int:
    for option in ("trial", "counterfactual", "urdf"):
        if getattr(args, option) is not None:
            checks.input_file(getattr(args, option), f"--{option}")
    checks.free_port(args.port)
    from toolkit.viz.live import LiveViewer

    sk, targets, what = _scene(args)
    stopped: KeyboardInterrupt | None = None
    try:
        with LiveViewer(port=args.port) as viewer:  # closed (server stopped) however this block ends
            print(f"live viewer at {viewer.url} (127.0.0.1 only): {what}", flush=True)
            print("open it in a browser; Ctrl-C stops", flush=True)
            start = time.monotonic()
            viewer.play(sk, targets, speed=args.speed, loop=args.loop, duration=args.stop_after)
            # Without --loop the last frame stays up until --stop-after or Ctrl-C.
            while args.stop_after is None or time.monotonic() - start < args.stop_after:
                time.sleep(0.1 if args.stop_after is None else
                           max(0.0, min(0.1, args.stop_after - (time.monotonic() - start))))
    except KeyboardInterrupt as exc:  # Ctrl-C, the way to stop it; or SIGTERM, SIGHUP
        stopped = exc
    print("live viewer stopped; ports freed", flush=True)
    if stopped is not None and getattr(stopped, "signum", signal.SIGINT) != signal.SIGINT:
        raise stopped  # `kill`: exit 143 (SIGHUP 129) and its line, as every command
    return 0

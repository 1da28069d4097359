"""``synergy online``: run an elbow interface on a lab's live Lab Streaming Layer streams, publish
its reference as an LSL stream and record the session as VRProEP logs (``-o DIR``) that
``analyze``, ``replay`` and ``report`` read: one log per trial marked by ``--markers``, else per
trial where ``t`` starts again. Streams are named by ``--in`` (a name, a name prefix before
``-``, or a type); channels are found by their labels (the log's column names; the general
interface's joints by the model's joint names). The elbow is held, and the reason said, while an
input is stale, out of order or not finite. Ends when the streams end, after ``--duration``, or on
Ctrl-C/SIGTERM, then writes the session. Streams stay on this machine unless ``--network lab``."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import threading
import time
from pathlib import Path

from toolkit.cli import checks
from toolkit.cli.printing import one_line
from toolkit.cli.stream import add_network_option, sigterm_interrupts
from toolkit.errors import OutputExistsError, SynergyInputError


def add_parser(sub) -> None:
    p = sub.add_parser("online", help="run an interface on live LSL streams and record the session",
                       description=__doc__)
    p.add_argument("--interface", choices=("ts", "js", "ep", "general"), required=True,
                   help="the elbow interface (general: the frame-Jacobian synergy on joint-angle channels)")
    p.add_argument("--user", type=checks.path, metavar="USERINFO",
                   help="the subject's userInfo.json (needed but with --interface general --urdf and no -o)")
    p.add_argument("--urdf", type=checks.path, metavar="PATH",
                   help="with --interface general: the model to step (default: the subject's, from --user)")
    p.add_argument("--in", dest="inputs", action="append", required=True, metavar="N",
                   help="input streams: a name, a name prefix (N-...), or a type; repeat for more")
    p.add_argument("--markers", metavar="NAME",
                   help="a marker stream (trial_start [target] / trial_end): one session log per marked trial")
    p.add_argument("-o", "--output", type=checks.path, metavar="DIR",
                   help="write the session as VRProEP logs under DIR/Raw/<subject>/...")
    p.add_argument("--reference-out", type=checks.csv_path, metavar="FILE.csv",
                   help="also write t, qE, ref, enabled per step (as synergy replay -o)")
    p.add_argument("--duration", type=checks.seconds, metavar="S",
                   help="stop after S s (default: when the streams end)")
    p.add_argument("--timeout", type=checks.seconds, default=0.2, metavar="S",
                   help="an input silent this long is stale: the elbow is held (default 0.2)")
    p.add_argument("--wait", type=checks.seconds, default=10.0, metavar="S",
                   help="wait up to S s for the input streams to appear (default 10)")
    p.add_argument("--target", choices=("close", "mid", "far", "high"),
                   help="the reach target, when no stream carries it (channel loc)")
    p.add_argument("--out", default="synergy-online", metavar="NAME", help="the output stream's name")
    p.add_argument("--force", action="store_true", help="overwrite an existing --reference-out file")
    p.add_argument("--view", action="store_true",
                   help="watch the subject's model move in the live meshcat viewer (127.0.0.1 only; about 30 frames/s)")
    p.add_argument("--port", type=checks.port, default=None,
                   help="with --view: web port on 127.0.0.1 (default: first free from 7000)")
    add_network_option(p)
    p.set_defaults(run=run)


@contextlib.contextmanager
def _viewer(args: argparse.Namespace, subject, model):
    """``on_step`` for :func:`toolkit.streams.online.run_online` that shows the interface's posture
    (:meth:`Drive.posture <toolkit.streams.drive.Drive.posture>`) on the subject's model (the
    general interface's own model), or None without ``--view``. The frames are drawn in a thread
    of their own, about 30 a second: a frame is a round trip per mesh to the meshcat server, which
    the control loop never waits for (``on_step`` only hands the posture over)."""
    if not args.view:
        yield None
        return
    from toolkit.arm.model import ArmModel
    from toolkit.arm.prosthesis import VRPROEP_ELBOW
    from toolkit.viz.live import LiveViewer

    arm = model if model is not None else ArmModel.from_subject(subject, VRPROEP_ELBOW)
    q = arm.neutral()
    index = {name: int(arm.idx_q([name])[0]) for name in arm.joint_names}
    with LiveViewer(port=args.port) as viewer:
        viewer.display(arm.model, arm.visual_model, q)  # the meshes sent now, not at the first sample
        print(f"live viewer at {viewer.url} (127.0.0.1 only)", flush=True)
        posture: list[dict[str, float]] = []
        ready, done = threading.Event(), threading.Event()

        def draw() -> None:
            while not done.is_set():
                if not ready.wait(0.1):
                    continue
                ready.clear()
                for name, angle in posture[-1].items():
                    if name in index:
                        q[index[name]] = angle
                viewer.display(arm.model, arm.visual_model, q)
                time.sleep(1 / 30)

        last = [-math.inf]

        def show(drive) -> None:
            now = time.monotonic()
            if now - last[0] >= 1 / 30:
                last[0] = now
                posture[:] = [drive.posture()]
                ready.set()

        painter = threading.Thread(target=draw, name="synergy-viewer", daemon=True)
        painter.start()
        try:
            yield show
        finally:
            done.set()
            painter.join(5.0)


def run(args: argparse.Namespace) -> int:
    from toolkit.io.atomic import write_atomic
    from toolkit.recordings.subject_files import read_subject
    from toolkit.streams.drive import MODALITY
    from toolkit.streams.online import reference_csv, run_online
    from toolkit.streams.session import check_subject_files, write_session

    if args.urdf is not None and args.interface != "general":
        raise SynergyInputError(f"--urdf: the {args.interface} interface steps the subject's planar model (--user); "
                                "a URDF is read by --interface general only")
    if args.markers is not None and (not args.markers or any(c.isspace() for c in args.markers)):
        raise SynergyInputError(f"--markers: expected a stream name or type without spaces, got {args.markers!r}")
    if args.user is None and (args.interface != "general" or args.urdf is None or args.output is not None):
        raise SynergyInputError("--user: the subject's userInfo.json is needed (but with --interface general --urdf "
                                "and no -o)")
    user = checks.input_file(args.user, "--user") if args.user is not None else None
    subject = read_subject(user) if user is not None else None
    model = None
    if args.urdf is not None:
        from toolkit.streams.general import urdf_model

        model = urdf_model(checks.input_file(args.urdf, "--urdf"))
    if args.output is not None:
        assert subject is not None and user is not None
        checks.output_folder(args.output)
        check_subject_files(Path(args.output), subject, user)
    if args.reference_out is not None:
        checks.output_file(args.reference_out, "--reference-out")
        if Path(args.reference_out).exists() and not args.force:
            raise OutputExistsError(f"{args.reference_out}: exists; pass --force to overwrite")
    with sigterm_interrupts(), _viewer(args, subject, model) as show:
        result = run_online(args.interface, subject, args.inputs, model=model, markers=args.markers,
                            record=args.output is not None, duration=args.duration, timeout=args.timeout,
                            wait=args.wait, target=args.target, out_name=args.out, network=args.network,
                            say=lambda text: print(text, file=sys.stderr), on_step=show)
    if not result.reference:
        print("no sample was stepped: nothing to write")
        return 0
    if args.output is not None:
        assert subject is not None and user is not None
        modality = MODALITY[args.interface]
        if result.pieces == [] or not result.recorded:
            print("no trial was recorded: no session written")
        else:
            for path in write_session(args.output, result.recorded, modality, subject, user,
                                      subject.trial_side(modality), result.pieces):
                print(one_line(f"wrote {path}"))
    if args.reference_out is not None:
        print(one_line(f"wrote {write_atomic(args.reference_out, reference_csv(result), force=args.force)}"))
    return 0

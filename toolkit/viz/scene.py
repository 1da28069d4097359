"""meshcat previews without a server: a motion's scene (:mod:`toolkit.viz.skeleton`: the model's
own visual geometry or a stick figure, tracker markers for a recorded trial), targets, the aim
line and the hand trace, animated at the motion's real rate and exported as ONE self-contained
HTML file.

No meshcat server is started (its default HTTP server listens on every interface). Instead
the scene is written as meshcat's own command messages (:mod:`toolkit.viz.meshcat_commands`) and
embedded, base64-encoded, next to meshcat's bundled ``main.min.js`` (three.js included). The page
decodes and replays them synchronously; it loads nothing from the network.

Opening ``preview.html#t=1.5`` pauses the animation at t = 1.5 s; ``#legend=0`` hides the legend
(both used by the browser test, e.g. ``#t=1.5&legend=0``).
"""

from __future__ import annotations

import base64
import html
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from toolkit.arm.model import ArmModel
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.io.atomic import write_atomic
from toolkit.recordings.trial import Trial
from toolkit.viz.meshcat_commands import PreviewScene, build_scene
from toolkit.viz.skeleton import (
    AIM_COLOR,
    HUMAN_COLOR,
    LOG_TO_STANDING,
    PROSTHESIS_COLOR,
    TARGET_COLOR,
    TRACE_COLOR,
    TRACKER_COLOR,
    Body,
    Marker,
    Segment,
    Skeleton,
    model_skeleton,
    trial_skeleton,
)

with warnings.catch_warnings():
    # meshcat's package import loads its (unused) ZMQ server module, which warns about pyzmq.
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat

_MAIN_JS = Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"


def page_html(scene: PreviewScene, title: str = "synergy preview", legend: Sequence[tuple[str, int]] = ()) -> str:
    """Self-contained page: meshcat's bundled viewer inline, ``scene``'s commands base64 msgpack."""
    blobs = ",\n".join(f'"{base64.b64encode(p).decode("ascii")}"' for p in scene.packed())
    swatches = "".join(
        f'<div><span style="background:#{color:06x}"></span>{html.escape(name)}</div>' for name, color in legend)
    return _TEMPLATE.format(title=html.escape(title), mainminjs=_MAIN_JS.read_text(encoding="utf-8"),
                            commands=blobs, legend=swatches)


_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#legend {{ position: absolute; left: 8px; bottom: 8px; font: 12px sans-serif; color: #222;
  background: rgba(255,255,255,0.8); padding: 6px 8px; border-radius: 4px; }}
#legend span {{ display: inline-block; width: 10px; height: 10px; margin-right: 5px; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="legend"><b>{title}</b>{legend}</div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{commands}
];
function decodeBase64(s) {{
  var b = atob(s), a = new Uint8Array(b.length);
  for (var i = 0; i < b.length; i++) a[i] = b.charCodeAt(i);
  return a;
}}
// Replayed synchronously, in order: objects exist before the animation that targets them.
commands.forEach(function (c) {{ viewer.handle_command_bytearray(decodeBase64(c)); }});
(function () {{
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  if (m && viewer.animator.actions.length) {{
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(m[1]));
  }}
  if (/[#&]legend=0/.test(window.location.hash)) document.getElementById("legend").style.display = "none";
}})();
</script>
</body>
</html>
"""

LEGEND = (("human", HUMAN_COLOR), ("prosthesis", PROSTHESIS_COLOR), ("target", TARGET_COLOR),
          ("aim line", AIM_COLOR), ("hand trace", TRACE_COLOR), ("tracker", TRACKER_COLOR))


def _motion_skeleton(model, motion, aim_index: int | None) -> Skeleton:
    if isinstance(motion, Trial):
        subject = model.subject if isinstance(model, ArmModel) else model
        if subject is not None and not isinstance(subject, Subject):
            raise SynergyInputError(f"model: expected an ArmModel, a Subject or None, got {type(model).__name__}")
        return trial_skeleton(motion, subject)
    if not isinstance(model, ArmModel):
        raise SynergyInputError("model: a joint trajectory needs an ArmModel, got "
                                f"{type(model).__name__}")
    if isinstance(motion, tuple) and len(motion) == 2:
        t, q = motion
    elif hasattr(motion, "t") and hasattr(motion, "q"):
        t, q = motion.t, motion.q
    else:
        raise SynergyInputError("motion: expected a Trial, a (t, q) pair or an object with .t and .q, "
                                f"got {type(motion).__name__}")
    prosthetic = getattr(motion, "modality", None) != "AB"
    return model_skeleton(model, t, q, aim_index=aim_index, prosthetic=prosthetic)


def preview_html(model: ArmModel | Subject | None, motion, targets: Mapping[str, Sequence[float]] | None = None,
                 aim_index: int | None = None, title: str | None = None, targets_frame: str = "auto") -> str:
    """The preview page (HTML text) of ``motion``:

    - a :class:`Trial` (log frame) with ``model`` an ArmModel/Subject for the segment lengths
      (or None: trackers only); ``targets`` in the log frame unless ``targets_frame="standing"``;
    - joint angles on ``model`` (an ArmModel): a ``(t, q)`` pair or an object with ``.t`` (N,) s
      and ``.q`` (N, nq) rad; ``targets`` in the model's world (standing) frame; ``aim_index``
      is the switch-on sample whose shoulder-hand line is drawn (fixed in {R}). An object that
      also has ``.target`` (3,) / ``.target_name`` and ``.switch_on`` (a planner's ``Motion``)
      supplies the defaults of ``targets`` and ``aim_index``.
    """
    if not isinstance(motion, Trial):
        # A planner's motion (``planners.reach.Motion``) carries its target and switch-on samples.
        if targets is None and getattr(motion, "target", None) is not None:
            targets = {getattr(motion, "target_name", "target"): motion.target}
        if aim_index is None and getattr(motion, "modality", None) == "TS" and getattr(motion, "switch_on", None):
            aim_index = int(motion.switch_on[0])  # only the task-space synergy has an aim line
    sk = _motion_skeleton(model, motion, aim_index)
    if targets_frame not in ("auto", "log", "standing"):
        raise SynergyInputError(f"targets_frame: {targets_frame!r} is not one of auto, log, standing")
    tg = {k: np.asarray(v, dtype=float) for k, v in (targets or {}).items()}
    if isinstance(motion, Trial) and targets_frame in ("auto", "log"):
        tg = {k: LOG_TO_STANDING @ v if v.shape == (3,) else v for k, v in tg.items()}
    drawn: list[Segment | Marker | Body] = [*sk.segments, *sk.markers, *sk.bodies]
    colors = {c.color for c in drawn} | ({TARGET_COLOR} if tg else set()) | (
        {TRACE_COLOR} if sk.trace is not None else set())
    legend = [(name, c) for name, c in LEGEND if c in colors]
    return page_html(build_scene(sk, tg), title or f"synergy preview: {sk.label}", legend)


def export_preview(model: ArmModel | Subject | None, motion, path: str | Path, *,
                   targets: Mapping[str, Sequence[float]] | None = None, aim_index: int | None = None,
                   title: str | None = None, targets_frame: str = "auto", force: bool = False) -> Path:
    """Write :func:`preview_html` to ``path`` atomically (an existing file needs ``force``)."""
    return write_atomic(path, preview_html(model, motion, targets=targets, aim_index=aim_index, title=title,
                                           targets_frame=targets_frame), force=force)


def export_skeleton(skeleton: Skeleton, path: str | Path, *, targets: Mapping[str, Sequence[float]] | None = None,
                    title: str | None = None, force: bool = False) -> Path:
    """Write the preview page of a ready :class:`Skeleton` (e.g. of
    :func:`~toolkit.viz.skeleton.urdf_skeleton`) atomically."""
    legend = [("hand trace", TRACE_COLOR)] if skeleton.trace is not None else []
    page = page_html(build_scene(skeleton, targets), title or f"synergy preview: {skeleton.label}", legend)
    return write_atomic(path, page, force=force)

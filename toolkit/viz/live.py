"""Live meshcat viewer on the loopback interface: watch a model move while you work.

:class:`LiveViewer` starts meshcat's server as a child process with its web server AND its ZMQ
socket bound to 127.0.0.1 only (:mod:`toolkit.viz._meshcat_server`; meshcat's own
``meshcat-server`` listens on every interface), connects a ``meshcat.Visualizer`` to it, and
prints nothing: :attr:`LiveViewer.url` is the page to open. Two ways to draw:

- :meth:`LiveViewer.play`: a motion's scene (:class:`toolkit.viz.skeleton.Skeleton`, the same scene
  as the static preview: the model's geometry, aim line, target, hand trace, trackers) played in
  real time (``speed``, ``loop``), driven from Python frame by frame;
- :meth:`LiveViewer.display`: Pinocchio's ``MeshcatVisualizer`` on a model and its visual
  ``GeometryModel``, for poses set from a notebook or a script (``viewer.display(q)``).

Use it as a context manager, or call :meth:`LiveViewer.close`: the child is terminated and the
ports freed; the child also exits by itself when this process is gone.

    with LiveViewer() as viewer:
        print(viewer.url)
        viewer.play(model_skeleton(arm, t, q), speed=0.5, loop=True, duration=30)
"""

from __future__ import annotations

import contextlib
import io
import os
import selectors
import subprocess
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from toolkit.errors import SynergyInputError, ViewerError
from toolkit.viz.meshcat_commands import ROOT, build_scene
from toolkit.viz.skeleton import _STANDING_TO_DISPLAY, Skeleton

if TYPE_CHECKING:
    from pinocchio.visualize import MeshcatVisualizer

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import zmq

LOOPBACK = "127.0.0.1"
_SERVER = Path(__file__).with_name("_meshcat_server.py")
FPS = 30.0
"""Frames per second at which :meth:`LiveViewer.play` sends poses (samples in between are skipped)."""


def _check_port(name: str, port: int | None) -> int:
    if port is None:
        return 0
    if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 1024 <= port <= 65535:
        raise SynergyInputError(f"{name}: {port!r} is not a port number in 1024..65535")
    return int(port)


class _Raw:
    """A lowered meshcat command (a dict) in the shape ``ViewerWindow.send`` expects."""

    def __init__(self, data: dict) -> None:
        self.data = data

    def lower(self) -> dict:
        return self.data


class LiveViewer:
    """A meshcat server on 127.0.0.1 (web ``port``, ``zmq_port``: None = the first free ones
    from 7000 / 6000) and a client connected to it. A port given and in use raises
    :class:`ViewerError` naming it. ``timeout`` (s) bounds the start and every request."""

    def __init__(self, port: int | None = None, zmq_port: int | None = None, timeout: float = 20.0) -> None:
        web, zport = _check_port("port", port), _check_port("zmq_port", zmq_port)
        self.timeout = float(timeout)
        self.process = subprocess.Popen(
            [sys.executable, str(_SERVER), "--port", str(web), "--zmq-port", str(zport), "--parent", str(os.getpid())],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, bufsize=0,
            start_new_session=True,  # Ctrl-C reaches us only; close() stops the server in order
        )
        self._pin_viz: MeshcatVisualizer | None = None
        self.visualizer: meshcat.Visualizer | None = None
        try:
            lines = self._read_urls()
            self.zmq_url, self.url = lines["zmq_url"], lines["web_url"]
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
                self.visualizer = meshcat.Visualizer(zmq_url=self.zmq_url)
            sock = self.visualizer.window.zmq_socket
            sock.setsockopt(zmq.RCVTIMEO, int(self.timeout * 1000))
            sock.setsockopt(zmq.LINGER, 0)
        except BaseException:
            self.close()
            raise

    def _read_urls(self) -> dict[str, str]:
        """The server's ``key=value`` lines, read from the raw pipe (a buffered reader would hide
        lines already read from ``select``)."""
        out: dict[str, str] = {}
        deadline = time.monotonic() + self.timeout
        stdout = self.process.stdout
        assert stdout is not None  # opened with stdout=PIPE
        fd = stdout.fileno()
        sel = selectors.DefaultSelector()
        sel.register(fd, selectors.EVENT_READ)
        pending = b""
        try:
            while len(out) < 2:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ViewerError(f"meshcat server did not start within {self.timeout:g} s")
                if not sel.select(timeout=left):
                    continue
                chunk = os.read(fd, 4096)
                if not chunk:
                    raise ViewerError(f"meshcat server exited (status {self.process.wait(5)}) before it started")
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key == "error":
                        raise ViewerError(f"cannot start the live viewer: {value} (in use? choose another port)")
                    if key in ("zmq_url", "web_url"):
                        out[key] = value
        finally:
            sel.close()
        return out

    # --- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the server (terminate, then kill after 5 s) and free its ports. Idempotent."""
        if self.visualizer is not None:
            with contextlib.suppress(Exception):
                self.visualizer.window.zmq_socket.close(linger=0)
            self.visualizer = None
        proc = self.process
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if proc.stdout is not None:
            proc.stdout.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def pid(self) -> int:
        """Process id of the server (its sockets are all on 127.0.0.1)."""
        return self.process.pid

    # --- drawing --------------------------------------------------------------------------------
    def send(self, command: dict) -> None:
        """Send one lowered meshcat command; :class:`ViewerError` if the server does not answer."""
        if self.visualizer is None:
            raise ViewerError("the live viewer is closed")
        try:
            self.visualizer.window.send(_Raw(command))
        except zmq.error.Again:
            raise ViewerError(f"meshcat server at {self.zmq_url} did not answer within {self.timeout:g} s") from None

    def show(self, skeleton: Skeleton, targets: Mapping[str, Sequence[float]] | None = None) -> _Player:
        """Replace the scene by ``skeleton`` (at its first sample); returns the player of its frames."""
        self.send({"type": "delete", "path": ROOT})
        commands = build_scene(skeleton, targets).commands
        for c in commands:
            if c["type"] != "set_animation":
                self.send(c)
        return _Player(self, commands)

    def play(self, skeleton: Skeleton, targets: Mapping[str, Sequence[float]] | None = None,
             speed: float = 1.0, loop: bool = False, duration: float | None = None) -> float:
        """Show ``skeleton`` and play it in real time at ``speed`` (2 = twice as fast), once or,
        with ``loop``, over and over, for at most ``duration`` s of wall time (None: once, or
        forever when looping). Returns the wall time played, s."""
        if not (isinstance(speed, (int, float)) and np.isfinite(speed) and 0.01 <= speed <= 100):
            raise SynergyInputError(f"speed: {speed!r} is outside 0.01..100")
        if duration is not None and not (np.isfinite(duration) and duration >= 0):
            raise SynergyInputError(f"duration: {duration!r} must be a finite number of seconds >= 0")
        return self.show(skeleton, targets).run(speed, loop, duration)

    def display(self, model: pin.Model, visual_model: pin.GeometryModel, q, up: str = "y") -> None:
        """Draw ``model`` at ``q`` through Pinocchio's ``MeshcatVisualizer`` (loaded on first call;
        ``up``: the model's vertical axis, ``"y"`` for the toolkit's models, ``"z"`` for ROS).
        It sends DAE files as they are, which meshcat's viewer misdraws for some (the UR5's);
        :meth:`play` draws meshes from coal's triangles instead. :class:`ViewerError` once closed."""
        from pinocchio.visualize import MeshcatVisualizer

        if self.visualizer is None:  # else pinocchio would start a meshcat server of its own
            raise ViewerError("the live viewer is closed")
        if self._pin_viz is None or self._pin_viz.model is not model:
            viz = MeshcatVisualizer(model, visual_model, visual_model)
            viz.initViewer(viewer=self.visualizer)
            viz.loadViewerModel(rootNodeName="pinocchio")
            turn = np.eye(4)
            if up == "y":
                turn[:3, :3] = _STANDING_TO_DISPLAY
            self.visualizer["pinocchio"].set_transform(turn)
            self._pin_viz = viz
        self._pin_viz.display(np.asarray(q, dtype=float))


class _Player:
    """The frames of a scene's animation clip, sent as poses at wall-clock times."""

    def __init__(self, viewer: LiveViewer, commands: list[dict]) -> None:
        self.viewer = viewer
        initial = {c["path"]: np.array(c["matrix"], dtype=float).reshape(4, 4).T
                   for c in commands if c["type"] == "set_transform"}
        anim = [c for c in commands if c["type"] == "set_animation"]
        self.tracks = []
        self.end = 0.0
        for a in (anim[0]["animations"] if anim else []):
            path, tracks = a["path"], {tr["name"]: tr["keys"] for tr in a["clip"]["tracks"]}
            m0 = initial.get(path, np.eye(4))
            scale0 = np.linalg.norm(m0[:3, :3], axis=0)
            entry = {"path": path, "scale0": scale0}
            for name, keys in tracks.items():
                times = np.array([k["time"] for k in keys], dtype=float)
                entry[name] = (times, [k["value"] for k in keys])
                self.end = max(self.end, float(times[-1]))
            self.tracks.append(entry)

    @staticmethod
    def _at(track, t: float):
        times, values = track
        return values[max(int(np.searchsorted(times, t, side="right")) - 1, 0)]

    def frame(self, t: float) -> None:
        """Send every moving node's pose (and visibility) at scene time ``t`` (s)."""
        for e in self.tracks:
            if ".position" in e:
                pos = self._at(e[".position"], t)
                x, y, z, w = self._at(e[".quaternion"], t) if ".quaternion" in e else (0.0, 0.0, 0.0, 1.0)
                scale = np.asarray(self._at(e[".scale"], t)) if ".scale" in e else e["scale0"]
                m = np.eye(4)
                m[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix() * scale
                m[:3, 3] = pos
                self.viewer.send({"type": "set_transform", "path": e["path"],
                                  "matrix": [float(v) for v in m.T.ravel()]})
            if ".visible" in e:
                self.viewer.send({"type": "set_property", "path": e["path"], "property": "visible",
                                  "value": bool(self._at(e[".visible"], t))})

    def run(self, speed: float = 1.0, loop: bool = False, duration: float | None = None) -> float:
        start = time.monotonic()
        while True:
            wall = time.monotonic() - start
            if duration is not None and wall >= duration:
                break
            t = wall * speed
            if t > self.end:
                if not loop:
                    self.frame(self.end)
                    break
                t %= self.end if self.end > 0 else 1.0
            self.frame(t)
            time.sleep(max(0.0, 1.0 / FPS - (time.monotonic() - start - wall)))
        return time.monotonic() - start


def view_motion(skeleton: Skeleton, targets=None, speed: float = 1.0, loop: bool = False,
                duration: float | None = None, port: int | None = None) -> None:
    """Start a :class:`LiveViewer`, print its URL, play ``skeleton`` and stop (ports freed) when
    done, after ``duration`` s, or on Ctrl-C."""
    with LiveViewer(port=port) as viewer:
        print(f"live viewer: {viewer.url}", flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            viewer.play(skeleton, targets, speed=speed, loop=loop, duration=duration)

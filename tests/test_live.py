"""Live viewer: its server listens on 127.0.0.1 only, a port in use is a clear error, closing (or
Ctrl-C on ``synergy view``) stops the server and frees its ports. Everything here is bounded in
time and uses loopback addresses only."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from tests.conftest import ROOT
from toolkit.arm.model import ArmModel
from toolkit.cli import main
from toolkit.errors import ViewerError
from toolkit.viz import skeleton
from toolkit.viz.live import LiveViewer


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def can_bind(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def listening(pids) -> list[tuple[str, int]]:
    out = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.append((c.laddr.ip, c.laddr.port))
    return out


def test_every_listening_socket_of_the_server_is_on_loopback_and_close_frees_them():
    before = set(listening([os.getpid()]))
    viewer = LiveViewer(port=free_port())
    try:
        assert set(listening([os.getpid()])) == before  # the client side only connects
        sockets = listening([viewer.pid])
        assert len(sockets) == 2, sockets  # the web server and the ZMQ socket
        assert all(ip == "127.0.0.1" for ip, _ in sockets), sockets
        assert viewer.url.startswith("http://127.0.0.1:") and viewer.zmq_url.startswith("tcp://127.0.0.1:")
        ports = [p for _, p in sockets]
        assert not any(can_bind(p) for p in ports)
    finally:
        viewer.close()
    assert not psutil.pid_exists(viewer.pid) or psutil.Process(viewer.pid).status() == psutil.STATUS_ZOMBIE
    assert all(can_bind(p) for p in ports)


def test_a_port_in_use_is_a_clear_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ViewerError, match=f"web port {port} on 127.0.0.1: Address already in use"):
            LiveViewer(port=port)
        assert main(["view", "--urdf", str(ROOT / "urdf" / "default_subject.urdf"), "--up", "y",
                     "--port", str(port), "--stop-after", "1"]) == 2


def test_play_runs_at_the_requested_speed_and_stops_by_itself():
    arm = ArmModel.from_subject()
    t = np.arange(0.0, 1.0 + 1e-9, 1 / 90)
    q = np.tile(arm.neutral(), (t.size, 1))
    q[:, arm.idx_q("shoulder_flexion")] = np.linspace(0.0, 1.0, t.size)[:, None]
    with LiveViewer() as viewer:
        wall = viewer.play(skeleton.model_skeleton(arm, t, q), speed=2.0)
        assert 0.45 < wall < 1.5
        looped = viewer.play(skeleton.model_skeleton(arm, t, q), speed=4.0, loop=True, duration=0.8)
        assert 0.75 < looped < 1.6  # bounded by duration, not by the loop


def test_ctrl_c_stops_synergy_view_and_frees_its_ports():
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "toolkit.cli", "view", "--urdf", str(ROOT / "urdf" /
                             "default_subject.urdf"), "--up", "y", "--loop", "--port", str(port),
                             "--stop-after", "60"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        line = ""
        while "live viewer at" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}/static/" in line
        children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        assert children and all(ip == "127.0.0.1" for ip, _ in listening(children))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert "stopped; ports freed" in out and "Traceback" not in err
    assert not any(psutil.pid_exists(c) and psutil.Process(c).status() != psutil.STATUS_ZOMBIE for c in children)
    assert can_bind(port)


def test_display_draws_every_visual_object_through_pinocchios_meshcat_visualizer():
    import base64
    import re

    import umsgpack

    arm = ArmModel.from_subject()
    with LiveViewer() as viewer:
        viewer.display(arm.model, arm.visual_model, arm.neutral())
        page = viewer.visualizer.window.get_scene()  # the server's scene tree, as meshcat commands
    drawn = set()
    for blob in re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', page):
        try:  # the viewer's own blobs (e.g. meshcat's bundled assets) are not all msgpack maps
            c = umsgpack.unpackb(base64.b64decode(blob))
        except umsgpack.UnpackException:
            continue
        if isinstance(c, dict) and c.get("type") == "set_object":
            drawn.add(c["path"].rsplit("/", 1)[-1])
    assert {o.name for o in arm.visual_model.geometryObjects} <= drawn


def test_synergy_view_plays_a_recorded_trial_and_its_counterfactual_and_stops_by_itself(capsys):
    from tests.conftest import DATA

    trial = DATA / "vrproep" / "Raw" / "S1" / "Data" / "Jac" / "Motion" / "session_3" / "i_1.csv"
    assert main(["view", "--trial", str(trial), "--speed", "4", "--stop-after", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "live viewer at http://127.0.0.1:" in out and "ports freed" in out
    assert main(["view", "--counterfactual", str(trial), "--synergy", "planar", "--speed", "4",
                 "--stop-after", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "counterfactual planar" in out and "min clearance" in out and "ports freed" in out

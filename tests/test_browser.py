"""The exported preview in a real browser: headless Chromium opens the file, draws the arm (the
model's own geometry, for the toolkit's model, example-robot-data's human with its meshes and a
UR5, against an empty twin of the same page), the animation moves, the page requests nothing from
the network; and the live viewer's page, loaded from its 127.0.0.1 URL, shows the model.

Needs ``/usr/bin/chromium`` (Debian package ``chromium``): skipped with a reason when absent,
failed instead when the ``CI`` environment variable is set. No server is started: the page is
opened as ``file://``. One Chromium, a child process driven over the DevTools protocol on a pipe
(no port), takes the module's screenshots, each in a tab of its own, as ``--screenshot
--virtual-time-budget`` takes them (the same pixels); the network checks run a Chromium of their
own with ``--log-net-log``. Every Chromium is waited for (killed on timeout).
"""

from __future__ import annotations

import base64
import json
import os
import re
import select
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from tests.conftest import DATA
from toolkit.arm.loading import example_robot_data_dir, load_urdf_geometry
from toolkit.arm.model import ArmModel
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.recordings.subject_files import read_subject
from toolkit.recordings.vrproep import read_trial
from toolkit.viz import meshcat_commands, scene, skeleton
from toolkit.viz.live import LiveViewer

pytestmark = pytest.mark.browser

S1 = DATA / "vrproep" / "Raw" / "S1"
SIZE = (800, 600)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--mute-audio"]


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but no Chromium is installed (.ci/run installs the Debian package `chromium`)")
        pytest.skip("no headless browser: install the Debian package `chromium` to run the browser tests")
    return path


class Browser:
    """A headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
    commands on its fd 3, replies and events on its fd 4, JSON messages ending in NUL)."""

    TIMEOUT = 90.0
    """Seconds a screenshot may take before the test fails (and Chromium is killed)."""

    def __init__(self, path: str, profile: Path) -> None:
        commands_r, commands_w = os.pipe()
        replies_r, replies_w = os.pipe()

        def pipes() -> None:  # in the child, before exec: its fds 3 and 4
            os.dup2(commands_r, 3)
            os.dup2(replies_w, 4)

        self.proc = subprocess.Popen([path, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe",
                                      "about:blank"], pass_fds=(3, 4), preexec_fn=pipes,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(commands_r)
        os.close(replies_w)
        self.commands, self.replies = commands_w, replies_r
        self.pending, self.events, self.last_id = b"", [], 0

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self.pending:
            left = deadline - time.monotonic()
            assert left > 0 and select.select([self.replies], [], [], left)[0], "Chromium did not answer in time"
            chunk = os.read(self.replies, 1 << 20)
            assert chunk, "Chromium closed its DevTools pipe"
            self.pending += chunk
        message, self.pending = self.pending.split(b"\0", 1)
        return json.loads(message)

    def send(self, method: str, session: str | None = None, deadline: float | None = None, **params) -> dict:
        """The result of one DevTools command (events that arrive meanwhile are kept)."""
        self.last_id += 1
        message = {"id": self.last_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self.commands, json.dumps(message).encode() + b"\0")
        deadline = deadline if deadline is not None else time.monotonic() + self.TIMEOUT
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self.last_id:
                assert "error" not in reply, (method, reply["error"])
                return reply["result"]
            self.events.append(reply)

    def wait_for(self, event: str, session: str, deadline: float) -> None:
        while not any(e.get("method") == event and e.get("sessionId") == session for e in self.events):
            self.events.append(self._message(deadline))
        self.events = [e for e in self.events if e.get("sessionId") != session]

    def capture(self, url: str, out: Path) -> np.ndarray:
        """RGB screenshot (H, W, 3) of ``url`` in a new tab of ``SIZE``, after its load and then 3 s
        of virtual time (what ``--virtual-time-budget=3000`` waits for); also written to ``out``."""
        deadline = time.monotonic() + self.TIMEOUT
        tab = self.send("Target.createTarget", deadline=deadline, url="about:blank")["targetId"]
        session = self.send("Target.attachToTarget", deadline=deadline, targetId=tab, flatten=True)["sessionId"]
        self.send("Emulation.setDeviceMetricsOverride", session, deadline, width=SIZE[0], height=SIZE[1],
                  deviceScaleFactor=1, mobile=False)
        self.send("Page.enable", session, deadline)
        self.send("Page.navigate", session, deadline, url=url)
        self.wait_for("Page.loadEventFired", session, deadline)
        self.send("Emulation.setVirtualTimePolicy", session, deadline, policy="pauseIfNetworkFetchesPending",
                  budget=3000)
        self.wait_for("Emulation.virtualTimeBudgetExpired", session, deadline)
        png = self.send("Page.captureScreenshot", session, deadline, format="png")["data"]
        self.send("Target.closeTarget", deadline=deadline, targetId=tab)
        out.write_bytes(base64.b64decode(png))
        return np.asarray(Image.open(out).convert("RGB"))

    def close(self) -> None:
        try:
            self.send("Browser.close", deadline=time.monotonic() + 10)
            self.proc.wait(timeout=30)
        except (AssertionError, OSError, subprocess.TimeoutExpired):
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            os.close(self.commands)
            os.close(self.replies)


@pytest.fixture(scope="module")
def browser(chromium, tmp_path_factory):
    """The module's one Chromium (:class:`Browser`)."""
    running = Browser(chromium, tmp_path_factory.mktemp("chromium") / "profile")
    yield running
    running.close()


def screenshot(browser: Browser, page: Path, out: Path, fragment: str = "") -> np.ndarray:
    """RGB screenshot (H, W, 3) of ``page`` opened as file://, after 3 s of virtual time."""
    return browser.capture(page.resolve().as_uri() + fragment, out)


def screenshots(browser: Browser, shots: list[tuple]) -> list[np.ndarray]:
    """:func:`screenshot` of each ``(page, out, fragment)``."""
    return [screenshot(browser, page, out, fragment) for page, out, fragment in shots]


def net_logged_screenshot(chromium: str, page: Path, out: Path, net_log: Path, fragment: str = "") -> None:
    """A Chromium of its own takes the screenshot of ``page`` (``--screenshot``, 3 s of virtual
    time) and logs its network activity to ``net_log``."""
    args = [chromium, *FLAGS, f"--user-data-dir={out.parent / ('profile_' + out.stem)}", f"--screenshot={out}",
            f"--window-size={SIZE[0]},{SIZE[1]}", "--virtual-time-budget=3000", f"--log-net-log={net_log}"]
    run = subprocess.Popen([*args, page.resolve().as_uri() + fragment], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        run.wait(timeout=90)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert out.exists(), f"Chromium wrote no screenshot of {page}"


def hue_mask(img: np.ndarray, color: int, tol_deg: float = 12.0, min_sat: float = 0.45) -> np.ndarray:
    """Pixels whose hue is within ``tol_deg`` of ``color``'s, saturated and not dark: the colour
    under any shading of the scene's lights."""
    hsv = np.asarray(Image.fromarray(img).convert("HSV"), dtype=float)
    ref = np.asarray(Image.new("RGB", (1, 1), f"#{color:06x}").convert("HSV"), dtype=float)[0, 0]
    dh = np.abs(hsv[..., 0] - ref[0])
    dh = np.minimum(dh, 256 - dh) * 360 / 256
    return (dh < tol_deg) & (hsv[..., 1] > min_sat * 255) & (hsv[..., 2] > 0.25 * 255)


def page_requests(net_log: Path) -> list[str]:
    """URLs of network requests started on behalf of the page (not Chromium's own background
    requests, whose initiator is "not an origin")."""
    log = json.loads(net_log.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    urls = []
    for ev in log["events"]:
        p = ev.get("params", {})
        if ev["type"] == start and p.get("initiator") != "not an origin" and "url" in p:
            if p["url"].split(":", 1)[0] in ("http", "https", "ws", "wss", "ftp"):
                urls.append(p["url"])
    return urls


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    model = ArmModel.from_subject(DEFAULT_SUBJECT)
    t = np.arange(0, 1.5 + 1e-9, 1 / 90)
    s = t / t[-1]
    q = np.tile(model.neutral(), (t.size, 1))
    j = {name: k for k, name in enumerate(model.joint_names)}
    q[:, j["shoulder_flexion"]] = np.radians(10 + 75 * s)
    q[:, j["elbow_flexion"]] = np.radians(90 - 80 * s)
    q[:, j["trunk_flexion"]] = np.radians(15 * s)
    out = tmp_path_factory.mktemp("browser")
    page = scene.export_preview(model, (t, q), out / "preview.html", targets={"far": model.hand_position(q[-1])},
                                aim_index=20)
    return out, page


def test_arm_is_drawn_and_two_animation_frames_differ(browser, simulated):
    out, page = simulated
    first, last = screenshots(browser, [(page, out / "t0.png", "#t=0&legend=0"),
                                         (page, out / "t1.png", "#t=1.5&legend=0")])
    assert first.shape == last.shape == (SIZE[1], SIZE[0], 3)
    for img in (first, last):
        prosthesis = hue_mask(img, skeleton.PROSTHESIS_COLOR)
        human = hue_mask(img, skeleton.HUMAN_COLOR)
        assert prosthesis.sum() > 1500, f"prosthesis pixels: {prosthesis.sum()}"
        assert human.sum() > 10000, f"human pixels: {human.sum()}"
    # The prosthetic forearm swings from hanging at 90 deg to reaching forward: its pixels move up.
    rows = [np.nonzero(hue_mask(img, skeleton.PROSTHESIS_COLOR))[0].mean() for img in (first, last)]
    assert rows[0] - rows[1] > 10, rows
    assert np.abs(first.astype(int) - last.astype(int)).sum(axis=2).astype(bool).sum() > 3000
    # Before switch-on the aim line is hidden; at the end it is drawn.
    assert hue_mask(first, skeleton.AIM_COLOR, tol_deg=6, min_sat=0.6).sum() < 20
    assert hue_mask(last, skeleton.AIM_COLOR, tol_deg=6, min_sat=0.6).sum() > 100


def test_recorded_trial_shows_trackers_and_prosthesis(browser, tmp_path):
    trial = read_trial(S1 / "Data" / "Jac" / "Motion" / "session_3" / "i_1.csv")
    page = scene.export_preview(read_subject(S1 / "userInfo.json"), trial, tmp_path / "rec.html")
    img = screenshot(browser, page, tmp_path / "rec.png", "#t=3&legend=0")
    assert hue_mask(img, skeleton.TRACKER_COLOR).sum() > 300
    assert hue_mask(img, skeleton.PROSTHESIS_COLOR).sum() > 800


def test_exported_page_makes_no_network_request(chromium, simulated, tmp_path):
    out, page = simulated
    log = tmp_path / "net.json"
    net_logged_screenshot(chromium, page, tmp_path / "net.png", log, "#t=0.5")
    assert page_requests(log) == []


def test_network_check_catches_a_page_that_fetches(chromium, tmp_path):
    # Control: the same check must see requests of a page that makes them (loopback discard
    # port, nothing listens: no traffic leaves the machine).
    page = tmp_path / "fetches.html"
    page.write_text('<html><body><img src="http://127.0.0.1:9/x.png">'
                    '<script>fetch("https://127.0.0.1:9/y").catch(() => 0)</script></body></html>')
    log = tmp_path / "net.json"
    net_logged_screenshot(chromium, page, tmp_path / "fetches.png", log)
    assert set(page_requests(log)) == {"http://127.0.0.1:9/x.png", "https://127.0.0.1:9/y"}


# --- the model's own geometry, any URDF, and the live viewer ------------------------------------

ROBOTS = example_robot_data_dir() / "example-robot-data" / "robots"


def empty_twin(page: str) -> str:
    """The same page without the model's geometry objects (commands under /meshcat/preview/model/)."""
    block = re.search(r"var commands = \[(.*?)\];", page, re.S)
    kept = [b for b in re.findall(r'"([A-Za-z0-9+/=]+)"', block.group(1))
            if not umsgpack.unpackb(base64.b64decode(b)).get("path", "").startswith("/meshcat/preview/model/")]
    assert len(kept) < len(re.findall(r'"([A-Za-z0-9+/=]+)"', block.group(1)))
    return page[:block.start(1)] + "\n" + ",\n".join(f'"{b}"' for b in kept) + "\n" + page[block.end(1):]


def drawn_mask(browser: Browser, page_text: str, out: Path, name: str, fragment: str,
               also: tuple = ()) -> tuple[np.ndarray, list[np.ndarray]]:
    """Pixels (H, W) that differ between the page and its empty twin, and the screenshots of the
    ``also`` shots (as for :func:`screenshots`), taken beside them."""
    page, twin = out / f"{name}.html", out / f"{name}_twin.html"
    page.write_text(page_text)
    twin.write_text(empty_twin(page_text))
    a, b, *others = screenshots(browser, [(page, out / f"{name}.png", fragment),
                                           (twin, out / f"{name}_twin.png", fragment), *also])
    return np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30, others


def test_toolkit_preview_draws_the_models_geometry_against_an_empty_twin(browser, simulated):
    out, page = simulated
    twin = out / "twin.html"
    twin.write_text(empty_twin(page.read_text()))
    shot = out / "t0.png"  # taken by test_arm_is_drawn_... when it ran first
    drawn = (np.asarray(Image.open(shot).convert("RGB")) if shot.exists()
             else screenshot(browser, page, shot, "#t=0&legend=0")).astype(int)
    empty = screenshot(browser, twin, out / "twin.png", "#t=0&legend=0").astype(int)
    assert (np.abs(drawn - empty).sum(axis=2) > 30).sum() > 10000
    assert hue_mask(empty.astype(np.uint8), skeleton.PROSTHESIS_COLOR).sum() < 20


def _urdf_page(model, geom, up: str, color: int | None = None) -> str:
    t = np.array([0.0, 1.0])
    q = np.tile(np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit), (2, 1))
    sk = skeleton.urdf_skeleton(model, geom, t, q, up=up)
    for body in sk.bodies if color is not None else ():
        body.color = color
    return scene.page_html(meshcat_commands.build_scene(sk), model.name)


def test_static_preview_of_human_description_draws_its_stl_meshes(browser, tmp_path):
    model, visual = load_urdf_geometry(ROBOTS / "human_description/robots/human.urdf")
    mask, _ = drawn_mask(browser, _urdf_page(model, visual, "y"), tmp_path, "human", "#legend=0")
    assert mask.sum() > 3000, f"{mask.sum()} pixels drawn by the model"


def test_static_preview_of_a_ur5_draws_its_dae_meshes_where_its_collision_meshes_are(browser, tmp_path):
    """Drawn in one strong colour, the UR5's DAE visuals differ from an empty twin of the page and
    cover about the same pixels as its STL collision meshes (same pose, same camera): every part
    is drawn, where it belongs."""
    path = ROBOTS / "ur_description/urdf/ur5_robot.urdf"
    model, visual = load_urdf_geometry(path)
    collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, package_dirs=[str(example_robot_data_dir())])
    page = tmp_path / "ur5_collision.html"
    page.write_text(_urdf_page(model, collision, "z", skeleton.AIM_COLOR))
    also = [(page, tmp_path / "ur5_collision.png", "#legend=0")]
    drawn, (collision_shot,) = drawn_mask(browser, _urdf_page(model, visual, "z", skeleton.AIM_COLOR), tmp_path,
                                          "ur5", "#legend=0", also=also)
    assert drawn.sum() > 3000, f"{drawn.sum()} pixels drawn by the model"
    visual_mask = hue_mask(np.asarray(Image.open(tmp_path / "ur5.png").convert("RGB")), skeleton.AIM_COLOR, min_sat=0.3)
    collision_mask = hue_mask(collision_shot, skeleton.AIM_COLOR, min_sat=0.3)
    iou = (visual_mask & collision_mask).sum() / (visual_mask | collision_mask).sum()
    assert visual_mask.sum() > 3000 and iou > 0.8, f"visual vs collision silhouettes: IoU {iou:.2f}"


def test_live_viewer_page_from_its_loopback_url_shows_the_model(browser, tmp_path):
    model = ArmModel.from_subject(DEFAULT_SUBJECT)
    t = np.arange(0, 1.0 + 1e-9, 1 / 30)
    q = np.tile(model.neutral(), (t.size, 1))
    with LiveViewer() as viewer:
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.show(skeleton.model_skeleton(model, t, q)).frame(0.0)
        shown = browser.capture(viewer.url, tmp_path / "live.png")
    # meshcat's empty page has no orange at all (grey grid, white-blue background).
    assert hue_mask(shown, skeleton.PROSTHESIS_COLOR).sum() > 500
    assert hue_mask(shown, skeleton.HUMAN_COLOR).sum() > 3000
